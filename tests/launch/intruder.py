"""A participant that tries to join a kinestream graph and feed its safety monitor.

    intruder.py probe SECONDS   # look for other nodes, publish /ride/seat_accel stamped 1e6 s
    intruder.py host SECONDS    # a plain participant that takes /ride/seat_accel (the control)

Run by tests/launch/test_network.py, ``probe`` inside a network namespace of
its own. Prints one JSON line: the other nodes seen, the subscribers its
publisher matched and the samples it sent (probe), or the samples received
(host).
"""

from __future__ import annotations

import json
import sys
import time

import rclpy
from geometry_msgs.msg import Accel, AccelStamped, Vector3
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
SAMPLES = 20
ACK_WAIT = Duration(seconds=0.1)


def probe(node: Node, executor: SingleThreadedExecutor, seconds: float) -> dict[str, object]:
    """Look for the graph for ``seconds``; once something subscribes, send it SAMPLES samples."""
    publisher = node.create_publisher(AccelStamped, '/ride/seat_accel', QOS)
    others: set[str] = set()
    subscribers = sent = 0
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and sent < SAMPLES:
        executor.spin_once(timeout_sec=0.05)
        others |= {n for n, _ in node.get_node_names_and_namespaces() if n != node.get_name()}
        subscribers = max(subscribers, publisher.get_subscription_count())
        if subscribers:
            message = AccelStamped(accel=Accel(linear=Vector3(z=9.80665)))
            message.header.stamp.sec = 1_000_000 + sent
            publisher.publish(message)
            sent += 1
    while sent and time.monotonic() < deadline and not publisher.wait_for_all_acked(ACK_WAIT):
        executor.spin_once(timeout_sec=0.05)
    return {'nodes': sorted(others), 'subscribers': subscribers, 'sent': sent}


def host(node: Node, executor: SingleThreadedExecutor, seconds: float) -> dict[str, object]:
    """Take /ride/seat_accel for ``seconds``: how many samples came."""
    received: list[AccelStamped] = []
    node.create_subscription(AccelStamped, '/ride/seat_accel', received.append, QOS)
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and len(received) < SAMPLES:
        executor.spin_once(timeout_sec=0.05)
    return {'received': len(received)}


def main() -> int:
    mode, seconds = sys.argv[1], float(sys.argv[2])
    context = Context()
    rclpy.init(context=context)
    node = Node('intruder' if mode == 'probe' else 'host_control', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    result = (probe if mode == 'probe' else host)(node, executor, seconds)
    print(json.dumps(result), flush=True)
    node.destroy_node()
    rclpy.try_shutdown(context=context)
    return 0


if __name__ == '__main__':
    sys.exit(main())
