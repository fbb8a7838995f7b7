"""The safety monitor node takes its stream from one publisher, and starts a new run only when told.

Issue 14: a second participant published 20 samples stamped 1e6 s on
/ride/seat_accel; when the real stream resumed the monitor took it for a new
run and forgot its violations and unknown samples.
"""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING

import numpy as np
from conftest import Spinner, wait_for
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Accel, AccelStamped, Vector3
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from kinestream.core.graph import STATUS
from kinestream.core.ride.parameters import STANDARD_GRAVITY
from kinestream.nodes.joint_messages import header
from kinestream.nodes.qos_profiles import qos_profile
from kinestream.nodes.ride_replay import RideReplay
from kinestream.nodes.ride_safety import RideSafetyNode
from kinestream_msgs.msg import ReplayStatus, RideSafety

if TYPE_CHECKING:
    from pathlib import Path

TIMEOUT = 30.0  # s
PERIOD = 0.01  # s
QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
REST = np.array([0.0, 0.0, STANDARD_GRAVITY])
HIGH = 5.7 * REST  # beyond the envelope after about a second


class Source(Node):
    """A publisher of seat accelerations (and, for the replay, its status) under a node name."""

    def __init__(self, context: object, name: str) -> None:
        super().__init__(name, context=context)
        self.accel = self.create_publisher(AccelStamped, 'ride/seat_accel', QOS)
        self.status = self.create_publisher(ReplayStatus, 'ride/replay_status', qos_profile(STATUS))

    def send(self, stamp: float, force: np.ndarray) -> None:
        linear = Vector3(x=float(force[0]), y=float(force[1]), z=float(force[2]))
        self.accel.publish(
            AccelStamped(header=header(stamp, 'passenger'), accel=Accel(linear=linear))
        )

    def announce(self, *, loops: int, next_frame: int) -> None:
        self.status.publish(
            ReplayStatus(state=ReplayStatus.PLAYING, loops_completed=loops, next_frame=next_frame)
        )


class Verdicts(Node):
    """Keeps every verdict and diagnostic of the monitor; calls its reset service."""

    def __init__(self, context: object) -> None:
        super().__init__('verdicts', context=context)
        self.lock = threading.Lock()
        self.safety: list[RideSafety] = []
        self.diagnostics: list[DiagnosticArray] = []
        self.create_subscription(RideSafety, 'ride/safety', self._keep(self.safety), QOS)
        self.create_subscription(DiagnosticArray, '/diagnostics', self._keep(self.diagnostics), QOS)
        self.reset = self.create_client(Trigger, '/ride_safety/reset')

    def _keep(self, into: list):
        def keep(message: object) -> None:
            with self.lock:
                into.append(message)

        return keep

    def of_samples(self) -> list[RideSafety]:
        """The verdicts on samples (not the watchdog's or a reset's)."""
        with self.lock:
            return [v for v in self.safety if not v.stale and v.message != RESET_MESSAGE]

    def wait(self, count: int, what: str) -> list[RideSafety]:
        wait_for(lambda: len(self.of_samples()) >= count, TIMEOUT, what)
        return self.of_samples()


RESET_MESSAGE = 'reset: no sample of the new run yet'


def monitor(context: object, **parameters: object) -> RideSafetyNode:
    overrides = {'period': PERIOD, 'stale_after': 1e3, **parameters}
    return RideSafetyNode(
        context=context,
        parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()],
    )


def test_ride_safety_refuses_a_second_publisher(ros_context) -> None:
    safety = monitor(ros_context)
    replay = Source(ros_context, 'ride_replay')
    intruder = Source(ros_context, 'intruder')
    verdicts = Verdicts(ros_context)
    spinner = Spinner(ros_context, [safety, replay, intruder, verdicts])
    try:
        wait_for(lambda: replay.accel.get_subscription_count() >= 1, TIMEOUT, 'the monitor')
        wait_for(lambda: intruder.accel.get_subscription_count() >= 1, TIMEOUT, 'the monitor')
        for k in range(200):  # a missing sample at 5, and 1.9 s at 5.7 g: a violation
            if k != 5:
                replay.send(k * PERIOD, HIGH if k > 10 else REST)
        before = verdicts.wait(199, 'the ride so far')[-1]
        assert before.violated_time[2] > 0
        assert before.unknown_samples == 1
        for k in range(20):
            intruder.send(1e6 + k * PERIOD, REST)
        refused = verdicts.wait(219, "the intruder's verdicts")[199:]
        for k in range(200, 250):  # the real stream goes on
            replay.send(k * PERIOD, REST)
        final = verdicts.wait(269, 'the rest of the ride')[-1]
        wait_for(
            lambda: any(
                kv.key == 'samples of other publishers refused' and kv.value == '20'
                for d in list(verdicts.diagnostics)
                for kv in d.status[0].values
            ),
            TIMEOUT,
            'the refused samples on /diagnostics',
        )
    finally:
        spinner.stop()
        for node in (verdicts, intruder, replay, safety):
            node.destroy_node()
    assert [v.level for v in refused] == [RideSafety.ERROR] * 20
    assert all('intruder' in v.message and 'refused' in v.message for v in refused)
    assert [v.rejected_samples for v in refused] == list(range(1, 21))
    assert all(v.samples == before.samples for v in refused)
    # the run went on: its history kept, the intruder's samples counted as refused
    assert final.samples == 250
    assert final.unknown_samples == 1
    assert final.rejected_samples == 20
    np.testing.assert_array_equal(final.violated_time, before.violated_time)
    assert final.level == RideSafety.WARN  # within the envelope, violated earlier
    errors = [d.status[0] for d in verdicts.diagnostics if d.status[0].level == bytes([2])]
    assert any('intruder' in e.message for e in errors)


def test_ride_safety_starts_a_new_run_only_when_told(ros_context) -> None:
    safety = monitor(ros_context, restart_grace=0.5)
    replay = Source(ros_context, 'ride_replay')
    verdicts = Verdicts(ros_context)
    spinner = Spinner(ros_context, [safety, replay, verdicts])
    try:
        wait_for(lambda: replay.accel.get_subscription_count() >= 1, TIMEOUT, 'the monitor')
        wait_for(verdicts.reset.service_is_ready, TIMEOUT, 'the reset service')
        replay.announce(loops=0, next_frame=0)
        wait_for(lambda: safety._replay is not None, TIMEOUT, "the replay's status")
        for k in range(100):
            replay.send(k * PERIOD, REST)
        verdicts.wait(100, 'the first run')
        # stamps back to 0, unannounced: refused, and still refused once the grace is over
        for k in range(10):
            replay.send(k * PERIOD, REST)
        unannounced = verdicts.wait(110, 'the unannounced samples')[100:]
        wait_for(lambda: not safety.monitor.restart_pending, TIMEOUT, 'the grace to end')
        replay.send(10 * PERIOD, REST)
        after_grace = verdicts.wait(111, 'a sample after the grace')[-1]
        # an explicit reset: a new run
        future = verdicts.reset.call_async(Trigger.Request())
        wait_for(future.done, TIMEOUT, 'the reset')
        for k in range(20):
            replay.send(k * PERIOD, REST)
        reset_run = verdicts.wait(131, 'the run after the reset')[111:]
        # the replay loops: its samples first, its status a moment later
        for k in range(10):
            replay.send(k * PERIOD, REST)
        verdicts.wait(141, 'the looped samples')
        replay.announce(loops=1, next_frame=10)
        wait_for(lambda: safety.monitor.runs == 3, TIMEOUT, 'the loop adopted')
        replay.send(10 * PERIOD, REST)
        looped = verdicts.wait(142, 'a sample after the loop')[-1]
        # the replay seeks back: its status first
        replay.announce(loops=1, next_frame=0)
        wait_for(lambda: safety.monitor.restart_pending, TIMEOUT, 'the seek announced')
        for k in range(5):
            replay.send(k * PERIOD, REST)
        sought = verdicts.wait(147, 'the samples after the seek')[142:]
    finally:
        spinner.stop()
        for node in (verdicts, replay, safety):
            node.destroy_node()
    assert all(v.level == RideSafety.ERROR and 'rejected' in v.message for v in unannounced)
    assert [v.rejected_samples for v in unannounced] == list(range(1, 11))
    assert after_grace.samples == 100  # the same run: 10 * PERIOD is behind its last stamp
    assert after_grace.rejected_samples == 11
    assert future.result().success
    assert [v.samples for v in reset_run] == list(range(1, 21))
    assert all(v.rejected_samples == 0 and v.level == RideSafety.OK for v in reset_run)
    assert looped.samples == 11
    assert looped.rejected_samples == 0
    assert [(v.samples, v.rejected_samples, v.level) for v in sought] == [
        (k, 0, RideSafety.OK) for k in range(1, 6)
    ]
    assert any(v.message == RESET_MESSAGE for v in verdicts.safety)


def test_ride_safety_follows_a_looping_replay(ros_context, data: Path) -> None:
    safety = monitor(ros_context)
    verdicts = Verdicts(ros_context)
    spinner = Spinner(ros_context, [safety, verdicts])
    replay = RideReplay(
        context=ros_context,
        parameter_overrides=[
            Parameter('ride', value=str(data / 'winx' / 'winx_ride.json')),
            Parameter('duration', value=2.0),  # 201 samples a loop; a status a second
            Parameter('rate', value=1.0),
            Parameter('loop', value=True),
            Parameter('wait_topics', value=['ride/seat_accel=1']),
            Parameter('wait_for_subscribers', value=1),
        ],
    )
    spinner.add(replay)
    try:
        wait_for(lambda: safety.monitor.runs >= 3, TIMEOUT, 'two loops, each a new run')
        runs = safety.monitor.runs
        seen = []

        def going() -> bool:
            # a status of a run well after its announcement (within a second of the loop's
            # start) and before its end (where the next loop's first sample waits for its own)
            status = safety.monitor.status
            if status.run >= runs and 130 <= status.samples <= 180:
                seen.append(status)
            return bool(seen)

        wait_for(going, TIMEOUT, 'a new run going on', poll=0.02)
        status = seen[0]
    finally:
        spinner.stop()
        for node in (replay, verdicts, safety):
            node.destroy_node()
    assert status.run >= runs
    assert status.rejected == 0  # the loop's first samples, refused until announced, adopted
    assert status.level != RideSafety.ERROR or status.violated.any()
