"""A rosbag2 bag directory's ``metadata.yaml``: its storage, its files, its compression and its topics.

It is read with PyYAML: rosbags' reader would import its own YAML parser and both storage plugins, a tenth of a
second.
"""

from __future__ import annotations

from pathlib import Path, PurePath
from typing import Any, NamedTuple

from pantomon_core.errors import BagError


class TopicMetadata(NamedTuple):
    """A topic as ``metadata.yaml`` lists it.

    Parameters
    ----------
    name : str
        The topic's name.
    type : str
        Its message type (``sensor_msgs/msg/Imu``).
    serialization_format : str
        Its records' encoding (``cdr``).
    """

    name: str
    type: str
    serialization_format: str


class BagMetadata(NamedTuple):
    """What reading a bag directory needs from its ``metadata.yaml`` (the fields of every version from 4 on).

    Parameters
    ----------
    version : int
        The metadata's version.
    storage_identifier : str
        The storage plugin (``mcap``, ``sqlite3``).
    files : tuple of pathlib.Path
        The storage files, in the bag directory.
    compression_mode : str
        ``""`` (none), ``"file"`` or ``"message"``.
    compression_format : str
        The compression's format (``zstd``), ``""`` when none.
    topics : dict of str to TopicMetadata
        The topics by name.
    """

    version: int
    storage_identifier: str
    files: tuple[Path, ...]
    compression_mode: str
    compression_format: str
    topics: dict[str, TopicMetadata]


def read_metadata(bag: Path) -> BagMetadata:
    """The metadata of a bag directory.

    Parameters
    ----------
    bag : pathlib.Path
        The bag directory.

    Returns
    -------
    BagMetadata
        What its ``metadata.yaml`` says.

    Raises
    ------
    BagError
        ``metadata.yaml`` cannot be read, is not YAML, or lacks a field (the message names it).
    """
    import yaml

    meta = bag / "metadata.yaml"
    try:
        text = meta.read_text(encoding="utf-8")
        document = yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    except (OSError, UnicodeDecodeError) as err:
        raise BagError(f"metadata.yaml cannot be read ({type(err).__name__}: {err})") from err
    except yaml.YAMLError as err:
        raise BagError(f"metadata.yaml is not valid YAML ({err})".replace("\n", " ")) from err
    info = _field(document, "rosbag2_bagfile_information", dict)
    names = _field(info, "relative_file_paths", list)
    if not names or not all(isinstance(n, str) for n in names):
        raise BagError("metadata.yaml: relative_file_paths names no storage file")
    topics: dict[str, TopicMetadata] = {}
    for entry in _field(info, "topics_with_message_count", list):
        t = _field(entry, "topic_metadata", dict)
        name = _field(t, "name", str)
        topics[name] = TopicMetadata(name, _field(t, "type", str), _field(t, "serialization_format", str))
    mode = str(info.get("compression_mode") or "").lower()
    return BagMetadata(_field(info, "version", int), _field(info, "storage_identifier", str),
                       tuple(bag / PurePath(n).name for n in names), "" if mode == "none" else mode,
                       str(info.get("compression_format") or ""), topics)


def _field(mapping: Any, key: str, kind: type[Any]) -> Any:
    if not isinstance(mapping, dict) or key not in mapping:
        raise BagError(f"metadata.yaml lacks {key}")
    value = mapping[key]
    if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
        raise BagError(f"metadata.yaml: {key} is {value!r}, not {'a list' if kind is list else kind.__name__}")
    return value


__all__ = ["BagMetadata", "TopicMetadata", "read_metadata"]
