"""Full ``ros2msg`` definitions of message types, from the installed .msg files.

The text is the one the MCAP ros2 profile asks for: the type's own .msg
file, then each type it depends on, once, after a line of 80 ``=`` and a
``MSG: package/Type`` line, as rosbag2 writes it. Definitions are read from
``share/<package>/msg/<Type>.msg`` under every prefix of AMENT_PREFIX_PATH
(and the running interpreter's prefix), parsed with rosbags' type system.
"""

from __future__ import annotations

import os
import re
import sys
from functools import cache
from pathlib import Path
from typing import Any

from rosbags.interfaces import Nodetype
from rosbags.typesys import get_types_from_msg

from kinestream.core.errors import BagError

SEPARATOR = '=' * 80
#: A service's event type, as rosbag2 records service introspection: ``package/srv/Name_Event``.
SERVICE_EVENT = re.compile(r'^(?P<package>\w+)/srv/(?P<name>\w+)_Event$')
_SECTION = re.compile(r'^={3,}\s*$', re.MULTILINE)
_SECTION_NAME = re.compile(r'^(?P<kind>MSG|SRV|IDL):\s*(?P<name>\S+)\s*$', re.MULTILINE)
_SERVICE_SPLIT = re.compile(r'^---\s*$', re.MULTILINE)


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


def _leading_field(type_name: str) -> Any:  # noqa: ANN401 - rosbags' node tuple
    package, name = split_type(type_name)
    full = f'{package}/msg/{name}'
    _, fields = get_types_from_msg(msg_text(full), full)[full]
    return fields[0][1] if fields else None


def has_leading_header(type_name: str) -> bool:
    """Whether the first field of a message type is a ``std_msgs/Header``."""
    return bool(_leading_field(type_name) == (Nodetype.NAME, 'std_msgs/msg/Header'))


def has_leading_stamped_sequence(type_name: str) -> bool:
    """Whether a message type starts with a sequence of a type that starts with a header.

    visualization_msgs/MarkerArray is one (``Marker[] markers``, each marker
    with its header): such a message has no stamp of its own, but its first
    element has one.
    """
    node = _leading_field(type_name)
    if node is None or node[0] != Nodetype.SEQUENCE:
        return False
    kind, element = node[1][0]
    return bool(kind == Nodetype.NAME and has_leading_header(element))


def service_event_definition(event: re.Match[str], schema: str) -> tuple[str, str]:
    """A ros2msg definition of a service event type, from the schema rosbag2 recorded for it.

    rosbag2 records a service's events (``package/srv/Name_Event``: ``info``,
    then ``request`` and ``response``, each a sequence of at most one) with
    the service's .srv text as their schema: bare, or in a section of its own
    after an ``SRV:`` line, followed by the definitions of the types it uses.
    This builds the event message itself: its fields, the request and the
    response as types of their own, every other definition of the schema, and
    service_msgs/ServiceEventInfo from the installed definitions when the
    schema lacks it. The ros2msg parsers take no underscore in a type name,
    so the event and its parts are named ``package/NameEvent``,
    ``package/NameRequest`` and ``package/NameResponse``.

    Args:
        event: the match of :data:`SERVICE_EVENT` on the event's type name.
        schema: the schema text recorded with the events.

    Returns:
        the event's type name in the definition, and the definition.

    Raises:
        BagError: a schema without a .srv text, or with an IDL section.

    """
    type_name, package, name = event.string, event['package'], event['name']
    service = None
    others = []
    for section in (s.strip() for s in _SECTION.split(schema)):
        header = _SECTION_NAME.match(section)
        if header is None:
            service = section or service  # a bare .srv text; empty before a first separator
        elif header['kind'] == 'SRV':
            service = section[header.end() :]
        elif header['kind'] == 'MSG':
            others.append((header['name'], section[header.end() :]))
        else:
            msg = f'{type_name}: the recorded schema has an IDL section ({header["name"]})'
            raise BagError(msg)
    parts = _SERVICE_SPLIT.split(service or '')
    if len(parts) != 2:  # noqa: PLR2004 - request and response
        msg = f'{type_name}: the recorded schema is not a .srv text (request --- response)'
        raise BagError(msg)
    info = 'service_msgs/msg/ServiceEventInfo'
    if not any(split_type(n) == split_type(info) for n, _ in others):
        others.append((info, msg_text(info)))
    root = f'{package}/{name}Event'
    sections = [
        (
            f'service_msgs/ServiceEventInfo info\n{package}/{name}Request[<=1] request\n'
            f'{package}/{name}Response[<=1] response'
        ),
        f'MSG: {package}/{name}Request\n{parts[0].strip()}',
        f'MSG: {package}/{name}Response\n{parts[1].strip()}',
        *(f'MSG: {n}\n{text.strip()}' for n, text in others),
    ]
    return root, f'\n{SEPARATOR}\n'.join(sections) + '\n'
