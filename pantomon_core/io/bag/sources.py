"""Where a bag's records come from: one reader protocol, and its sources in a table.

The protocol is :class:`BagSource`, the table :data:`SOURCES`; :func:`choose_source` chooses for each bag:

- ``mcap``: mcap storage without file or message compression (any chunk compression), and bare ``.mcap`` files;
  :mod:`.storage_mcap`, through the message indexes, else a scan; no Python object per message.
- ``sqlite3``: sqlite3 storage without file or message compression, and bare ``.db3`` files;
  :mod:`.storage_sqlite3`, the standard library's sqlite3, one query per topic.
- ``rosbags``: bags of compressed files or messages (and the reference path, ``read_bag(..., generic=True)``);
  :mod:`.storage_rosbags`, rosbags' public reader, one message at a time.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping
from pathlib import Path
from typing import Protocol, TypeVar

from pantomon_core.errors import BagError
from pantomon_core.io.bag.metadata import BagMetadata, read_metadata
from pantomon_core.io.bag.storage_mcap import McapFile
from pantomon_core.io.records import Take

T = TypeVar("T")


class BagSource(Protocol):
    """A bag opened for reading by one of :data:`SOURCES`.

    Every method raises :class:`pantomon_core.errors.BagError` for what it cannot read, the message saying what.
    """

    def topics(self) -> dict[str, str]:
        """The bag's topics.

        Returns
        -------
        dict of str to str
            Each topic's message type, by topic.
        """

    def read(self, topics: Collection[str], take: Take[T]) -> dict[str, list[T]]:
        """The records of some topics, each topic as parts.

        Parameters
        ----------
        topics : collection of str
            The topics to read.
        take : callable
            ``take(topic, records) -> part`` (:data:`pantomon_core.io.records.Take`), called with each buffer's
            records of the topic (a decompressed chunk, a query's rows) while that buffer is in memory.

        Returns
        -------
        dict of str to list
            Each topic's parts, in the order read; a topic without records has none.
        """

    def close(self) -> None:
        """Release the bag's files."""


def _cdr_only(metadata: BagMetadata | None, topics: Collection[str]) -> None:
    for name in topics:
        t = None if metadata is None else metadata.topics.get(name)
        if t is not None and t.serialization_format != "cdr":
            raise BagError(f"topic {name} is serialised as {t.serialization_format}; pantomon reads cdr")


class McapSource:
    """mcap storage files, read by :class:`pantomon_core.io.bag.storage_mcap.McapFile`.

    Parameters
    ----------
    bag : pathlib.Path
        The bag: its directory, or a bare storage file.
    metadata : BagMetadata or None
        Its ``metadata.yaml``; None for a bare storage file.

    Raises
    ------
    BagError
        A storage file is missing; from any method: a file cannot be read.
    """

    def __init__(self, bag: Path, metadata: BagMetadata | None) -> None:
        self.metadata = metadata
        self.files = metadata.files if metadata is not None else (bag,)
        for f in self.files:
            if not f.is_file():
                raise BagError(f"its storage file {f.name} is missing")
        self._bare: McapFile | None = None  # a bare file, opened for its topics

    def topics(self) -> dict[str, str]:
        """The bag's topics.

        Returns
        -------
        dict of str to str
            Each topic's message type, by topic.
        """
        if self.metadata is not None:
            return {t.name: t.type for t in self.metadata.topics.values()}
        self._bare = McapFile(self.files[0])
        return self._bare.topics()

    def read(self, topics: Collection[str], take: Take[T]) -> dict[str, list[T]]:
        """The records of some topics, each topic as parts.

        Parameters
        ----------
        topics : collection of str
            The topics to read.
        take : callable
            ``take(topic, records) -> part`` (:data:`pantomon_core.io.records.Take`), called with each buffer's
            records of the topic (a decompressed chunk, a query's rows) while that buffer is in memory.

        Returns
        -------
        dict of str to list
            Each topic's parts, in the order read; a topic without records has none.
        """
        _cdr_only(self.metadata, topics)
        out: dict[str, list[T]] = {t: [] for t in topics}
        for path in self.files:
            f = self._bare if self._bare is not None and self._bare.path == path else McapFile(path)
            for topic, parts in f.read(topics, take).items():
                out[topic].extend(parts)
        return out

    def close(self) -> None:
        """Release the bag's files."""
        self._bare = None


class Sqlite3Source:
    """sqlite3 storage files, read by :class:`pantomon_core.io.bag.storage_sqlite3.Sqlite3File`.

    Parameters
    ----------
    bag : pathlib.Path
        The bag: its directory, or a bare storage file.
    metadata : BagMetadata or None
        Its ``metadata.yaml``; None for a bare storage file.

    Raises
    ------
    BagError
        A storage file is missing or not a rosbag2 database; from any method: a file cannot be read.
    """

    def __init__(self, bag: Path, metadata: BagMetadata | None) -> None:
        from pantomon_core.io.bag.storage_sqlite3 import Sqlite3File

        self.metadata = metadata
        paths = metadata.files if metadata is not None else (bag,)
        for p in paths:
            if not p.is_file():
                raise BagError(f"its storage file {p.name} is missing")
        self.files = []
        try:
            for p in paths:
                self.files.append(Sqlite3File(p))
        except BagError:
            self.close()
            raise

    def topics(self) -> dict[str, str]:
        """The bag's topics.

        Returns
        -------
        dict of str to str
            Each topic's message type, by topic.
        """
        if self.metadata is not None:
            return {t.name: t.type for t in self.metadata.topics.values()}
        return {t.name: t.type for f in self.files for t in f.topics.values()}

    def read(self, topics: Collection[str], take: Take[T]) -> dict[str, list[T]]:
        """The records of some topics, each topic as parts.

        Parameters
        ----------
        topics : collection of str
            The topics to read.
        take : callable
            ``take(topic, records) -> part`` (:data:`pantomon_core.io.records.Take`), called with each buffer's
            records of the topic (a decompressed chunk, a query's rows) while that buffer is in memory.

        Returns
        -------
        dict of str to list
            Each topic's parts, in the order read; a topic without records has none.
        """
        _cdr_only(self.metadata, topics)
        out: dict[str, list[T]] = {t: [] for t in topics}
        for f in self.files:
            for topic, parts in f.read(topics, take).items():
                out[topic].extend(parts)
        return out

    def close(self) -> None:
        """Release the bag's files."""
        for f in self.files:
            f.close()


class RosbagsSource:
    """Any bag rosbags reads, through its public reader (:class:`.storage_rosbags.RosbagsBag`).

    Parameters
    ----------
    bag : pathlib.Path
        The bag: its directory, or a bare storage file.
    metadata : BagMetadata or None
        Its ``metadata.yaml`` (unused: rosbags reads it itself).

    Raises
    ------
    BagError
        rosbags cannot open the bag; from any method: it cannot read it.
    """

    def __init__(self, bag: Path, metadata: BagMetadata | None) -> None:
        from pantomon_core.io.bag.storage_rosbags import RosbagsBag

        self._bag = RosbagsBag(bag)

    def topics(self) -> dict[str, str]:
        """The bag's topics.

        Returns
        -------
        dict of str to str
            Each topic's message type, by topic.
        """
        return self._bag.topics()

    def read(self, topics: Collection[str], take: Take[T]) -> dict[str, list[T]]:
        """The records of some topics, each topic as parts.

        Parameters
        ----------
        topics : collection of str
            The topics to read.
        take : callable
            ``take(topic, records) -> part`` (:data:`pantomon_core.io.records.Take`), called with each buffer's
            records of the topic (a decompressed chunk, a query's rows) while that buffer is in memory.

        Returns
        -------
        dict of str to list
            Each topic's parts, in the order read; a topic without records has none.
        """
        return self._bag.read(topics, take)

    def close(self) -> None:
        """Release the bag's files."""
        self._bag.close()


SOURCES: Mapping[str, Callable[[Path, BagMetadata | None], BagSource]] = {
    "mcap": McapSource,
    "sqlite3": Sqlite3Source,
    "rosbags": RosbagsSource,
}
"""The sources by name (see the module docstring)."""

STORAGE_FILE_SOURCES = {".mcap": "mcap", ".db3": "sqlite3"}
"""The source of a bare storage file, by its suffix."""


def choose_source(bag: Path) -> tuple[str, BagMetadata | None]:
    """The source that reads a bag.

    Parameters
    ----------
    bag : pathlib.Path
        The bag: its directory, or a bare ``.mcap`` or ``.db3`` file.

    Returns
    -------
    name : str
        The source's name, a key of :data:`SOURCES`.
    metadata : BagMetadata or None
        The bag's ``metadata.yaml``; None for a bare storage file.

    Raises
    ------
    BagError
        ``bag`` is neither a bag directory nor a storage file, its metadata cannot be read, or its storage is not
        one pantomon reads.
    """
    if bag.is_file():
        if bag.suffix in STORAGE_FILE_SOURCES:
            return STORAGE_FILE_SOURCES[bag.suffix], None
        raise BagError(f"{bag.name} is not a rosbag2 storage file (.mcap or .db3)")
    if not (bag / "metadata.yaml").is_file():
        raise BagError("no metadata.yaml: not a rosbag2 bag directory")
    metadata = read_metadata(bag)
    if metadata.storage_identifier not in ("mcap", "sqlite3"):
        raise BagError(f"its storage is {metadata.storage_identifier!r}: pantomon reads mcap and sqlite3 bags")
    if metadata.compression_mode:  # compressed files or messages: rosbags decompresses them
        return "rosbags", metadata
    return metadata.storage_identifier, metadata


__all__ = ["SOURCES", "STORAGE_FILE_SOURCES", "BagSource", "McapSource", "RosbagsSource", "Sqlite3Source",
           "choose_source"]
