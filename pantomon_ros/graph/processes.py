"""The rig's nodes as processes: each in its own process and session (its whole process group can be signalled),
started from the graph's description (:mod:`pantomon_ros.graph.description`) with a run's own overrides, in a
domain of the rig's own (:mod:`pantomon_ros.graph.dds`). Used by ``pantomon demo``, the integration tests and the
benchmarks."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from pantomon_ros.errors import RigError
from pantomon_ros.graph.dds import DomainLock, clean_shared_memory, graph_env
from pantomon_ros.graph.description import NODES, GraphArgs, argument_parameters, arming, config_file

NODE_NAMES = tuple(n.name for n in NODES)


def _yaml(value: Any) -> str:
    """A parameter value as the YAML that ``--ros-args -p NAME:=VALUE`` parses back to the same type."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_yaml(v) for v in value) + "]" if value else "['']"
    text = str(value).replace("'", "''")
    return f"'{text}'"


def _param_arg(name: str, value: Any) -> list[str]:
    return ["-p", f"{name}:={_yaml(value)}"]


@dataclass
class RigConfig:
    """A run of the simulated rig: the graph's arguments and what this run sets on the nodes beyond the graph's
    description (a lower sample rate for a quick demo, the test's timing, another stream or baseline).

    Attributes:
        rate_hz: the accelerometers' sample rate, Hz.
        time_scale: simulated seconds per real second, at most (with the simulated clock).
        stream: what the nodes take: ``imu`` (sensor_msgs/Imu per sample) or ``batch``.
        approach_s, hold_s, duration_s: the release test (approach to the preload, hold, response), s.
        faults: the plant's faults at the start, ``KIND=SEVERITY``.
        baseline_file: the judge's baseline (empty: the model's).
        early_decision: the judge finds when each final verdict was decided.
        realtime: the plant follows the system clock (no /clock, no lockstep), stamps are wall-clock time.
        also_batch: with ``stream = "imu"``: the plant publishes the batched stream as well (for a recorder).
        fleet_db, unit_id, arm_exciter: the graph's arguments of the same names (the judge's fleet store, the
            exciter's unit; the exciter armed as it starts, else left unconfigured for the test to arm).
        extra: more parameters by node name (a renamed node's too).
    """

    rate_hz: float = 500.0
    time_scale: float = 10.0
    stream: str = "imu"
    approach_s: float = 5.0
    hold_s: float = 3.0
    duration_s: float = 28.0
    faults: Sequence[str] = ()
    baseline_file: str = ""
    early_decision: bool = True
    realtime: bool = False
    also_batch: bool = False
    fleet_db: str = ""
    unit_id: str = ""
    arm_exciter: bool = True
    extra: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("rate_hz", "time_scale", "approach_s", "hold_s", "duration_s"):
            setattr(self, name, float(getattr(self, name)))

    @property
    def args(self) -> GraphArgs:
        return GraphArgs(simulated=True, sim_clock=not self.realtime, time_scale=self.time_scale,
                         faults=tuple(self.faults), fleet_db=self.fleet_db, unit_id=self.unit_id,
                         arm_exciter=self.arm_exciter)

    def overrides(self, node: str) -> dict[str, Any]:
        """What this run sets on a node (by kind) beyond the description."""
        stream = "batch" if self.stream == "batch" else "imu"
        if node == "plant_sim":
            return {"rate_hz": self.rate_hz,
                    "accel_stream": "both" if self.also_batch and self.stream == "imu" else self.stream}
        if node == "exciter":
            return {"excitation.approach_s": self.approach_s, "excitation.hold_s": self.hold_s,
                    "duration_s": self.duration_s, "accel_stream": stream}
        if node == "health_judge":
            return {"accel_stream": stream, "baseline_file": self.baseline_file, "early_decision": self.early_decision}
        return {"accel_stream": stream}

    def node_params(self, node: str) -> dict[str, Any]:
        """Every parameter the run sets on the node ``node`` (``kind:name`` or a kind), on top of ``rig.yaml``."""
        kind = node.split(":")[0]
        return {**argument_parameters(kind, self.args), **self.overrides(kind), **self.extra.get(node, {})}


class NodeProcess:
    """One node in its own process and session (its group is what is signalled)."""

    def __init__(self, name: str, module: str, params: dict[str, Any], env: dict[str, str], log_path: Path | None,
                 remap_name: str | None = None) -> None:
        self.name = name
        args = [sys.executable, "-m", f"pantomon_ros.{module}", "--ros-args", "--params-file", str(config_file())]
        if remap_name:
            args += ["-r", f"__node:={remap_name}"]
        for k, v in params.items():
            args += _param_arg(k, v)
        self.args = args
        if log_path is not None:
            n = 2
            while log_path.exists():  # a restarted node writes a log of its own
                log_path = log_path.with_name(f"{name}.{n}.log")
                n += 1
        self.log_path = log_path
        self._log: IO[bytes] | None = open(log_path, "ab") if log_path else None  # noqa: SIM115
        self.proc = subprocess.Popen(args, env=env, start_new_session=True,
                                     stdout=self._log if self._log else subprocess.DEVNULL, stderr=subprocess.STDOUT)

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def signal(self, sig: int) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.proc.pid, sig)

    def stop(self, timeout_s: float = 5.0, signalled: bool = False) -> int | None:
        """SIGINT the process group (unless ``signalled`` already: a second SIGINT would interrupt its shutdown),
        SIGKILL it after ``timeout_s``; the exit code."""
        if self.alive():
            if not signalled:
                self.signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.signal(signal.SIGKILL)
                self.proc.wait(timeout=timeout_s)
        self.signal(signal.SIGKILL)  # anything left in the group (a judge's worker)
        if self._log:
            self._log.close()
            self._log = None
        return self.proc.returncode

    def kill(self) -> None:
        """SIGKILL the whole group at once (a crash)."""
        self.signal(signal.SIGKILL)
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.proc.wait(timeout=5.0)
        if self._log:
            self._log.close()
            self._log = None

    def output(self) -> str:
        if self.log_path and self.log_path.exists():
            return self.log_path.read_text(errors="replace")
        return ""


class Rig:
    """The simulated rig's processes (see the module docstring). A managed node is armed as the launch file arms it
    (:func:`pantomon_ros.graph.description.arming`: with ``arm_exciter``, the exciter configured, then activated),
    here through its lifecycle services from a short-lived process (:mod:`pantomon_ros.graph.lifecycle`) once it is
    up: :meth:`start` and :meth:`start_all` return with it active."""

    def __init__(self, config: RigConfig, domain_id: int | None = None, log_dir: Path | None = None) -> None:
        self.config = config
        self.lock = DomainLock(domain_id)
        self.domain_id = self.lock.domain_id
        self.env = graph_env(self.domain_id)
        clean_shared_memory(self.env)
        self.log_dir = log_dir
        if log_dir is not None:
            log_dir.mkdir(parents=True, exist_ok=True)
        self.procs: dict[str, NodeProcess] = {}

    def start(self, name: str, module: str | None = None, *, arm: bool = True, **params: Any) -> NodeProcess:
        """Start node ``name`` (``module``: the node kind when ``name`` is a renamed instance); a managed node is
        armed before this returns, unless ``arm`` is false."""
        kind = module or name
        merged = {**self.config.node_params(kind), **(self.config.extra.get(name, {}) if name != kind else {}),
                  **params}
        log = self.log_dir / f"{name}.log" if self.log_dir is not None else None
        proc = NodeProcess(name, kind, merged, self.env, log, remap_name=name if name != kind else None)
        self.procs[name] = proc
        if arm:
            self.arm(name, kind)
        return proc

    def start_all(self, nodes: Sequence[str] = NODE_NAMES) -> None:
        """Start ``nodes``, all at once, then arm the managed ones."""
        for n in nodes:
            self.start(n, arm=False)
        for n in nodes:
            self.arm(n)

    def arm(self, name: str, kind: str | None = None, timeout_s: float = 60.0) -> None:
        """Request the transitions that arm the running node ``name`` (of kind ``kind``, default its name), if
        any, and wait for them; raises :class:`RigError` when the node refuses one, dies or does not answer."""
        transitions = arming(kind or name, self.config.args)
        if not transitions:
            return
        node = self.procs[name]
        armer = subprocess.Popen([sys.executable, "-m", "pantomon_ros.graph.lifecycle", "--timeout", f"{timeout_s:g}",
                                  name, *transitions], env=self.env, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.PIPE, text=True)
        while armer.poll() is None:
            if not node.alive():
                armer.kill()
                armer.wait()
                raise RigError(f"{name} stopped (exit code {node.proc.returncode}) before it was armed: "
                               f"{node.output()[-500:].strip()}")
            time.sleep(0.02)
        error = armer.stderr.read() if armer.stderr is not None else ""
        if armer.stderr is not None:
            armer.stderr.close()
        if armer.returncode != 0:
            reason = error.strip().removeprefix("pantomon_ros.graph.lifecycle: ")
            said = node.output().strip().splitlines()[-1:]
            raise RigError(f"{name} was not armed ({', '.join(transitions)}): {reason}"
                           + (f"; its log: {said[0]}" if said else ""))

    def stop(self, name: str) -> int | None:
        proc = self.procs.pop(name)
        return proc.stop()

    def kill(self, name: str) -> None:
        """SIGKILL a node (a crash), then remove the shared-memory ports it left behind, as after any crash on a
        rig: a node started next must not inherit a dead participant's port."""
        self.procs.pop(name).kill()
        clean_shared_memory(self.env)

    def dead(self) -> list[str]:
        return [n for n, p in self.procs.items() if not p.alive()]

    def close(self) -> dict[str, int | None]:
        """Stop every node (all signalled at once, then each waited for); their exit codes."""
        for proc in self.procs.values():
            if proc.alive():
                proc.signal(signal.SIGINT)
        codes = {}
        for name in list(self.procs):
            codes[name] = self.procs.pop(name).stop(signalled=True)
        self.lock.release()
        return codes

    def outputs(self) -> str:
        return "\n".join(f"--- {n} ---\n{p.output()}" for n, p in self.procs.items())
