"""What the console's page shows, ROS-free: the rig, the test under way, the verdict, each node's diagnostics, what
is missing, the unit's history; and the frames the page is sent (:mod:`pantomon_core.console.protocol`).

The console node hands everything it receives to :class:`ConsoleState` (decoded messages, accelerometer blocks,
the exciter's state and parameters, the answers to the operator's actions); each page's stream (a thread of the
server's) asks it for that page's next frame. Each call takes the state's lock for as long as the call runs, which
is short (no I/O inside); a clock (monotonic seconds) is passed in, so the rules are tested without waiting.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pantomon_core.console.preview import (
    DOFS,
    LivePhase,
    held_head_rad_s,
    model_accel,
    model_curves,
    release_state,
)
from pantomon_core.console.protocol import PROTOCOL, TRANSITIONS, Action, ActionResult, level_name
from pantomon_core.console.series import Curve, MinMaxCurve, PointCurve
from pantomon_core.model.params import PantographParams
from pantomon_core.report.text import fault_text, severity_text
from pantomon_core.signals import median
from pantomon_core.typing import FloatArray

AFTER_END_S = 2.0
"""The traces go on this long (stamps) after a test's end, then stay as they are until the next test."""
LOG_LINES = 12
PLAN_PARAMETERS = ("excitation.kind", "excitation.amplitude_m", "excitation.hold_s", "excitation.approach_s",
                   "excitation.options", "duration_s", "unit_id")
"""The exciter's parameters that make up the planned test (read through its parameter services)."""
STALE = 3


@dataclass(frozen=True)
class ConsoleConfig:
    """How the console looks at the rig.

    Attributes:
        exciter: the exciter's node name; nodes: the nodes whose /diagnostics are expected.
        topics: the two accelerometer topics (frame, head), for the page's words.
        params: the healthy model (its curves beside the measured ones).
        trace_bucket_s, trace_points: the traces' finest bucket (s) and most buckets drawn per trace.
        idle_window_s: before any test, the traces show the newest ``idle_window_s`` (s).
        phase_rate_hz, phase_points: the live phase curves' point rate (Hz) and most points per curve.
        stale_after_s: a node whose diagnostics are older than this is STALE on the page (s, steady clock).
        silent_after_s: an accelerometer silent this long is reported missing (s, steady clock).
    """

    exciter: str = "exciter"
    nodes: tuple[str, ...] = ("exciter", "phase_space", "health_judge")
    topics: tuple[str, str] = ("/pantograph/accel/frame", "/pantograph/accel/head")
    params: PantographParams = field(default_factory=PantographParams)
    trace_bucket_s: float = 0.01
    trace_points: int = 1200
    idle_window_s: float = 10.0
    phase_rate_hz: float = 50.0
    phase_points: int = 4000
    stale_after_s: float = 3.0
    silent_after_s: float = 2.0


class Changes:
    """Something the page shows at once arrived (an event, a verdict, an answer): a count every page's stream
    waits on, so that each sends its next frame now rather than at its next tick."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self.generation = 0

    def set(self) -> None:
        with self._cond:
            self.generation += 1
            self._cond.notify_all()

    def wait(self, seen: int, timeout_s: float) -> int:
        """The count once it differs from ``seen``, or after ``timeout_s`` (s) whatever it is."""
        with self._cond:
            if self.generation == seen and timeout_s > 0:
                self._cond.wait(timeout_s)
            return self.generation


@dataclass
class FrameCursor:
    """What one page has been sent: its last frame's number, and of each curve the revision, the end and the
    version sent (a page that has nothing gets a full frame)."""

    seq: int = 0
    sent: dict[str, tuple[int, int, int]] = field(default_factory=dict)
    history_sent: int = -1


@dataclass
class _Test:
    test_id: str
    start_s: float
    unit_id: str | None = None
    excitation: dict[str, Any] = field(default_factory=dict)
    release_s: float | None = None
    end_s: float | None = None
    aborted: str | None = None
    preview: dict[str, LivePhase] = field(default_factory=dict)
    z0: FloatArray | None = None
    model_traced: set[str] = field(default_factory=set)
    firm: dict[str, Any] | None = None
    final: dict[str, Any] | None = None
    phase_status: str = "none"
    phase_reason: str = ""
    samples: dict[str, int] = field(default_factory=lambda: dict.fromkeys(DOFS, 0))


@dataclass
class _Entry:
    name: str
    level: int
    message: str
    values: dict[str, str]
    heard_at: float


def _verdict_view(msg: Mapping[str, Any]) -> dict[str, Any]:
    fault = msg.get("fault")
    return {"status": msg["status"], "verdict": msg["verdict"], "reason": msg.get("reason", ""),
            "fault": fault, "fault_text": fault_text(fault) if fault else "",
            "severity_text": severity_text(fault, "±"),
            "decided_after_s": msg.get("decided_after_s"), "unit_id": msg.get("unit_id"),
            "baseline": msg.get("baseline", "")}


def plan_text(plan: Mapping[str, Any]) -> str:
    """The planned test in words, from the exciter's parameters (empty: not read yet)."""
    if not plan:
        return ""
    kind = str(plan.get("excitation.kind", "?"))
    parts = [kind]
    if kind == "release":
        for name, words, scale, unit in (("excitation.amplitude_m", "preload", 1e3, "mm"),
                                         ("excitation.approach_s", "approach", 1.0, "s"),
                                         ("excitation.hold_s", "hold", 1.0, "s")):
            if isinstance(plan.get(name), (int, float)):
                parts.append(f"{words} {scale * float(plan[name]):g} {unit}")
    if isinstance(plan.get("duration_s"), (int, float)):
        parts.append(f"{float(plan['duration_s']):g} s recorded")
    options = [str(o) for o in plan.get("excitation.options") or [] if str(o).strip()]
    if options:
        parts.append(", ".join(options))
    return ", ".join(parts)


class ConsoleState:
    """See the module docstring. ``clock``: monotonic seconds (the tests pass a counter)."""

    def __init__(self, config: ConsoleConfig | None = None, clock: Callable[[], float] = time.monotonic) -> None:
        self.config = c = config or ConsoleConfig()
        self.clock = clock
        self.lock = threading.RLock()
        self.changed = Changes()
        self.started_at = clock()
        self.exciter_state: str | None = None
        self.exciter_state_at: float | None = None
        self.plan: dict[str, Any] = {}
        self.test: _Test | None = None
        self.entries: dict[str, _Entry] = {}
        self.log: deque[dict[str, Any]] = deque(maxlen=LOG_LINES)
        self.last_action: dict[str, Any] | None = None
        self.pending: list[str] = []
        self.history: dict[str, Any] | None = None
        self.history_rev = 0
        self.server: dict[str, Any] = {}
        self.heard: dict[str, tuple[float, int]] = {}   # channel -> (last heard, monotonic; samples received)
        self.newest_stamp_s: dict[str, float] = {}
        self.rate_hz: dict[str, float] = {}
        fine = max(1, round(1000.0 / c.phase_rate_hz))  # at 1 kHz; each test's from the rate heard
        self.curves: dict[str, Curve] = {}
        self.traces: dict[str, MinMaxCurve] = {}  # (the live curves among them, by channel, as their types)
        self.phases: dict[str, PointCurve] = {}
        for dof in DOFS:
            self.curves[f"trace_{dof}"] = self.traces[dof] = MinMaxCurve(c.trace_bucket_s, c.trace_points,
                                                                          c.idle_window_s)
            self.curves[f"model_trace_{dof}"] = Curve(("t_s", "a_mps2"), (3, 4))
            self.curves[f"phase_{dof}"] = self.phases[dof] = PointCurve(("x_m", "v_mps", "t_s"), (6, 5, 3), fine,
                                                                         c.phase_points)
            self.curves[f"model_phase_{dof}"] = Curve(("x_m", "v_mps"), (6, 5))
            self.curves[f"final_phase_{dof}"] = Curve(("x_m", "v_mps"), (6, 5))
            self.curves[f"refs_{dof}"] = Curve(("x_m", "v_mps"), (6, 5))

    # --- what arrives ---------------------------------------------------------------------------------
    def on_event(self, event: Mapping[str, Any]) -> None:
        """A test event (decoded, valid): start, release, end or abort."""
        with self.lock:
            name, test_id, stamp = event["event"], str(event["test_id"]), float(event["stamp_s"])
            if name == "start" and (self.test is None or self.test.test_id != test_id):
                self._new_test(test_id, stamp, event.get("unit_id"), dict(event.get("excitation") or {}))
            t = self.test
            if t is None or t.test_id != test_id:
                return
            if name == "release":
                t.release_s = stamp
                for p in t.preview.values():
                    p.released(stamp)
                if t.z0 is not None:
                    curves = model_curves(self.config.params, t.z0)
                    for k, dof in enumerate(DOFS):
                        self.curves[f"model_phase_{dof}"].replace([curves.states[:, k], curves.states[:, 2 + k]])
            elif name == "end":
                t.end_s = stamp
            elif name == "abort":
                t.end_s = stamp
                t.aborted = str(event.get("reason") or "aborted")
            self._note("info", "exciter", f"test {test_id}: {name}" + (f" ({event['reason']})" if
                                                                       event.get("reason") else ""))
            self.changed.set()

    def _new_test(self, test_id: str, start_s: float, unit_id: Any, excitation: dict[str, Any]) -> None:
        z0 = release_state(excitation)
        self.test = _Test(test_id, start_s, str(unit_id) if unit_id else None, excitation, z0=z0)
        if z0 is not None:
            swing = held_head_rad_s(self.config.params)
            self.test.preview = {dof: LivePhase(float(z0[k]), swing) for k, dof in enumerate(DOFS)}
        for dof in DOFS:
            trace = self.traces[dof]
            trace.window_s = None
            trace.start(start_s, mode="test")
            phase = self.phases[dof]
            phase.restart(self._phase_stride(dof))
            for name in ("model_trace", "model_phase", "final_phase", "refs"):
                self.curves[f"{name}_{dof}"].clear()

    def _phase_stride(self, dof: str) -> int:
        """Samples per point of a live phase curve (a sample rate not known yet: 1 kHz assumed)."""
        return max(1, round(self.rate_hz.get(dof, 1000.0) / self.config.phase_rate_hz))

    def on_samples(self, channel: str, t_s: FloatArray, vertical_mps2: FloatArray) -> None:
        """A block of one accelerometer's samples: stamps (s, ROS time) and vertical specific force (m/s^2)."""
        if t_s.size == 0:
            return
        with self.lock:
            count = self.heard.get(channel, (0.0, 0))[1] + int(t_s.size)
            self.heard[channel] = (self.clock(), count)
            self.newest_stamp_s[channel] = float(t_s[-1])
            if t_s.size > 1 and channel not in self.rate_hz:
                steps = np.diff(t_s)
                if np.any(steps > 0):
                    self.rate_hz[channel] = 1.0 / float(median(steps[steps > 0]))
            trace = self.traces[channel]
            t = self.test
            if t is None or (t.end_s is not None and float(t_s[0]) > t.end_s + AFTER_END_S and t.samples[channel] == 0):
                if trace.window_s is None:  # back to the rolling view: no test, or one heard of only after it
                    trace.window_s = self.config.idle_window_s
                    trace.start(float(t_s[0]), mode="idle")
                trace.add(t_s, vertical_mps2)
                return
            lo = int(np.searchsorted(t_s, t.start_s)) if t_s[0] < t.start_s else 0
            hi = t_s.size if t.end_s is None or t_s[-1] <= t.end_s + AFTER_END_S else \
                int(np.searchsorted(t_s, t.end_s + AFTER_END_S, side="right"))
            if hi <= lo:
                return
            ts, y = t_s[lo:hi], vertical_mps2[lo:hi]
            t.samples[channel] += int(ts.size)
            trace.add(ts, y)
            preview = t.preview.get(channel)
            if preview is None:
                return
            rel, x, v = preview.add(ts, y)
            if rel.size:
                phase = self.phases[channel]
                phase.add(x, v, rel)
            if preview.level_mps2 is not None and channel not in t.model_traced and t.z0 is not None \
                    and t.release_s is not None:
                t.model_traced.add(channel)
                k = DOFS.index(channel)
                tau = model_curves(self.config.params, t.z0).t_s
                acc = model_accel(self.config.params, t.z0, tau)[:, k] + preview.level_mps2
                self.curves[f"model_trace_{channel}"].replace([tau + (t.release_s - t.start_s), acc])

    def on_phase(self, msg: Mapping[str, Any]) -> None:
        """A phase-space message (decoded, valid): the heartbeat, the final trajectories or the failure."""
        with self.lock:
            t = self.test
            if t is None or msg["test_id"] != t.test_id:
                return
            status = str(msg["status"])
            if status == "recording":
                if t.phase_status == "none":
                    t.phase_status = "recording"
                return
            t.phase_status, t.phase_reason = status, str(msg.get("reason", ""))
            for dof, body in (msg.get("dofs") or {}).items():
                if dof not in DOFS:
                    continue
                tr = body["trajectory"]
                self.curves[f"final_phase_{dof}"].replace([np.asarray(tr["x_m"]), np.asarray(tr["v_mps"])])
                refs = body.get("reference_points") or []
                self.curves[f"refs_{dof}"].replace([np.array([r["x_m"] for r in refs]),
                                                    np.array([r["v_mps"] for r in refs])],
                                                   labels=[r["label"] for r in refs])
            self.changed.set()

    def on_verdict(self, msg: Mapping[str, Any]) -> None:
        """A verdict (decoded, valid): firm or final, of the current test (or, heard first, the last test's)."""
        with self.lock:
            t = self.test
            if t is None:
                self.test = t = _Test(str(msg["test_id"]), float(msg["stamp_s"]), msg.get("unit_id"))
                t.end_s = t.start_s
            if msg["test_id"] != t.test_id:
                return
            view = {**_verdict_view(msg), "received_at": self.clock()}
            if msg["status"] == "firm":
                t.firm = view
            else:
                t.final = view
            self._note("warning" if msg["verdict"] != "HEALTHY" else "info", "health_judge",
                       f"test {t.test_id}: {msg['status']} verdict {msg['verdict']} {view['fault_text']}".rstrip())
            self.changed.set()

    def on_diagnostics(self, statuses: Iterable[tuple[str, int, str, Mapping[str, str]]]) -> None:
        """``/diagnostics`` entries: (name, level, message, values)."""
        now = self.clock()
        with self.lock:
            for name, level, message, values in statuses:
                self.entries[name] = _Entry(name, int(level), message, dict(values), now)
                if name.startswith(f"{self.config.exciter}:") and "lifecycle_state" in values:
                    self._set_exciter_state(values["lifecycle_state"])

    def on_exciter_state(self, label: str) -> None:
        """The exciter's lifecycle state (``unconfigured``, ``inactive``, ``active``, ``finalized``)."""
        with self.lock:
            self._set_exciter_state(label)

    def _set_exciter_state(self, label: str) -> None:
        changed = label != self.exciter_state
        self.exciter_state, self.exciter_state_at = label, self.clock()
        if changed:
            self._note("info", self.config.exciter, f"lifecycle state: {label}")
            self.changed.set()

    def on_exciter_parameters(self, values: Mapping[str, Any]) -> None:
        """Exciter parameters (of :data:`PLAN_PARAMETERS`) read or changed."""
        with self.lock:
            known = {k: v for k, v in values.items() if k in PLAN_PARAMETERS}
            if known and any(self.plan.get(k) != v for k, v in known.items()):
                self.plan.update(known)
                self.changed.set()

    def on_log(self, level: str, source: str, text: str) -> None:
        with self.lock:
            self._note(level, source, text)
            self.changed.set()

    def action_asked(self, action: Action) -> None:
        with self.lock:
            self.pending.append(action.name)
            self.changed.set()

    def action_done(self, action: Action, result: ActionResult) -> None:
        """The answer to an action, for every page."""
        with self.lock:
            if action.name in self.pending:
                self.pending.remove(action.name)
            what = action.name + (f" {action.unit_id or '(none)'}" if action.name == "set_unit_id" else "")
            self.last_action = {"action": what, **result.as_dict(), "at": time.time()}
            self._note("info" if result.ok else "warning", "console", f"{what}: {result.message}")
            self.changed.set()

    def set_history(self, history: dict[str, Any] | None) -> None:
        with self.lock:
            self.history = history
            self.history_rev += 1
            self.changed.set()

    def set_server(self, **stats: Any) -> None:
        with self.lock:
            self.server.update(stats)

    def history_unit(self) -> str | None:
        """The unit whose history the page shows: the running or last test's, else the exciter's unit_id."""
        with self.lock:
            if self.test is not None and self.test.unit_id:
                return self.test.unit_id
            unit = self.plan.get("unit_id")
            return str(unit) if unit else None

    def last_words(self, source: str, within_s: float = 5.0) -> str | None:
        """The newest warning or error ``source`` logged in the last ``within_s`` (s), if any: why it refused."""
        with self.lock:
            now = time.time()
            for line in reversed(self.log):
                if line["source"] == source and line["level"] in ("warning", "error") and now - line["at"] <= within_s:
                    return str(line["text"])
            return None

    def _note(self, level: str, source: str, text: str) -> None:
        self.log.append({"at": time.time(), "level": level, "source": source, "text": text})

    # --- what the page is sent -----------------------------------------------------------------------
    def frame(self, cursor: FrameCursor) -> dict[str, Any]:
        """The next frame for the page ``cursor`` follows: a delta on its last, or a full one for a new page."""
        with self.lock:
            full = cursor.seq == 0
            frame: dict[str, Any] = {"protocol": PROTOCOL, "seq": cursor.seq + 1,
                                     "base": None if full else cursor.seq, "status": self.status(), "curves": {}}
            for n, c in self.curves.items():
                rev, end, version = (-1, 0, -1) if full else cursor.sent.get(n, (-1, 0, -1))
                if version != c.version:
                    frame["curves"][n] = c.delta(rev, end)
                cursor.sent[n] = (c.rev, c.stable_end, c.version)
            if full or cursor.history_sent != self.history_rev:
                frame["history"] = self.history
                cursor.history_sent = self.history_rev
            cursor.seq += 1
            return frame

    def full_frame(self) -> dict[str, Any]:
        """Everything the page shows, as the frame a page starts from (``GET /api/snapshot``)."""
        return self.frame(FrameCursor())

    def status(self) -> dict[str, Any]:
        """The page's status part: complete in every frame."""
        with self.lock:
            now = self.clock()
            return {"time": time.time(), "rig": self._rig(), "test": self._test_view(), "verdict": self._verdict(),
                    "diagnostics": self._diagnostics(now), "inputs": self._inputs(now), "missing": self.missing(),
                    "log": list(self.log), "last_action": self.last_action, "pending": list(self.pending),
                    "console": dict(self.server)}

    def _rig(self) -> dict[str, Any]:
        state = self.exciter_state
        return {"exciter": self.config.exciter, "state": state, "armed": state == "active",
                "plan": dict(self.plan), "plan_text": plan_text(self.plan), "unit_id": self.plan.get("unit_id") or "",
                "transitions": list(TRANSITIONS)}

    def _test_view(self) -> dict[str, Any] | None:
        t = self.test
        if t is None:
            return None
        newest = max(self.newest_stamp_s.values(), default=None)
        approach = float(t.excitation.get("approach_s", 0.0) or 0.0)
        if t.aborted is not None:
            stage = "aborted"
        elif t.end_s is not None:
            stage = "ended"
        elif newest is None or newest < t.start_s:
            stage = "starting"
        elif t.release_s is not None and newest >= t.release_s:
            stage = "response"
        elif t.excitation.get("kind") == "release":
            stage = "approach" if newest < t.start_s + approach else "hold"
        else:
            stage = "running"
        elapsed = None if newest is None else max(0.0, min(newest, t.end_s or newest) - t.start_s)
        previews = {dof: ("failed: " + p.failed if p.failed else "integrating" if p.level_mps2 is not None
                          else "waiting for the release") for dof, p in t.preview.items()}
        return {"test_id": t.test_id, "unit_id": t.unit_id, "stage": stage, "elapsed_s": elapsed,
                "start_s": t.start_s, "release_s": t.release_s, "end_s": t.end_s, "aborted": t.aborted,
                "excitation": t.excitation, "samples": dict(t.samples), "phase": t.phase_status,
                "phase_reason": t.phase_reason, "preview": previews, "model": t.z0 is not None}

    def _verdict(self) -> dict[str, Any]:
        t = self.test
        if t is None:
            return {"stage": "none"}
        if t.final is not None:
            return {"stage": "final", "test_id": t.test_id, **t.final, "firm": t.firm}
        if t.firm is not None:
            return {"stage": "firm", "test_id": t.test_id, **t.firm}
        words = "the test was aborted: its verdict follows" if t.aborted else \
            "judging the response so far: no firm verdict yet" if t.end_s is None else "waiting for the final verdict"
        return {"stage": "early", "test_id": t.test_id, "reason": words}

    def _diagnostics(self, now: float) -> list[dict[str, Any]]:
        nodes: dict[str, list[dict[str, Any]]] = {n: [] for n in self.config.nodes}
        for e in sorted(self.entries.values(), key=lambda e: e.name):
            node, _, what = e.name.partition(": ")
            age = now - e.heard_at
            stale = age > self.config.stale_after_s
            nodes.setdefault(node, []).append({
                "name": what or e.name, "level": "STALE" if stale else level_name(e.level),
                "message": f"not heard for {age:.0f} s (last: {e.message})" if stale else e.message,
                "age_s": round(age, 1)})
        out = []
        for node, entries in nodes.items():
            if not entries:
                out.append({"node": node, "level": "STALE", "entries": [
                    {"name": "", "level": "STALE", "message": "never heard on /diagnostics", "age_s": None}]})
                continue
            worst = max(entries, key=lambda e: _LEVEL_RANK.get(e["level"], 4))
            out.append({"node": node, "level": worst["level"], "entries": entries})
        return out

    def _inputs(self, now: float) -> dict[str, Any]:
        out = {}
        for dof, topic in zip(DOFS, self.config.topics, strict=True):
            heard = self.heard.get(dof)
            out[dof] = {"topic": topic, "received": heard[1] if heard else 0,
                        "silent_s": None if heard is None else round(now - heard[0], 2)}
        return out

    def missing(self) -> list[str]:
        """What the page lacks to show the rig, in words (empty: nothing)."""
        with self.lock:
            now = self.clock()
            out = []
            waited = now - self.started_at > 1.0
            exciter_heard = self.exciter_state is not None or any(
                n.startswith(f"{self.config.exciter}:") for n in self.entries)
            if not exciter_heard and waited:
                out.append(f"the exciter (/{self.config.exciter}): not heard (no lifecycle state, no diagnostics): "
                           "is the rig's graph running, in this ROS domain?")
            for dof, topic in zip(DOFS, self.config.topics, strict=True):
                heard = self.heard.get(dof)
                if heard is None and waited:
                    out.append(f"accelerometer {dof}: no data on {topic}")
                elif heard is not None and now - heard[0] > self.config.silent_after_s:
                    out.append(f"accelerometer {dof}: {topic} silent for {now - heard[0]:.0f} s")
            for node in self.config.nodes:
                if node == self.config.exciter and not exciter_heard:
                    continue
                times = [e.heard_at for e in self.entries.values() if e.name.startswith(f"{node}:")]
                if not times and waited:
                    out.append(f"{node}: no diagnostics heard (not running?)")
                elif times and now - max(times) > self.config.stale_after_s:
                    out.append(f"{node}: diagnostics not heard for {now - max(times):.0f} s")
            return out


_LEVEL_RANK = {"OK": 0, "WARN": 1, "ERROR": 2, "STALE": 3}

__all__ = ["AFTER_END_S", "PLAN_PARAMETERS", "Changes", "ConsoleConfig", "ConsoleState", "FrameCursor", "plan_text"]
