"""ride.py's safety monitor at 1 kHz, and when the graph is torn down after the replay crashed.

Issue 14: at 1 kHz the monitor's fixed 3-period watchdog raised about one
false stale ERROR a second; when ride.py tore the graph down after a replay
crash, the recording held no ERROR verdict.
"""

from __future__ import annotations

import os
import signal
import threading
from typing import TYPE_CHECKING

from conftest import Spinner, decoded, gentle_ride, wait_for
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from kinestream.launch.processes import node_processes
from kinestream_msgs.msg import RideSafety

if TYPE_CHECKING:
    from pathlib import Path

TIMEOUT = 120.0  # s


def node_process(parent: int, module: str) -> int:
    """The process id of node ``kinestream.nodes.<module>`` started by process ``parent``."""
    return next(
        (p for p, m in node_processes(parent).items() if m == f'kinestream.nodes.{module}'), 0
    )


def test_ride_at_1_khz_in_real_time_is_never_stale(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    process = gentle_ride(
        tmp_path, '--period', '0.001', '--duration', '5', '--rate', '1', '--record', str(bag)
    )
    _, stderr = process.communicate(timeout=TIMEOUT)
    assert process.returncode == 0, stderr
    verdicts = decoded(bag, '/ride/safety')
    assert [v for v in verdicts if not v.stale][-1].samples == 5001
    assert [v.message for v in verdicts if v.stale and v.samples] == []


class Verdicts(Node):
    """Counts the monitor's verdicts on samples, live."""

    def __init__(self, context: object) -> None:
        super().__init__('verdict_watch', context=context)
        self.lock = threading.Lock()
        self.samples = 0
        qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
        self.create_subscription(RideSafety, '/ride/safety', self._keep, qos)

    def _keep(self, verdict: RideSafety) -> None:
        with self.lock:
            self.samples = max(self.samples, verdict.samples)


def test_ride_records_an_error_when_the_replay_crashes(ros_context, tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    watch = Verdicts(ros_context)
    spinner = Spinner(ros_context, [watch])
    # at rate 0 the watchdog waits 10 s: it cannot be what puts the ERROR in the recording
    process = gentle_ride(tmp_path, '--duration', '180', '--rate', '0', '--record', str(bag))
    try:
        wait_for(lambda: watch.samples >= 500, TIMEOUT, 'the ride under way')
        replay = node_process(process.pid, 'ride_replay')
        assert replay, 'no ride_replay process'
        os.kill(replay, signal.SIGKILL)
        _, stderr = process.communicate(timeout=TIMEOUT)
    finally:
        spinner.stop()
        watch.destroy_node()
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
            process.communicate(timeout=TIMEOUT)
    assert process.returncode != 0
    assert 'ride_replay exited with -9' in stderr
    verdicts = decoded(bag, '/ride/safety')
    judged = [v for v in verdicts if not v.stale]
    assert 500 <= judged[-1].samples < 18001  # killed during the ride
    assert not any(v.level == RideSafety.ERROR for v in judged)  # the ride was within the envelope
    last = verdicts[-1]
    assert (last.level, last.stale, last.samples) == (RideSafety.ERROR, True, judged[-1].samples), (
        last.message,
        stderr,
    )
    assert 'monitor stopped' in last.message
