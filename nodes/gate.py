"""Publishers that hold their messages until the graph downstream has subscribed.

A node in the middle of a graph (inverse kinematics, inverse dynamics) may
start publishing before the nodes downstream have subscribed. It waits for
them in one of two ways, its messages queued in order meanwhile:

- ``wait_nodes``: entries ``topic=node,node,...``: those nodes of the graph,
  by name, have subscribed to the topic and every subscription the topic has
  is matched to the publisher. Other subscribers (a viewer started first)
  neither satisfy nor delay the wait: this is what launch scripts use;
- ``wait_for_subscribers`` N: the primary publisher (the first) has N
  subscribers and each other one at least one, whoever they are.

After ``wait_timeout`` s they go out anyway, with a warning. Once open, a
gate publishes its node's fully qualified name on ``graph/ready`` (transient local). The
streaming nodes (:mod:`kinestream.nodes.streamer`) wait the same ways before
their first step, and also for the graph downstream (``wait_graph``, the same
entries on the topics the other nodes hold: :func:`unsubscribed`) and for those
nodes' gates (``wait_ready``), so that no node is still starting, or still
discovering its takers, when the stream begins.
"""

from __future__ import annotations

import time
from collections import deque
from typing import TYPE_CHECKING, Any

from rclpy.parameter import Parameter
from rclpy.qos import QoSCompatibility, qos_check_compatible
from std_msgs.msg import String

from kinestream.core.errors import KinestreamError
from kinestream.core.graph import READY
from kinestream.nodes.qos_profiles import qos_profile

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

    from rclpy.node import Node
    from rclpy.publisher import Publisher
    from rclpy.topic_endpoint_info import TopicEndpointInfo

POLL_PERIOD = 0.02  # s
WAIT_NODES = 'wait_nodes'
WAIT_GRAPH = 'wait_graph'
WAIT_READY = 'wait_ready'


def parse_wait_nodes(
    node: Node, entries: Sequence[str], *, parameter: str = WAIT_NODES
) -> dict[str, tuple[str, ...]]:
    """``['topic=a,b', ...]`` (parameter ``parameter``) as {fully qualified topic: node names}.

    Raises:
        KinestreamError: an entry is not ``topic=node,...``.

    """
    waited: dict[str, tuple[str, ...]] = {}
    for entry in entries:
        topic, sep, names = entry.partition('=')
        nodes = tuple(n.strip() for n in names.split(',') if n.strip())
        if not sep or not topic.strip() or not nodes:
            msg = f'parameter {parameter}: {entry!r}, expected topic=node[,node...]'
            raise KinestreamError(msg)
        waited[node.resolve_topic_name(topic.strip())] = nodes
    return waited


def absent_subscribers(node: Node, publisher: Publisher[Any], names: Sequence[str]) -> list[str]:
    """Which of the nodes ``names`` are not yet subscribed to and matched by ``publisher``.

    A name is a node's name or its fully qualified name. Only subscriptions of
    the publisher's type with a QoS it can serve count: a node subscribed
    otherwise never gets a message, and stays absent (so the wait ends with its
    timeout's warning). Matching lags discovery: until the publisher has
    matched every such subscription the graph shows, ``(matching)`` is
    reported too.
    """
    topic = publisher.topic_name
    own = [
        e
        for e in node.get_publishers_info_by_topic(topic)
        if e.node_name == node.get_name() and e.node_namespace == node.get_namespace()
    ]
    endpoints = [
        e
        for e in node.get_subscriptions_info_by_topic(topic)
        if not own
        or (
            e.topic_type == own[0].topic_type
            and qos_check_compatible(own[0].qos_profile, e.qos_profile)[0] != QoSCompatibility.ERROR
        )
    ]
    present = _names(endpoints)
    absent = [name for name in names if name not in present]
    if not absent and publisher.get_subscription_count() < len(endpoints):
        absent.append('(matching)')
    return absent


def unsubscribed(node: Node, waited: Mapping[str, Sequence[str]]) -> list[str]:
    """``topic: node`` for each node of ``waited`` not subscribed to its topic, whoever publishes.

    The graph downstream of a streamer: a node subscribes once it has loaded
    its model, so these are the nodes still starting.
    """
    missing = []
    for topic, names in waited.items():  # one look at the graph per topic
        present = _names(node.get_subscriptions_info_by_topic(topic))
        missing += [f'{topic}: {name}' for name in names if name not in present]
    return missing


def known_as(fully_qualified: str) -> set[str]:
    """The names a wait may give a node: ``/ns/name`` itself, and ``name``."""
    return {fully_qualified, fully_qualified.rsplit('/', 1)[-1]}


def _names(endpoints: Sequence[TopicEndpointInfo]) -> set[str]:
    """The nodes of ``endpoints``, by name and by fully qualified name."""
    return set().union(
        *(known_as(f'{e.node_namespace.rstrip("/")}/{e.node_name}') for e in endpoints)
    )


def published_only(
    node: Node, waited: Mapping[str, tuple[str, ...]], publishers: Sequence[Publisher[Any]]
) -> dict[str, tuple[str, ...]]:
    """The entries of ``waited`` on topics of ``publishers``; the others are said and left out.

    A launch script names every topic a node may publish (a capture without
    analog channels has no analog topic).
    """
    published = {p.topic_name for p in publishers}
    for topic in sorted(set(waited) - published):
        node.get_logger().info(f'{WAIT_NODES}: {topic} is not published here; not waited for')
    return {topic: names for topic, names in waited.items() if topic in published}


def unready(
    node: Node,
    publishers: Sequence[Publisher[Any]],
    waited: Mapping[str, Sequence[str]],
) -> list[str]:
    """``topic: node`` for each waited node not yet subscribed to its topic of ``publishers``."""
    by_topic = {p.topic_name: p for p in publishers}
    return [
        f'{topic}: {name}'
        for topic, names in waited.items()
        for name in absent_subscribers(node, by_topic[topic], names)
    ]


class SubscriberGate:
    """Queue of (publisher, message) released once the graph downstream has subscribed.

    Declares the node's ``wait_nodes`` parameter (see the module docstring);
    ``wanted`` and ``timeout`` are its ``wait_for_subscribers`` and ``wait_timeout``.
    ``side``: publishers held with the others but waited for only by
    ``wait_nodes`` (a status topic a standalone node's listeners may not take).
    """

    def __init__(
        self,
        node: Node,
        publishers: list[Publisher[Any]],
        *,
        wanted: int,
        timeout: float,
        side: Sequence[Publisher[Any]] = (),
    ) -> None:
        self._node = node
        self._publishers = publishers
        self._held = [*publishers, *side]
        self._wanted = wanted
        entries: list[str] = (
            node.declare_parameter(WAIT_NODES, Parameter.Type.STRING_ARRAY).value or []
        )
        self._waited = published_only(node, parse_wait_nodes(node, entries), self._held)
        self._deadline = time.monotonic() + timeout
        self._open = wanted <= 0 and not self._waited
        self._queue: deque[tuple[Publisher[Any], Any]] = deque()
        self._ready = node.create_publisher(String, READY.relative, qos_profile(READY.qos))
        if self._open:
            self._announce()
        else:
            self._timer = node.create_timer(POLL_PERIOD, self._check)

    def _announce(self) -> None:
        self._ready.publish(String(data=self._node.get_fully_qualified_name()))

    def publish(self, publisher: Publisher[Any], message: Any) -> None:  # noqa: ANN401 - any message
        """Publish now if the gate is open, else queue."""
        if self._open:
            publisher.publish(message)
        else:
            self._queue.append((publisher, message))

    def _check(self) -> None:
        primary, *others = self._publishers
        counted = self._wanted <= 0 or (
            primary.get_subscription_count() >= self._wanted
            and all(p.get_subscription_count() >= 1 for p in others)
        )
        missing = unready(self._node, self._held, self._waited)
        ready = counted and not missing
        if not ready and time.monotonic() < self._deadline:
            return
        if not ready:
            names = ', '.join(p.topic_name for p in self._held)
            absent = f' (not subscribed: {", ".join(missing)})' if missing else ''
            self._node.get_logger().warning(
                f'{names}: the subscribers waited for did not come{absent}; publishing anyway'
            )
        self._open = True
        self._timer.cancel()
        while self._queue:
            publisher, message = self._queue.popleft()
            publisher.publish(message)
        self._announce()
