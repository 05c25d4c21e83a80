"""rosbag2's sqlite3 storage (``.db3``) through the standard library's :mod:`sqlite3`, a topic's records in one query.

A ``.db3`` file holds a ``topics`` table (id, name, type, serialization_format, ...) and a ``messages`` table (id,
topic_id, timestamp, data); every rosbag2 version since Foxy writes these columns. SQLite concatenates a topic's
rows itself (``group_concat``), so the records arrive as one buffer and their receive times and sizes as two lists,
without one Python object per message. The file is opened read-only and immutable (as rosbags opens it): a bag
being recorded is read as far as its database file holds.
"""

from __future__ import annotations

from collections.abc import Collection
from pathlib import Path
from typing import NamedTuple, TypeVar

import numpy as np

from pantomon_core.errors import BagError
from pantomon_core.io.records import RawRecords, Take

T = TypeVar("T")


class Topic(NamedTuple):
    """A row of the ``topics`` table (the columns this reader uses).

    Parameters
    ----------
    id : int
        The topic's row id (the messages' ``topic_id``).
    name : str
        The topic's name.
    type : str
        Its message type.
    serialization_format : str
        Its records' encoding (``cdr``).
    """

    id: int
    name: str
    type: str
    serialization_format: str


_TOPICS = "SELECT id, name, type, serialization_format FROM topics ORDER BY id"
_RECORDS = ("SELECT CAST(group_concat(data, x'') AS BLOB), group_concat(timestamp), group_concat(length(data)), "
            "count(*) FROM (SELECT data, timestamp FROM messages WHERE topic_id = ? ORDER BY id)")


class Sqlite3File:
    """One ``.db3`` file of a rosbag2 bag.

    Parameters
    ----------
    path : pathlib.Path
        The file.

    Raises
    ------
    BagError
        The file is not a rosbag2 sqlite3 database, or is damaged; from any method.
    """

    def __init__(self, path: Path) -> None:
        import sqlite3

        self.path = path
        self._error = sqlite3.Error
        if path.stat().st_size == 0:
            raise BagError(f"{path.name} is empty")
        try:
            self._db = sqlite3.connect(f"{path.resolve().as_uri()}?immutable=1", uri=True)
            self.topics = {row[1]: Topic(*row) for row in self._db.execute(_TOPICS).fetchall()}
        except sqlite3.Error as err:
            raise BagError(f"{path.name}: not a readable rosbag2 database ({type(err).__name__}: {err})") from err

    def close(self) -> None:
        """Close the file (the records read stay valid)."""
        self._db.close()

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
            Each topic's parts, in the order read; an empty list for a topic the file does not hold.

        Raises
        ------
        BagError
            The records cannot be read.
        """
        out: dict[str, list[T]] = {t: [] for t in topics}
        for name in topics:
            topic = self.topics.get(name)
            if topic is None:
                continue
            try:
                blob, stamps, lengths, n = self._db.execute(_RECORDS, (topic.id,)).fetchone()
            except self._error as err:
                raise BagError(f"{self.path.name}: the messages of {name} cannot be read "
                               f"({type(err).__name__}: {err})") from err
            if not n:
                continue
            log_ns = np.array(str(stamps).split(","), np.int64)
            sizes = np.array(str(lengths).split(","), np.int64)
            buf = np.frombuffer(blob, np.uint8)
            if log_ns.shape[0] != n or sizes.shape[0] != n or int(sizes.sum()) != buf.shape[0]:
                raise BagError(f"{self.path.name}: the rows of {name} are inconsistent")
            offsets = np.zeros(n, np.int64)
            np.cumsum(sizes[:-1], out=offsets[1:])
            out[name].append(take(name, RawRecords.in_buffer(buf, log_ns, offsets, sizes)))
        return out


__all__ = ["Sqlite3File", "Topic"]
