"""Ride replay and safety monitor nodes in one process: the published verdict is the core's."""

from __future__ import annotations

import threading
import time
from typing import TYPE_CHECKING

import numpy as np
import pytest
from conftest import Spinner, wait_for
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Accel, AccelStamped, PoseStamped, Vector3
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from kinestream.core.capture.timeline import stamp_seconds
from kinestream.core.ride.envelope import EAGER_2016, evaluate
from kinestream.core.ride.monitor import SafetyMonitor
from kinestream.core.ride.parameters import STANDARD_GRAVITY, load_winx
from kinestream.core.ride.session import ride_stream
from kinestream.launch.ride import RATE_0_SILENCE, stale_after
from kinestream.nodes.joint_messages import header
from kinestream.nodes.ride_replay import RideReplay
from kinestream.nodes.ride_safety import RideSafetyNode
from kinestream_msgs.msg import RideSafety

if TYPE_CHECKING:
    from pathlib import Path

TIMEOUT = 60.0  # s
QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


class Collector(Node):
    """Keeps every message of the ride's topics."""

    def __init__(self, context: object) -> None:
        super().__init__('ride_collector', context=context)
        self.lock = threading.Lock()
        self.messages: dict[str, list[object]] = {}
        for topic, kind in (
            ('ride/safety', RideSafety),
            ('ride/seat_accel', AccelStamped),
            ('ride/joint_states', JointState),
            ('ride/seat_pose', PoseStamped),
            ('/diagnostics', DiagnosticArray),
        ):
            self.messages[topic] = []
            self.create_subscription(kind, topic, self._keep(topic), QOS)

    def _keep(self, topic: str):
        def keep(message: object) -> None:
            with self.lock:
                self.messages[topic].append(message)

        return keep

    def count(self, topic: str) -> int:
        with self.lock:
            return len(self.messages[topic])

    def of(self, topic: str) -> list:
        with self.lock:
            return list(self.messages[topic])


def test_ride_graph_publishes_the_core_verdict(ros_context, data: Path) -> None:
    ride = data / 'winx' / 'winx_ride.json'
    period, duration = 0.01, 8.0
    collector = Collector(ros_context)
    safety = RideSafetyNode(
        context=ros_context,
        parameter_overrides=[
            Parameter('period', value=period),
            Parameter('stale_after', value=1e6),
        ],
    )
    spinner = Spinner(ros_context, [collector, safety])
    replay = RideReplay(
        context=ros_context,
        parameter_overrides=[
            Parameter('ride', value=str(ride)),
            Parameter('duration', value=duration),
            Parameter('period', value=period),
            Parameter('rate', value=0.0),
            Parameter('wait_for_subscribers', value=1),
            Parameter('wait_topics', value=['ride/seat_accel=2']),
        ],
    )
    spinner.add(replay)
    samples = len(replay.stream.times)
    try:
        wait_for(lambda: collector.count('ride/safety') >= samples, TIMEOUT, 'every verdict')
    finally:
        spinner.stop()
        replay.destroy_node()
        safety.destroy_node()
        collector.destroy_node()
    accels = collector.of('ride/seat_accel')
    verdicts = [m for m in collector.of('ride/safety') if not m.stale]
    assert len(accels) == len(verdicts) == samples
    # the replay's accelerations are the core's ride
    expected = ride_stream(load_winx(ride), duration=duration, period=period)
    force = np.array([[m.accel.linear.x, m.accel.linear.y, m.accel.linear.z] for m in accels])
    np.testing.assert_array_equal(force, expected.force)
    states = collector.of('ride/joint_states')
    np.testing.assert_array_equal(np.array([m.position for m in states]), expected.q)
    # the monitor node's verdict is the core monitor's on the same samples
    monitor = SafetyMonitor(EAGER_2016, period=period)
    for k, (accel, verdict) in enumerate(zip(accels, verdicts, strict=True)):
        status = monitor.update(stamp_seconds(accel.header), force[k] / STANDARD_GRAVITY)
        assert stamp_seconds(verdict.header) == status.stamp
        assert verdict.level == int(status.level)
        np.testing.assert_array_equal(verdict.side_margin, status.margin)
        np.testing.assert_array_equal(verdict.side_violated, status.violated)
        np.testing.assert_array_equal(verdict.violated_time, status.violated_seconds)
        allowed = status.level_g + status.margin
        np.testing.assert_array_equal(verdict.envelope_upper, allowed[:3])
        np.testing.assert_array_equal(verdict.envelope_lower, -allowed[3:])
    assert any(v.violation for v in verdicts)  # the source's optimum is beyond the envelope
    # and the streamed verdicts are the offline evaluation's (a second algorithm: sparse tables)
    offline = evaluate(EAGER_2016, expected.force / STANDARD_GRAVITY, period)
    np.testing.assert_array_equal(np.array([v.side_violated for v in verdicts]), offline.violated)
    np.testing.assert_allclose(
        np.array([v.side_margin for v in verdicts]).min(axis=0), offline.margin, atol=1e-12
    )
    np.testing.assert_allclose(verdicts[-1].violated_time, offline.violated_seconds, atol=1e-9)
    levels = {d.status[0].level for d in collector.of('/diagnostics')}
    assert bytes([2]) in levels


def publish(publisher, stamp: float, force: np.ndarray) -> None:
    linear = Vector3(x=float(force[0]), y=float(force[1]), z=float(force[2]))
    publisher.publish(AccelStamped(header=header(stamp, 'passenger'), accel=Accel(linear=linear)))


def test_ride_safety_watchdog_and_nan(ros_context) -> None:
    period = 0.01
    collector = Collector(ros_context)
    safety = RideSafetyNode(
        context=ros_context,
        parameter_overrides=[
            Parameter('period', value=period),
            Parameter('stale_after', value=0.2),
            Parameter('source', value='accel_source'),
        ],
    )
    source = Node('accel_source', context=ros_context)
    publisher = source.create_publisher(AccelStamped, 'ride/seat_accel', QOS)
    spinner = Spinner(ros_context, [collector, safety, source])
    try:
        wait_for(lambda: publisher.get_subscription_count() >= 2, TIMEOUT, 'subscribers')
        rest = np.array([0.0, 0.0, STANDARD_GRAVITY])
        for k in range(10):
            publish(publisher, k * period, rest)
        publish(publisher, 10 * period, np.array([0.0, np.nan, STANDARD_GRAVITY]))
        publish(publisher, 11 * period, rest)
        wait_for(lambda: collector.count('ride/safety') >= 12, TIMEOUT, 'twelve verdicts')
        # then the stream stops: the watchdog says so within a deadline
        wait_for(
            lambda: any(m.stale for m in collector.of('ride/safety')), TIMEOUT, 'a stale verdict'
        )
        wait_for(
            lambda: any(
                d.status[0].level == bytes([2]) and 'stale' in d.status[0].message
                for d in collector.of('/diagnostics')
            ),
            TIMEOUT,
            'a stale ERROR on /diagnostics',
        )
    finally:
        spinner.stop()
        source.destroy_node()
        safety.destroy_node()
        collector.destroy_node()
    verdicts = collector.of('ride/safety')
    levels = [v.level for v in verdicts[:12]]
    assert levels == [RideSafety.OK] * 10 + [RideSafety.ERROR, RideSafety.OK]
    assert verdicts[10].unknown_samples == 1
    assert np.isnan(verdicts[10].acceleration[1])
    stale = next(v for v in verdicts if v.stale)
    assert stale.level == RideSafety.ERROR


def test_ride_safety_at_rate_0_still_finds_a_stream_that_stops(ros_context) -> None:
    # the watchdog ride.py sets for rate 0 waits out the replay's pauses, and no longer
    period = 0.01
    collector = Collector(ros_context)
    safety = RideSafetyNode(
        context=ros_context,
        parameter_overrides=[
            Parameter('period', value=period),
            Parameter('stale_after', value=stale_after(0.0, period)),
            Parameter('source', value='accel_source'),
        ],
    )
    source = Node('accel_source', context=ros_context)
    publisher = source.create_publisher(AccelStamped, 'ride/seat_accel', QOS)
    spinner = Spinner(ros_context, [collector, safety, source])
    try:
        wait_for(lambda: publisher.get_subscription_count() >= 2, TIMEOUT, 'subscribers')
        for k in range(10):
            publish(publisher, k * period, np.array([0.0, 0.0, STANDARD_GRAVITY]))
        stopped = time.monotonic()
        wait_for(lambda: collector.count('ride/safety') >= 10, TIMEOUT, 'ten verdicts')
        wait_for(
            lambda: any(m.stale and m.samples for m in collector.of('ride/safety')),
            TIMEOUT,
            'a stale verdict',
        )
        silent = time.monotonic() - stopped
    finally:
        spinner.stop()
        source.destroy_node()
        safety.destroy_node()
        collector.destroy_node()
    stale = next(v for v in collector.of('ride/safety') if v.stale and v.samples)
    assert stale.level == RideSafety.ERROR
    assert stale.samples == 10
    assert silent >= RATE_0_SILENCE


def test_ride_replay_refuses_a_singular_profile(ros_context, data: Path, tmp_path: Path) -> None:
    params = tmp_path / 'params.json'
    params.write_text('{"alpha_s": 0.45}')
    from kinestream.core.errors import RideError  # noqa: PLC0415

    with pytest.raises(RideError, match='singular'):
        RideReplay(
            context=ros_context,
            parameter_overrides=[
                Parameter('ride', value=str(data / 'winx' / 'winx_ride.json')),
                Parameter('params', value=str(params)),
            ],
        )
