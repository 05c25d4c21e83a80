"""Reading what the analysis needs from a rosbag2 bag: Imu topics and the JSON test events.

:func:`read_bag` opens the bag with the source :func:`pantomon_core.io.bag.sources.choose_source` picks, reads only
the wanted topics, and decodes the Imu records with the one Imu codec (:func:`pantomon_core.io.imu_codec.decode_imu`)
as each chunk is read, so that a file's records are never all in memory at once. Records that cannot be decoded
are counted, left out, and named in :attr:`BagContents.notes`; a bag that cannot be read at all is a
:class:`~pantomon_core.errors.BagError` whose message says which source refused it and why.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from pantomon_core.errors import BagError
from pantomon_core.io.bag.sources import SOURCES, choose_source
from pantomon_core.io.bag.typesys import imu_sample, string_text
from pantomon_core.io.cdr import IMU_TYPE, STRING_TYPE
from pantomon_core.io.imu_codec import Decoded, decode_imu
from pantomon_core.io.records import RawRecords
from pantomon_core.io.topics import TEST_EVENTS_TOPIC
from pantomon_core.typing import FloatArray, IntArray


@dataclass(frozen=True)
class ImuSeries:
    """One Imu topic read from a bag.

    Parameters
    ----------
    topic : str
        The topic.
    frame_id : str
        Its first record's frame id.
    stamps_s : ndarray of float, shape (n,)
        Header stamps, s (ROS time).
    linear_acceleration : ndarray of float, shape (n, 3)
        The linear accelerations (x, y, z), m/s^2.
    receive_stamps_ns : ndarray of int64, shape (n,)
        The bag's receive (log) times, ns, in increasing order.
    """

    topic: str
    frame_id: str
    stamps_s: FloatArray
    linear_acceleration: FloatArray
    receive_stamps_ns: IntArray

    def __len__(self) -> int:
        """The number of samples."""
        return int(self.stamps_s.shape[0])

    @classmethod
    def empty(cls, topic: str) -> ImuSeries:
        """A topic without records.

        Parameters
        ----------
        topic : str
            The topic.

        Returns
        -------
        ImuSeries
            A series of no samples.
        """
        return cls(topic, "", np.zeros(0), np.zeros((0, 3)), np.zeros(0, np.int64))

    @classmethod
    def of(cls, topic: str, records: RawRecords, decoded: Decoded) -> ImuSeries:
        """The series of some records as the Imu codec decoded them.

        Parameters
        ----------
        topic : str
            The topic.
        records : pantomon_core.io.records.RawRecords
            The records, of length n.
        decoded : pantomon_core.io.imu_codec.Decoded
            What :func:`~pantomon_core.io.imu_codec.decode_imu` made of them.

        Returns
        -------
        ImuSeries
            The samples decoded, with the receive times of those records (the records left out are left out of
            the receive times too).
        """
        log_ns = records.log_ns if decoded.valid is None else records.log_ns[decoded.valid]
        return cls(topic, decoded.frame_id, decoded.stamps_s, decoded.xyz, log_ns)

    @classmethod
    def concatenate(cls, topic: str, parts: Sequence[ImuSeries]) -> ImuSeries:
        """One topic's series from parts decoded apart (a file's chunks, several files).

        Parameters
        ----------
        topic : str
            The topic.
        parts : sequence of ImuSeries
            The parts, in any order.

        Returns
        -------
        ImuSeries
            Their samples in receive-time order (a stable sort, as :meth:`RawRecords.concatenate` orders
            records); the frame id is the first record's.
        """
        parts = [p for p in parts if p.stamps_s.shape[0]]
        if not parts:
            return cls.empty(topic)
        log_ns = np.concatenate([p.receive_stamps_ns for p in parts]) if len(parts) > 1 else parts[0].receive_stamps_ns
        if not np.any(np.diff(log_ns) < 0):
            if len(parts) == 1:
                return parts[0]
            return cls(topic, parts[0].frame_id, np.concatenate([p.stamps_s for p in parts]),
                       np.concatenate([p.linear_acceleration for p in parts]), log_ns)
        stamps = np.concatenate([p.stamps_s for p in parts])
        acc = np.concatenate([p.linear_acceleration for p in parts])
        order = np.argsort(log_ns, kind="stable")
        sizes = np.array([p.stamps_s.shape[0] for p in parts])
        first = int(np.searchsorted(np.cumsum(sizes), order[0], side="right"))
        return cls(topic, parts[first].frame_id, stamps[order], acc[order], log_ns[order])


@dataclass(frozen=True)
class BagContents:
    """What the analysis needs from a bag.

    Parameters
    ----------
    path : pathlib.Path
        The bag.
    imu : dict of str to ImuSeries
        Each wanted Imu topic (empty where the bag has none).
    events : list of dict
        The JSON test events, in receive order.
    topics : dict of str to str
        Every topic of the bag and its message type.
    notes : tuple of str
        What was left out while reading (records that could not be decoded), for the result's reason.
    source : str
        The :data:`pantomon_core.io.bag.sources.SOURCES` entry that read the bag.
    """

    path: Path
    imu: dict[str, ImuSeries]
    events: list[dict[str, Any]]
    topics: dict[str, str]
    notes: tuple[str, ...] = ()
    source: str = ""


class _ImuPart(NamedTuple):
    """A chunk's records of an Imu topic, decoded.

    The series, and how many records were left out, the receive time (ns) of the first of them and why.
    """

    series: ImuSeries
    invalid: int
    first_invalid_ns: int
    problem: str


def read_bag(path: str | Path, imu_topics: Iterable[str], event_topic: str | None = TEST_EVENTS_TOPIC,
             generic: bool = False) -> BagContents:
    """Read Imu topics and JSON test events from a rosbag2 bag (a bag directory, or a bare mcap or sqlite3 file).

    Parameters
    ----------
    path : str or pathlib.Path
        The bag: a bag directory, or a bare mcap or sqlite3 file.
    imu_topics : iterable of str
        The ``sensor_msgs/Imu`` topics to read.
    event_topic : str or None
        The topic of the JSON test events (``std_msgs/String``); None: none are read.
    generic : bool
        Read with rosbags' reader and deserialise every message with its typestore (the reference path the
        benchmark and the tests compare the fast ones with).

    Returns
    -------
    BagContents
        The wanted topics' series, the events, every topic's type, and what was left out (its ``notes``).

    Raises
    ------
    BagError
        The bag does not exist, cannot be opened or read (the message names the source and the problem), or a
        wanted Imu topic holds another message type.
    """
    bag = Path(path)
    wanted = list(imu_topics)
    if not bag.exists():
        raise BagError(f"{bag}: no such bag")
    with _reading(bag, None):
        name, metadata = choose_source(bag)
    if generic:
        name = "rosbags"
    with _reading(bag, name):
        source = SOURCES[name](bag, metadata)
    try:
        with _reading(bag, name):
            topics = source.topics()
        selected = _selected(bag, topics, wanted, event_topic)
        imu = set(wanted)

        def take(topic: str, records: RawRecords) -> _ImuPart | RawRecords:
            if topic not in imu:
                return records.compact()
            decoded = decode_imu(records, imu_sample, fixed_layout=not generic)
            first = -1 if decoded.valid is None else int(records.log_ns[np.argmin(decoded.valid)])
            return _ImuPart(ImuSeries.of(topic, records, decoded), decoded.invalid, first, decoded.problem)

        with _reading(bag, name):
            parts = source.read(selected, take)
    finally:
        source.close()
    notes: list[str] = []
    series = {}
    for topic in wanted:
        got = [p for p in parts.get(topic, []) if isinstance(p, _ImuPart)]
        series[topic] = ImuSeries.concatenate(topic, [p.series for p in got])
        invalid = sum(p.invalid for p in got)
        if invalid:
            first = min((p for p in got if p.invalid), key=lambda p: p.first_invalid_ns)
            notes.append(f"{invalid} record(s) on {topic} could not be decoded as {IMU_TYPE} and were left out (the "
                         f"first, received at {first.first_invalid_ns * 1e-9:.3f} s: {first.problem})")
    events: list[dict[str, Any]] = []
    if event_topic is not None and event_topic in selected and event_topic not in imu:
        records = RawRecords.concatenate([p for p in parts[event_topic] if isinstance(p, RawRecords)])
        events, refused = _events(records)
        if refused:
            notes.append(f"{refused[0]} record(s) on {event_topic} are not JSON text and were left out "
                         f"({refused[1]})")
    return BagContents(bag, series, events, topics, tuple(notes), name)


def _events(records: RawRecords) -> tuple[list[dict[str, Any]], tuple[int, str] | None]:
    """The JSON of each String record, and how many were not JSON text with the first one's problem."""
    events = []
    refused = 0
    problem = ""
    for i in range(len(records)):
        try:
            events.append(json.loads(string_text(records.blob(i))))
        except (BagError, ValueError, RecursionError) as exc:  # not a String record (string_text), not JSON text
            refused += 1
            problem = problem or (f"the first, received at {int(records.log_ns[i]) * 1e-9:.3f} s: "
                                  f"{type(exc).__name__}: {exc}")
    return events, (refused, problem) if refused else None


def _selected(bag: Path, topics: dict[str, str], wanted: list[str], event_topic: str | None) -> set[str]:
    """The topics to read: the wanted Imu topics the bag has (one of another type is refused) and the events'."""
    for topic in wanted:
        if topic in topics and topics[topic] != IMU_TYPE:
            raise BagError(f"{bag}: topic {topic} holds {topics[topic]}, expected {IMU_TYPE}")
    selected = {t for t in wanted if t in topics}
    if event_topic is not None and topics.get(event_topic) == STRING_TYPE:
        selected.add(event_topic)
    return selected


@contextmanager
def _reading(bag: Path, source: str | None) -> Iterator[None]:
    """Errors while ``source`` reads ``bag`` (None: while it is opened) as one :class:`BagError`.

    Its message: "BAG: cannot read bag (SOURCE: why)".
    """
    where = "" if source is None else f"{source}: "
    try:
        yield
    except BagError as err:
        raise BagError(f"{bag}: cannot read bag ({where}{err})") from err
    except (OSError, ValueError, IndexError, struct.error) as err:  # what a damaged file makes a parser raise
        raise BagError(f"{bag}: cannot read bag ({where}{type(err).__name__}: {err})") from err


def prepare_reading() -> None:
    """Import now what reading a bag directory imports on first use.

    Notes
    -----
    That is the metadata's YAML parser and the chunk decompressors: a batch's parent process calls it before it
    forks its workers, which then inherit them instead of each importing them again.
    """
    import yaml  # noqa: F401

    from pantomon_core.io.bag import storage_mcap

    storage_mcap.prepare_reading()


__all__ = ["BagContents", "ImuSeries", "prepare_reading", "read_bag"]
