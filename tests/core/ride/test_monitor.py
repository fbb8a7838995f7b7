"""The online safety monitor: watchdog, stamps, gaps and status levels."""

from __future__ import annotations

import numpy as np
import pytest

from kinestream.core.errors import RideError
from kinestream.core.ride.envelope import EAGER_2016
from kinestream.core.ride.monitor import Level, SafetyMonitor

PERIOD = 0.01
REST = np.array([0.0, 0.0, 1.0])


def test_monitor_before_any_sample_is_error() -> None:
    monitor = SafetyMonitor(EAGER_2016, period=PERIOD)
    assert monitor.status.level is Level.ERROR
    assert monitor.check(0.0).stale


def test_monitor_watchdog_on_a_stream_that_stops() -> None:
    monitor = SafetyMonitor(EAGER_2016, period=PERIOD, stale_after=0.25)
    for k in range(100):
        assert monitor.update(k * PERIOD, REST).level is Level.OK
    last = 99 * PERIOD
    assert monitor.check(last + 0.24).level is Level.OK
    status = monitor.check(last + 0.26)
    assert status.level is Level.ERROR
    assert status.stale
    assert 'stale' in status.message
    # the stream comes back: judged again
    assert monitor.update(last + 27 * PERIOD, REST).level is Level.ERROR  # 26 samples missing
    assert monitor.status.unknown == 26
    assert monitor.update(last + 28 * PERIOD, REST).level is Level.OK


def test_monitor_rejects_stamps_out_of_order() -> None:
    monitor = SafetyMonitor(EAGER_2016, period=PERIOD)
    monitor.update(0.0, REST)
    monitor.update(PERIOD, REST)
    status = monitor.update(PERIOD, REST)
    assert status.level is Level.ERROR
    assert status.rejected == 1
    assert status.samples == 2


def test_monitor_warns_near_the_envelope_and_after_a_violation() -> None:
    monitor = SafetyMonitor(EAGER_2016, period=PERIOD, warn_margin=0.5)
    near = np.array([0.0, 0.0, 5.7])  # 0.3 g under the 0.2 s level
    assert monitor.update(0.0, near).level is Level.WARN
    stamp = PERIOD
    for _ in range(200):  # 2 s at 5.7 g: beyond the envelope
        status = monitor.update(stamp, near)
        stamp += PERIOD
    assert status.level is Level.ERROR
    assert status.violated[2]
    status = monitor.update(stamp, REST)
    assert status.level is Level.WARN
    assert 'violated' in status.message
    assert status.violated_seconds[2] > 1.0


def test_monitor_memory_is_bounded() -> None:
    monitor = SafetyMonitor(EAGER_2016, period=PERIOD)
    window = round(12.0 / PERIOD)
    for k in range(3 * window):  # increasing: every sample stays in the queue until it ages out
        monitor.update(k * PERIOD, REST * (1 + k * 1e-6))
    for queue in monitor._run.queues:
        assert queue.tail - queue.head <= window
        assert queue.value.size <= 2 * window + 2


@pytest.mark.parametrize(
    'options', [{'period': 0.0}, {'period': -1.0}, {'period': 0.01, 'stale_after': 0.0}]
)
def test_monitor_refuses_bad_options(options: dict) -> None:
    with pytest.raises(RideError, match='must be positive'):
        SafetyMonitor(EAGER_2016, **options)


@pytest.mark.parametrize('stamp', [np.nan, np.inf])
def test_monitor_rejects_a_stamp_that_is_not_a_time(stamp: float) -> None:
    monitor = SafetyMonitor(EAGER_2016, period=PERIOD)
    status = monitor.update(stamp, REST)
    assert status.level is Level.ERROR
    assert status.rejected == 1
    assert monitor.update(0.0, REST).level is Level.OK  # the stream goes on afterwards
