"""Finding the graph's topics as they appear, for nodes that take them raw (recorder, bridge).

A topic is taken once it has a publisher, a single type and an installed
interface whose definition can be read (for the schemas); otherwise it is
skipped once, with the reason logged.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from kinestream.core.bag.msgdefs import message_definition
from kinestream.core.errors import KinestreamError
from kinestream.core.graph import READY
from kinestream.nodes.interfaces import message_class

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable

    from rclpy.node import Node

#: ROS's own topics, and the gates' start-up announcements (a recording of them, played
#: back transient local, would open the start-up barrier of a graph started meanwhile)
DEFAULT_EXCLUDE = ('/rosout', '/parameter_events', READY.name)


class TopicDiscovery:
    """The topics a node takes: ``wanted`` ones only, or every one but ``exclude``.

    Args:
        node: the node that looks (its graph) and logs.
        wanted: topic names to take (empty: every topic but ``exclude``).
        exclude: topic names never taken when taking every one.
        take: called once per topic with its name, type and publishers' info.
        what: what taking means, for the log ("recorded", "bridged").

    """

    def __init__(
        self,
        node: Node,
        *,
        wanted: Iterable[str],
        exclude: Iterable[str],
        take: Callable[[str, str, list[Any]], None],
        what: str,
    ) -> None:
        self._node = node
        self._wanted = {node.resolve_topic_name(t) for t in wanted}
        self._exclude = set(exclude)
        self._take = take
        self._what = what
        self.taken: set[str] = set()
        self.skipped: set[str] = set()

    def selects(self, name: str) -> bool:
        """Whether topic ``name`` is one to take."""
        if self._wanted:
            return name in self._wanted
        return name not in self._exclude

    def discover(self) -> None:
        """Take the selected topics that have appeared since the last look."""
        for name, types in self._node.get_topic_names_and_types():
            if name in self.taken or name in self.skipped or not self.selects(name):
                continue
            publishers = self._node.get_publishers_info_by_topic(name)
            if not publishers:
                continue
            if len(types) != 1:
                self._skip(name, f'published with several types {types}')
                continue
            try:
                message_definition(types[0])
                message_class(types[0])
                self._take(name, types[0], publishers)
            except KinestreamError as err:
                self._skip(name, str(err))
                continue
            self.taken.add(name)

    def _skip(self, name: str, reason: str) -> None:
        self.skipped.add(name)
        self._node.get_logger().error(f'{name}: not {self._what}: {reason}')
