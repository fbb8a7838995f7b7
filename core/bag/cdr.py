"""Serialize ROS 2 messages to CDR without rclpy, with rosbags' type system.

Types are those of the installed interface packages (the same .msg files the
recorder writes into its schemas), so bytes made here are exactly what an
rclpy publisher of the same message sends. It is several times faster than
rclpy's conversion for messages with string sequences (about 9 us a string
there), which is what lets a replay run well above real time.
"""

from __future__ import annotations

from functools import cache
from typing import TYPE_CHECKING, Any

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from kinestream.core.bag.msgdefs import dependencies, msg_text, split_type

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore


def _full(type_name: str) -> str:
    package, name = split_type(type_name)
    return f'{package}/msg/{name}'


@cache
def typestore(*type_names: str) -> Typestore:
    """A type store with ``type_names`` and their dependencies, from the installed .msg files."""
    store = get_typestore(Stores.EMPTY)
    for type_name in type_names:
        full = _full(type_name)
        for current in (full, *dependencies(full)):
            store.register(get_types_from_msg(msg_text(current), current))
    return store


@cache
def message_type(type_name: str) -> type[Any]:
    """The rosbags dataclass of an installed message type."""
    full = _full(type_name)
    return typestore(full).types[full]


def serialize(message: Any, type_name: str) -> bytes:  # noqa: ANN401 - any rosbags message
    """CDR bytes (little endian, with encapsulation header) of a rosbags message."""
    full = _full(type_name)
    return bytes(typestore(full).serialize_cdr(message, full))


def deserialize(data: bytes, type_name: str) -> Any:  # noqa: ANN401 - any rosbags message
    """A rosbags message from its CDR bytes."""
    full = _full(type_name)
    return typestore(full).deserialize_cdr(data, full)
