"""Full ``ros2msg`` definitions of message types, from the installed .msg files.

The text is the one the MCAP ros2 profile asks for: the type's own .msg
file, then each type it depends on, once, after a line of 80 ``=`` and a
``MSG: package/Type`` line, as rosbag2 writes it. Definitions are read from
``share/<package>/msg/<Type>.msg`` under every prefix of AMENT_PREFIX_PATH
(and the running interpreter's prefix), parsed with rosbags' type system.
"""

from __future__ import annotations

import os
import sys
from functools import cache
from pathlib import Path
from typing import Any

from rosbags.interfaces import Nodetype
from rosbags.typesys import get_types_from_msg

from kinestream.core.errors import BagError

SEPARATOR = '=' * 80


def share_dirs() -> tuple[Path, ...]:
    """Every ``share`` directory that may hold ROS 2 interface definitions."""
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    seen: list[Path] = []
    for prefix in prefixes:
        share = Path(prefix) / 'share'
        if share.is_dir() and share not in seen:
            seen.append(share)
    return tuple(seen)


def split_type(type_name: str) -> tuple[str, str]:
    """(package, Type) of ``package/msg/Type`` or ``package/Type``."""
    parts = type_name.split('/')
    if len(parts) == 3 and parts[1] == 'msg':  # noqa: PLR2004
        return parts[0], parts[2]
    if len(parts) == 2:  # noqa: PLR2004
        return parts[0], parts[1]
    msg = f'{type_name!r} is not a message type name (package/msg/Type)'
    raise BagError(msg)


@cache
def msg_text(type_name: str) -> str:
    """Text of the installed .msg file of a message type."""
    package, name = split_type(type_name)
    for share in share_dirs():
        path = share / package / 'msg' / f'{name}.msg'
        if path.is_file():
            return path.read_text(encoding='utf-8')
    dirs = ', '.join(str(s) for s in share_dirs())
    msg = f'no definition of {type_name}: {package}/msg/{name}.msg is not under {dirs}'
    raise BagError(msg)


def _nested(node: Any) -> list[str]:  # noqa: ANN401 - rosbags' node tuples
    kind, detail = node
    if kind == Nodetype.NAME:
        return [detail]
    if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        return _nested(detail[0])
    return []


def dependencies(type_name: str) -> list[str]:
    """Types used by a message type's fields, directly or not, depth first, once each."""
    package, name = split_type(type_name)
    full = f'{package}/msg/{name}'
    order: list[str] = []

    def visit(current: str) -> None:
        types = get_types_from_msg(msg_text(current), current)
        _, fields = types[current]
        for _, node in fields:
            for dep in _nested(node):
                if dep not in order:
                    order.append(dep)
                    visit(dep)

    visit(full)
    return order


@cache
def message_definition(type_name: str) -> str:
    """The full ``ros2msg`` definition of a type, dependencies included."""
    parts = [msg_text(type_name).rstrip('\n')]
    for dep in dependencies(type_name):
        package, name = split_type(dep)
        parts.append(f'{SEPARATOR}\nMSG: {package}/{name}\n{msg_text(dep).rstrip(chr(10))}')
    return '\n'.join(parts) + '\n'


def has_leading_header(type_name: str) -> bool:
    """Whether the first field of a message type is a ``std_msgs/Header``."""
    package, name = split_type(type_name)
    full = f'{package}/msg/{name}'
    _, fields = get_types_from_msg(msg_text(full), full)[full]
    return bool(fields) and fields[0][1] == (Nodetype.NAME, 'std_msgs/msg/Header')
