"""Raw (serialised) messages: subscriptions of a hidden helper node that no executor spins, taken when the owner
decides (one wake-up per poll instead of one per message, which is most of a Python node's cost at 1 kHz), and
publishing pre-serialised records."""

from __future__ import annotations

import importlib
from typing import Any

from rclpy.node import Node


def polled_helper(node: Node, purpose: str) -> Node:
    """A hidden node (``_<node>_<purpose>``) for subscriptions that no executor spins: their messages are taken
    raw with :func:`take_all` when the owner decides. It ignores the process's arguments (a ``__node`` remap would
    rename it too): subscribe it to names the owner resolved (``node.resolve_topic_name``), so remapping rules
    still apply."""
    return Node(f"_{node.get_name()}_{purpose}", namespace=node.get_namespace(), context=node.context,
                use_global_arguments=False, start_parameter_services=False, enable_rosout=False)


def take_all(sub: Any, msg_type: Any) -> list[bytes]:
    """Every serialised message waiting on a raw subscription, in the order received."""
    taken: list[bytes] = []
    append = taken.append
    handle = sub.handle
    with handle:
        take = handle.take_message
        while (got := take(msg_type, True)) is not None:
            append(got[0])
    return taken


def take_all_with_info(sub: Any, msg_type: Any) -> list[tuple[bytes, int]]:
    """Every serialised message waiting, with its receive stamp (ns; 0 when the middleware gives none)."""
    taken: list[tuple[bytes, int]] = []
    handle = sub.handle
    with handle:
        take = handle.take_message
        while (got := take(msg_type, True)) is not None:
            data, info = got
            received = int(info.get("received_timestamp", 0)) if isinstance(info, dict) else 0
            taken.append((bytes(data), received))
    return taken


def publish_records(pub: Any, records: list[bytes]) -> None:
    """Publish serialised messages: what ``Publisher.publish(bytes)`` does for each (take the handle, publish raw),
    with the handle taken once for them all."""
    handle = pub.handle
    publish_raw = getattr(handle, "publish_raw", None)
    if publish_raw is None:  # another rclpy: its own publish
        for record in records:
            pub.publish(record)
        return
    with handle:
        for record in records:
            publish_raw(record)


def message_class(msgtype: str) -> Any:
    """The Python class of ``pkg/msg/Name``."""
    package, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)
