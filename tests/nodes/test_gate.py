"""Gated publishers wait for their graph's nodes by name: a viewer subscribed first is no one."""

from __future__ import annotations

import threading
import time

import pytest
from conftest import Spinner, wait_for
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Int32, String

from kinestream.core.errors import KinestreamError
from kinestream.nodes.gate import SubscriberGate, parse_wait_nodes, unready

TIMEOUT = 20.0  # s
QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


class Listener(Node):
    def __init__(self, name: str, context: object) -> None:
        super().__init__(name, context=context)
        self.lock = threading.Lock()
        self.values: list[int] = []
        self.create_subscription(Int32, '/gated', self._keep, QOS)

    def _keep(self, message: Int32) -> None:
        with self.lock:
            self.values.append(message.data)

    def received(self) -> list[int]:
        with self.lock:
            return list(self.values)


def test_gate_waits_for_its_node_not_for_a_viewer(ros_context) -> None:
    source = Node(
        'gated_source',
        context=ros_context,
        parameter_overrides=[Parameter('wait_nodes', value=['/gated=downstream'])],
    )
    publisher = source.create_publisher(Int32, '/gated', QOS)
    gate = SubscriberGate(source, [publisher], wanted=0, timeout=TIMEOUT)
    viewer = Listener('viewer', ros_context)
    spinner = Spinner(ros_context, [source, viewer])
    try:
        wait_for(lambda: publisher.get_subscription_count() >= 1, TIMEOUT, 'the viewer to match')
        # a count of one subscriber would be met now; the graph's own node is not there yet
        assert unready(source, [publisher], {'/gated': ('downstream',)}) == ['/gated: downstream']
        for value in range(5):
            gate.publish(publisher, Int32(data=value))
        downstream = Listener('downstream', ros_context)
        spinner.add(downstream)
        wait_for(lambda: len(downstream.received()) == 5, TIMEOUT, 'every message downstream')
        wait_for(lambda: len(viewer.received()) == 5, TIMEOUT, 'every message to the viewer')
    finally:
        spinner.stop()
    assert downstream.received() == list(range(5))
    assert unready(source, [publisher], {'/gated': ('downstream',)}) == []


def test_gate_wait_nodes_entries_are_checked(ros_context) -> None:
    node = Node('gate_parser', context=ros_context, namespace='/graph')
    assert parse_wait_nodes(node, ['topic=a, b', '/x=c']) == {
        '/graph/topic': ('a', 'b'),
        '/x': ('c',),
    }
    with pytest.raises(KinestreamError, match="wait_nodes: 'topic'"):
        parse_wait_nodes(node, ['topic'])
    with pytest.raises(KinestreamError, match="wait_nodes: 'topic='"):
        parse_wait_nodes(node, ['topic='])
    node.destroy_node()


def test_gate_node_subscribed_with_an_incompatible_qos_is_absent(ros_context) -> None:
    """A waited node whose subscription the publisher cannot serve would never get a message."""
    from rclpy.qos import DurabilityPolicy  # noqa: PLC0415

    source = Node('volatile_source', context=ros_context)
    publisher = source.create_publisher(Int32, '/gated_qos', QOS)
    downstream = Node('late_joiner', context=ros_context)
    latched = QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=1,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    downstream.create_subscription(Int32, '/gated_qos', lambda _: None, latched)
    spinner = Spinner(ros_context, [source, downstream])
    try:
        wait_for(
            lambda: any(
                e.node_name == 'late_joiner'
                for e in source.get_subscriptions_info_by_topic('/gated_qos')
            ),
            TIMEOUT,
            'the subscription to be discovered',
        )
        assert unready(source, [publisher], {'/gated_qos': ('late_joiner',)}) == [
            '/gated_qos: late_joiner'
        ]
    finally:
        spinner.stop()
        source.destroy_node()
        downstream.destroy_node()


def test_gate_announces_its_node_once_open(ros_context) -> None:
    """graph/ready carries the node's name when its gate opens, and late subscribers get it."""
    source = Node(
        'announced_source',
        context=ros_context,
        parameter_overrides=[Parameter('wait_nodes', value=['/gated=announced_taker'])],
    )
    publisher = source.create_publisher(Int32, '/gated', QOS)
    gate = SubscriberGate(source, [publisher], wanted=0, timeout=TIMEOUT)
    names: list[str] = []
    watcher = Node('ready_watcher', context=ros_context)
    durable = QoSProfile(
        history=HistoryPolicy.KEEP_ALL,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    spinner = Spinner(ros_context, [source, watcher])
    takers: list[Node] = []
    try:
        watcher.create_subscription(String, '/graph/ready', lambda m: names.append(m.data), durable)
        wait_for(lambda: watcher.count_publishers('/graph/ready') >= 1, TIMEOUT, 'the gate')
        gate.publish(publisher, Int32(data=1))
        # closed: its taker has not come; nothing announced
        quiet_until = time.monotonic() + 0.5
        while time.monotonic() < quiet_until:
            assert names == []
            time.sleep(0.05)
        taker = Listener('announced_taker', ros_context)
        takers.append(taker)
        spinner.add(taker)
        wait_for(lambda: names == ['/announced_source'], TIMEOUT, 'the announcement')
        wait_for(lambda: taker.received() == [1], TIMEOUT, 'the held message')
        # transient local: a subscriber that comes after the gate opened is told too
        late: list[str] = []
        watcher.create_subscription(String, '/graph/ready', lambda m: late.append(m.data), durable)
        wait_for(lambda: late == ['/announced_source'], TIMEOUT, 'the announcement, late')
    finally:
        spinner.stop()
        for each in (source, watcher, *takers):
            each.destroy_node()
