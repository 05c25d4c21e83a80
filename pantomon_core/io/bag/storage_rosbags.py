"""Any bag rosbags reads, through its public API (:class:`rosbags.rosbag2.Reader`), one message at a time.

The source of the bags the fast readers leave alone: per-message or per-file compression, and the reference the
fast readers are compared with (``read_bag(..., generic=True)``). rosbags is imported here only, when such a bag is
read: importing it (its YAML parser, both storage plugins, ``importlib.metadata``) costs a command a tenth of a
second.
"""

from __future__ import annotations

from collections.abc import Collection
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

from pantomon_core.errors import BagError
from pantomon_core.io.records import RawRecords, Take

if TYPE_CHECKING:
    from rosbags.rosbag2 import Reader

T = TypeVar("T")


class RosbagsBag:
    """A bag opened with rosbags' reader.

    Parameters
    ----------
    path : pathlib.Path
        The bag: a directory with its ``metadata.yaml``, or one storage file.

    Raises
    ------
    BagError
        rosbags cannot open or read the bag (its message says why); from any method.
    """

    def __init__(self, path: Path) -> None:
        from rosbags.rosbag2 import Reader

        self.path = path
        try:
            self._reader: Reader = Reader(path)
            self._reader.open()
        except Exception as err:  # rosbags raises many kinds for a corrupt bag (ReaderError, KeyError, apsw's)
            raise BagError(f"{type(err).__name__}: {err}") from err

    def close(self) -> None:
        """Close the file (the reader's records stay valid)."""
        self._reader.close()

    def topics(self) -> dict[str, str]:
        """The bag's topics.

        Returns
        -------
        dict of str to str
            Each topic's message type, by topic.
        """
        return {c.topic: c.msgtype for c in self._reader.connections}

    def read(self, topics: Collection[str], take: Take[T]) -> dict[str, list[T]]:
        """The records of some topics, each buffer's handed to ``take`` while it is in memory.

        Parameters
        ----------
        topics : collection of str
            The topics to read.
        take : callable
            ``take(topic, records) -> part`` (:data:`pantomon_core.io.records.Take`).

        Returns
        -------
        dict of str to list
            Each topic's parts, in the order read; an empty list for a topic the bag does not hold.

        Raises
        ------
        BagError
            The records cannot be read.
        """
        blobs: dict[str, list[bytes]] = {t: [] for t in topics}
        stamps: dict[str, list[int]] = {t: [] for t in topics}
        connections = [c for c in self._reader.connections if c.topic in topics]
        try:
            for connection, stamp, raw in self._reader.messages(connections=connections):
                blobs[connection.topic].append(bytes(raw))
                stamps[connection.topic].append(stamp)
        except Exception as err:  # as above
            raise BagError(f"{type(err).__name__}: {err}") from err
        return {t: [take(t, RawRecords.from_blobs(stamps[t], blobs[t]))] if blobs[t] else [] for t in topics}


__all__ = ["RosbagsBag"]
