"""Recording the rig's topics into rosbag2 bags: the ROS-free half of ``pantomon record``.

The ROS side (``pantomon_ros.recorder_node.RecorderNode``) subscribes to :data:`RECORDED_TOPICS` with raw
subscriptions and hands every message to :meth:`Recorder.write` as ``(topic, type, receive stamp, serialised bytes)``;
the bytes are written as they came (no deserialisation), so the bag holds exactly what was published.

One bag (the default) holds everything received. With ``split_per_test`` the test events
(``/pantomon/test_events``, JSON on ``std_msgs/String``) cut the stream into one bag per test, named after
its test id:

- a ``start`` event opens the test's segment (and ends the previous one);
- the segment's bag is created at its first data message (accelerometers, commands): a burst of old test
  events replayed by a transient-local publisher to a late-joining recorder makes no empty bags; status
  messages (events, phase, verdict, diagnostics) seen before that are kept and written first;
- after the test's ``end`` or ``abort`` the segment stays open until its ``final`` verdict was written or
  ``linger_s`` (receive time) have passed, so the bag also holds the rig's judgement of the test;
- messages outside every segment are not recorded (counted in :attr:`Recorder.dropped`).

Messages on the test events' topic that are not test events (not a ``std_msgs/String`` of a JSON object with a
``test_id``) are recorded like any other message and cut nothing: they are counted
(:attr:`Recorder.malformed_events`) and :meth:`Recorder.notes` says so.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

from pantomon_core.errors import BagError
from pantomon_core.io.bag import BagWriter
from pantomon_core.io.bag.typesys import string_text
from pantomon_core.io.cdr import STRING_TYPE
from pantomon_core.io.topics import (
    DIAGNOSTICS_TOPIC,
    FRAME_ACCEL_TOPIC,
    HEAD_ACCEL_TOPIC,
    PHASE_TOPIC,
    SHAKER_COMMAND_TOPIC,
    TEST_EVENTS_TOPIC,
    VERDICT_TOPIC,
)


@dataclass(frozen=True)
class RecordedTopic:
    """A topic ``pantomon record`` subscribes to, with the QoS it subscribes with.

    Parameters
    ----------
    topic : str
        The topic.
    msgtype : str
        Its message type.
    reliable : bool
        Reliable, else best effort.
    transient_local : bool
        Transient local, else volatile.
    depth : int
        The history's depth, messages.
    """

    topic: str
    msgtype: str
    reliable: bool
    transient_local: bool
    depth: int

    def qos(self) -> Qos:
        """The profile as rosbags stores it in the bag's metadata.

        Returns
        -------
        rosbags.interfaces.Qos
            The profile, for ``offered_qos_profiles``.
        """
        zero = QosTime(0, 0)
        return Qos(QosHistory.KEEP_LAST, self.depth,
                   QosReliability.RELIABLE if self.reliable else QosReliability.BEST_EFFORT,
                   QosDurability.TRANSIENT_LOCAL if self.transient_local else QosDurability.VOLATILE,
                   zero, zero, QosLiveliness.AUTOMATIC, zero, False)


RECORDED_TOPICS: tuple[RecordedTopic, ...] = (
    # sensor-data QoS (best effort, volatile), deep: the plant publishes a block of samples at a time
    RecordedTopic(FRAME_ACCEL_TOPIC, "sensor_msgs/msg/Imu", False, False, 2000),
    RecordedTopic(HEAD_ACCEL_TOPIC, "sensor_msgs/msg/Imu", False, False, 2000),
    RecordedTopic(SHAKER_COMMAND_TOPIC, "std_msgs/msg/Float64MultiArray", True, False, 100),
    RecordedTopic(TEST_EVENTS_TOPIC, STRING_TYPE, True, True, 50),
    RecordedTopic(PHASE_TOPIC, STRING_TYPE, True, True, 10),
    RecordedTopic(VERDICT_TOPIC, STRING_TYPE, True, True, 10),
    RecordedTopic(DIAGNOSTICS_TOPIC, "diagnostic_msgs/msg/DiagnosticArray", True, False, 100),
)
"""What the graph publishes: the two accelerometers, the shaker commands, test events, phase, verdict and
diagnostics."""

STATUS_TOPICS = frozenset({TEST_EVENTS_TOPIC, PHASE_TOPIC, VERDICT_TOPIC, DIAGNOSTICS_TOPIC})
"""Topics whose messages alone do not open a test's bag (see the module docstring)."""

DEFAULT_LINGER_S = 30.0
_PENDING_LIMIT = 1000
_SAFE_NAME = re.compile(r"[^A-Za-z0-9_.-]")


def bag_name(test_id: str) -> str:
    """A directory name for a test id.

    Parameters
    ----------
    test_id : str
        The test's id.

    Returns
    -------
    str
        The id with anything but ``[A-Za-z0-9_.-]`` (what the schema allows) replaced by ``_`` and its leading and
        trailing dots left out; ``test`` when nothing is left.

    Examples
    --------
    >>> bag_name("rig-20261222T112055-0003"), bag_name("B/odd id"), bag_name("..")
    ('rig-20261222T112055-0003', 'B_odd_id', 'test')
    """
    name = _SAFE_NAME.sub("_", test_id).strip(".") or "test"
    return name


@dataclass
class BagSummary:
    """One bag written.

    Parameters
    ----------
    path : pathlib.Path
        Where.
    test_id : str or None
        Which test; None: a recording not split.
    counts : dict of str to int
        The messages written, by topic.
    closed : bool
        Whether it is closed, complete and readable: a test's bag closes at its final verdict, or when the
        recorder closes.
    """

    path: Path
    test_id: str | None
    counts: dict[str, int] = field(default_factory=dict)
    closed: bool = False

    @property
    def total(self) -> int:
        """The messages written, all topics together."""
        return sum(self.counts.values())


@dataclass
class _Segment:
    test_id: str
    pending: list[tuple[str, str, int, bytes]] = field(default_factory=list)
    writer: BagWriter | None = None
    summary: BagSummary | None = None
    ended_ns: int | None = None


class Recorder:
    """Write received messages into a bag, or one bag per test (see the module docstring).

    Parameters
    ----------
    out : str or pathlib.Path
        The bag directory (one bag; it must not exist), or with ``split_per_test`` the directory that receives one
        bag per test (created if missing).
    storage : str
        ``mcap`` (zstd chunk compression) or ``sqlite3``.
    split_per_test : bool
        One bag per test id, cut by the test events.
    qos : mapping of str to sequence of rosbags.interfaces.Qos, optional
        The offered QoS profiles to store per topic; None: those of :data:`RECORDED_TOPICS`.
    linger_s : float
        How long a test's bag stays open after its end or abort for its final verdict, s (receive time).
    on_event : callable, optional
        Called with each test event decoded (for progress output).

    Raises
    ------
    BagError
        ``out`` exists (one bag), or is not a directory (split), or the storage is unknown.
    """

    def __init__(self, out: str | Path, storage: str = "mcap", split_per_test: bool = False,
                 qos: Mapping[str, Sequence[Qos]] | None = None, linger_s: float = DEFAULT_LINGER_S,
                 on_event: Callable[[dict[str, Any]], None] | None = None) -> None:
        if storage not in ("mcap", "sqlite3"):
            raise BagError(f"unknown storage {storage!r}: use mcap or sqlite3")
        self.out = Path(out)
        self.storage = storage
        self.split = split_per_test
        self.qos: dict[str, list[Qos]] = ({k: list(v) for k, v in qos.items()} if qos is not None
                                          else {t.topic: [t.qos()] for t in RECORDED_TOPICS})
        self.linger_ns = round(linger_s * 1e9)
        self.on_event = on_event
        self.received: dict[str, int] = {}
        self.dropped = 0
        self.malformed_events = 0
        self._first_malformed_ns: int | None = None
        self.bags: list[BagSummary] = []
        self._segment: _Segment | None = None
        self._writer: BagWriter | None = None
        self._summary: BagSummary | None = None
        self._closed = False
        if split_per_test:
            if self.out.exists() and not self.out.is_dir():
                raise BagError(f"{self.out} is not a directory")
            self.out.mkdir(parents=True, exist_ok=True)
        else:
            self._writer = BagWriter(self.out, storage)
            self._summary = BagSummary(self.out, None)
            self.bags.append(self._summary)

    # --- writing ---------------------------------------------------------------------------------------
    def write(self, topic: str, msgtype: str, stamp_ns: int, data: bytes) -> None:
        """Record one message as received.

        Parameters
        ----------
        topic : str
            Its topic.
        msgtype : str
            Its message type.
        stamp_ns : int
            Its receive time, the bag's log time, ns since the epoch.
        data : bytes
            The serialised message, written as it came.

        Raises
        ------
        BagError
            The recorder is closed, or a bag cannot be written.
        """
        if self._closed:
            raise BagError("the recorder is closed")
        self.received[topic] = self.received.get(topic, 0) + 1
        event = self._event(msgtype, data) if topic == TEST_EVENTS_TOPIC else None
        if event is not None and self.on_event is not None:
            self.on_event(event)
        elif event is None and topic == TEST_EVENTS_TOPIC:
            self.malformed_events += 1
            if self._first_malformed_ns is None:
                self._first_malformed_ns = stamp_ns
        if self.split:
            self._write_split(topic, msgtype, stamp_ns, data, event)
        elif self._writer is not None and self._summary is not None:  # (an unsplit recorder opens both at once)
            self._put(self._writer, self._summary, topic, msgtype, stamp_ns, data)
        else:
            raise BagError("the recorder has no bag open to write to")

    def notes(self) -> list[str]:
        """What the recording's user should know beyond the counts.

        Returns
        -------
        list of str
            The messages on the test events' topic that were not test events, counted (recorded as received all
            the same; split per test, they cut no test); empty when there were none.
        """
        if not self.malformed_events:
            return []
        cut = "; they cut no test" if self.split else ""
        first = self._first_malformed_ns or 0
        return [f"{self.malformed_events} malformed test event(s) on {TEST_EVENTS_TOPIC} (not a JSON object with a "
                f"test_id; the first received at {first * 1e-9:.3f} s){cut}"]

    def _put(self, writer: BagWriter, summary: BagSummary, topic: str, msgtype: str, stamp_ns: int,
             data: bytes) -> None:
        writer.connection(topic, msgtype, self.qos.get(topic, ()))
        writer.write_raw(topic, msgtype, stamp_ns, data)
        summary.counts[topic] = summary.counts.get(topic, 0) + 1

    def _event(self, msgtype: str, data: bytes) -> dict[str, Any] | None:
        if msgtype != STRING_TYPE:
            return None
        try:
            event = json.loads(string_text(data))
        except (BagError, ValueError, RecursionError):  # not a String record, not JSON: not an event, it cuts nothing
            return None
        if not isinstance(event, dict) or not isinstance(event.get("test_id"), str) or not event["test_id"]:
            return None
        return event

    def _write_split(self, topic: str, msgtype: str, stamp_ns: int, data: bytes,
                     event: dict[str, Any] | None) -> None:
        seg = self._segment
        if seg is not None and seg.ended_ns is not None and stamp_ns - seg.ended_ns > self.linger_ns:
            self._end_segment()
            seg = None
        if event is not None and event.get("event") == "start":
            if seg is not None and seg.test_id != event["test_id"]:
                self._end_segment()
                seg = None
            if seg is None:
                seg = self._segment = _Segment(event["test_id"])
        if seg is None:
            self.dropped += 1
            return
        if event is not None and event["test_id"] == seg.test_id and event.get("event") in ("end", "abort"):
            seg.ended_ns = stamp_ns
        final = seg.ended_ns is not None and topic == VERDICT_TOPIC and self._is_final_verdict(data, seg.test_id)
        if seg.writer is None:
            if seg.ended_ns is not None and topic not in STATUS_TOPICS:
                self.dropped += 1  # data after the end of a test whose bag never opened (a replayed test)
            elif topic in STATUS_TOPICS or seg.ended_ns is not None:
                if len(seg.pending) < _PENDING_LIMIT:
                    seg.pending.append((topic, msgtype, stamp_ns, data))
                else:
                    self.dropped += 1
            else:
                self._open_segment(seg)
        if seg.writer is not None and seg.summary is not None:
            self._put(seg.writer, seg.summary, topic, msgtype, stamp_ns, data)
        if final:
            self._end_segment()

    def _is_final_verdict(self, data: bytes, test_id: str) -> bool:
        try:
            v = json.loads(string_text(data))
        except (BagError, ValueError, RecursionError):  # (as in _event)
            return False
        return isinstance(v, dict) and v.get("test_id") == test_id and v.get("status") == "final"

    def _open_segment(self, seg: _Segment) -> None:
        base = bag_name(seg.test_id)
        path = self.out / base
        k = 2
        while path.exists():
            path = self.out / f"{base}_{k}"
            k += 1
        seg.writer = BagWriter(path, self.storage)
        seg.summary = BagSummary(path, seg.test_id)
        self.bags.append(seg.summary)
        for item in seg.pending:
            self._put(seg.writer, seg.summary, *item)
        seg.pending.clear()

    def _end_segment(self) -> None:
        seg, self._segment = self._segment, None
        if seg is None:
            return
        self.dropped += len(seg.pending)
        if seg.writer is not None:
            seg.writer.close()
            if seg.summary is not None:
                seg.summary.closed = True

    # --- the end ---------------------------------------------------------------------------------------
    def closed_bag(self, test_id: str) -> BagSummary | None:
        """The closed bag of a test.

        Parameters
        ----------
        test_id : str
            The test's id.

        Returns
        -------
        BagSummary or None
            Its closed bag (the newest, for a test recorded twice); None while it has none.
        """
        return next((b for b in reversed(self.bags) if b.test_id == test_id and b.closed), None)

    @property
    def current_test(self) -> str | None:
        """The id of the test whose bag is open, split per test; None between tests and when not split."""
        return self._segment.test_id if self._segment is not None else None

    def close(self) -> list[BagSummary]:
        """Close every open bag (metadata written, storage finalised); idempotent.

        Returns
        -------
        list of BagSummary
            What was written.
        """
        if not self._closed:
            self._closed = True
            if self._writer is not None:
                self._writer.close()
                if self._summary is not None:
                    self._summary.closed = True
            self._end_segment()
        return self.bags

    def __enter__(self) -> Recorder:
        """The recorder itself, closed on exit."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Close every bag, whether or not an exception ended the block."""
        self.close()
