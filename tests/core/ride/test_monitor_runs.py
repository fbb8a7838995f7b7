"""The online monitor's runs: only a reset or the source's announcement starts a new one."""

from __future__ import annotations

import numpy as np
import pytest

from kinestream.core.errors import RideError
from kinestream.core.ride.envelope import EAGER_2016
from kinestream.core.ride.monitor import Level, SafetyMonitor

PERIOD = 0.01
REST = np.array([0.0, 0.0, 1.0])
HIGH = np.array([0.0, 0.0, 5.7])  # beyond the envelope after a second or so


def ride_with_history(monitor: SafetyMonitor, samples: int = 300) -> None:
    """Samples 0 .. ``samples`` - 1: a missing one at 5, then 3 s at 5.7 g (a violation)."""
    for k in range(samples):
        if k != 5:
            monitor.update(k * PERIOD, HIGH if k > 10 else REST)


def test_monitor_refuses_a_stamp_that_goes_back() -> None:
    # the attack of issue 14: samples stamped far ahead, then the real stream again
    monitor = SafetyMonitor(EAGER_2016, period=PERIOD)
    ride_with_history(monitor)
    before = monitor.status
    assert before.violated_seconds[2] > 0
    assert before.unknown == 1
    for k in range(20):
        monitor.update(1e6 + k * PERIOD, REST)
    status = monitor.update(300 * PERIOD, REST)  # the stream resumes: behind the last stamp
    assert status.level is Level.ERROR
    assert 'rejected' in status.message
    assert monitor.runs == 1
    assert status.rejected == 1
    assert status.unknown >= before.unknown  # nothing of the history is forgotten
    np.testing.assert_array_equal(status.violated_seconds, monitor.status.violated_seconds)
    assert status.violated_seconds[2] == before.violated_seconds[2]
    assert status.samples > before.samples


def test_monitor_refuses_a_restart_that_was_not_announced() -> None:
    monitor = SafetyMonitor(EAGER_2016, period=PERIOD)
    ride_with_history(monitor)
    before = monitor.status
    for k in range(50):  # the ride from the start again, unannounced
        status = monitor.update(k * PERIOD, REST)
        assert status.level is Level.ERROR
    assert status.rejected == 50
    assert monitor.restart_pending
    monitor.cancel_restart()  # no announcement in time: they stay rejected
    assert not monitor.restart_pending
    assert monitor.runs == 1
    assert status.samples == before.samples
    np.testing.assert_array_equal(status.violated_seconds, before.violated_seconds)
    assert monitor.update(50 * PERIOD, REST).rejected == 51  # and the next one too


def test_monitor_starts_a_new_run_when_the_restart_is_announced_first() -> None:
    monitor = SafetyMonitor(EAGER_2016, period=PERIOD)
    ride_with_history(monitor)
    monitor.announce_restart()
    assert monitor.restart_pending
    assert monitor.runs == 1
    status = monitor.update(0.0, REST)
    assert monitor.runs == 2
    assert status.run == 2
    assert status.level is Level.OK
    assert status.samples == 1
    assert status.rejected == status.unknown == 0
    assert status.violated_seconds.sum() == 0
    assert not monitor.restart_pending
    assert monitor.update(0.5 * PERIOD, REST).level is Level.ERROR  # a step back: rejected


def test_monitor_adopts_the_samples_that_came_before_the_announcement() -> None:
    monitor = SafetyMonitor(EAGER_2016, period=PERIOD)
    ride_with_history(monitor)
    for k in range(30):  # the replay looped; its status says so a moment later
        assert monitor.update(k * PERIOD, REST).level is Level.ERROR
    status = monitor.announce_restart()
    assert monitor.runs == 2
    assert status.samples == 30
    assert status.rejected == 0
    assert status.level is Level.OK
    assert monitor.update(30 * PERIOD, REST).samples == 31


def test_monitor_forgets_a_stray_sample_that_went_back() -> None:
    monitor = SafetyMonitor(EAGER_2016, period=PERIOD)
    for k in range(10):
        monitor.update(k * PERIOD, REST)
    assert monitor.update(5 * PERIOD, REST).rejected == 1  # out of order
    assert monitor.update(10 * PERIOD, REST).level is Level.OK  # the stream goes on
    assert not monitor.restart_pending
    monitor.announce_restart()  # an announcement now arms the next sample that goes back
    assert monitor.runs == 1


def test_monitor_reset_starts_a_new_run() -> None:
    monitor = SafetyMonitor(EAGER_2016, period=PERIOD)
    ride_with_history(monitor)
    status = monitor.reset()
    assert status.run == monitor.runs == 2
    assert status.level is Level.ERROR
    assert status.samples == 0
    assert 'reset' in status.message
    assert monitor.update(0.0, REST).level is Level.OK


def test_monitor_refuses_another_publisher_and_says_so_after() -> None:
    monitor = SafetyMonitor(EAGER_2016, period=PERIOD)
    for k in range(10):
        monitor.update(k * PERIOD, REST)
    status = monitor.refuse('sample of intruder refused')
    assert status.level is Level.ERROR
    assert status.rejected == status.foreign == 1
    assert status.samples == 10
    status = monitor.update(10 * PERIOD, REST)
    assert status.level is Level.WARN
    assert 'another publisher' in status.message


def test_monitor_watchdog_limit_is_seconds() -> None:
    # at 1 kHz a silence of a few periods is jitter, not a stale stream
    monitor = SafetyMonitor(EAGER_2016, period=0.001, stale_after=0.25)
    monitor.update(0.0, REST)
    assert not monitor.check(0.2).stale
    assert monitor.check(0.26).stale


def test_monitor_stop_is_a_stale_error() -> None:
    monitor = SafetyMonitor(EAGER_2016, period=PERIOD)
    monitor.update(0.0, REST)
    status = monitor.stop()
    assert status.level is Level.ERROR
    assert status.stale
    assert status.samples == 1
    assert 'stopped' in status.message


def test_monitor_refuses_a_watchdog_limit_that_is_not_positive() -> None:
    with pytest.raises(RideError, match='stale_after'):
        SafetyMonitor(EAGER_2016, period=PERIOD, stale_after=-1.0)
