"""The duration-dependent envelope on synthetic signals, offline and online."""

from __future__ import annotations

import numpy as np
import pytest

from kinestream.core.errors import RideError
from kinestream.core.ride.envelope import EAGER_2016, Envelope, Rule, evaluate
from kinestream.core.ride.monitor import Level, SafetyMonitor

PERIOD = 0.01  # s
AXIS = {'x': 0, 'y': 1, 'z': 2}


def plateau(axis: str, level: float, duration: float, *, period: float = PERIOD) -> np.ndarray:
    """(N, 3) seated at rest (z = 1 g) for 40 s, with ``level`` g on ``axis`` for ``duration`` s."""
    force = np.zeros((round(40.0 / period), 3))
    force[:, 2] = 1.0
    start = round(5.0 / period)
    force[start : start + round(duration / period), AXIS[axis]] = level
    return force


def online(force: np.ndarray, period: float = PERIOD) -> tuple[np.ndarray, np.ndarray, list]:
    """The monitor's violated flags (N, 6), margins (N, 6) and levels over the samples."""
    monitor = SafetyMonitor(EAGER_2016, period=period)
    statuses = [monitor.update(k * period, sample) for k, sample in enumerate(force)]
    return (
        np.array([s.violated for s in statuses]),
        np.array([s.margin for s in statuses]),
        [s.level for s in statuses],
    )


# (axis, level g, duration s, safe): verdicts that do not depend on the rule between rows
CASES = [
    ('z', 5.5, 0.1, True),
    ('z', 5.5, 1.0, False),
    ('z', 1.9, 20.0, True),
    ('z', 3.0, 20.0, False),
    ('z', -1.9, 0.1, True),
    ('z', -1.9, 1.0, False),
    ('z', -1.0, 20.0, True),
    ('z', -1.3, 20.0, False),
    ('x', 5.5, 0.1, True),
    ('x', 5.5, 1.0, False),
    ('x', 2.4, 20.0, True),
    ('x', 3.0, 20.0, False),
    ('x', -1.9, 0.1, True),
    ('x', -1.9, 1.0, False),
    ('x', -1.4, 20.0, True),
    ('x', -1.6, 20.0, False),
    ('y', 2.9, 0.1, True),
    ('y', 2.9, 1.0, False),
    ('y', 1.9, 20.0, True),
    ('y', 2.4, 20.0, False),
    ('y', -2.9, 0.1, True),
    ('y', -2.9, 1.0, False),
    ('y', -1.9, 20.0, True),
    ('y', -2.4, 20.0, False),
]


@pytest.mark.parametrize(('axis', 'level', 'duration', 'safe'), CASES)
def test_envelope_verdict_on_plateaus(axis: str, level: float, duration: float, safe: bool) -> None:
    force = plateau(axis, level, duration)
    verdict = evaluate(EAGER_2016, force, PERIOD)
    assert verdict.safe is safe
    side = AXIS[axis] + (3 if level < 0 else 0)
    assert (verdict.margin[side] < 0) is not safe
    violated, _, levels = online(force)
    assert violated.any() is not safe
    assert (Level.ERROR in levels) is not safe


# the documented rule: log-linear between rows, the run timed by its samples (sample and hold)
RULE_CASES = [
    # z+ allows 5.5 g up to sqrt(0.2 * 1.5) = 0.548 s (linear in time would allow it to 0.85 s)
    (5.5, 0.50, True),
    (5.5, 0.60, False),
    # and 3.5 g up to sqrt(1.5 * 12) = 4.24 s (linear in time: 6.75 s)
    (3.5, 4.0, True),
    (3.5, 4.5, False),
    # the > 12 s row holds for any longer exposure
    (2.05, 11.0, True),
    (2.05, 13.0, False),
    (2.0, 30.0, True),
    # the 0.2 s row holds for any shorter one, a single sample included
    (6.0, 0.01, True),
    (6.1, 0.01, False),
]


@pytest.mark.parametrize(('level', 'duration', 'safe'), RULE_CASES)
def test_envelope_rule_between_rows(level: float, duration: float, safe: bool) -> None:
    verdict = evaluate(EAGER_2016, plateau('z', level, duration), PERIOD)
    assert verdict.safe is safe


def test_envelope_times_runs_by_their_samples() -> None:
    # 0.1 s samples: 5 samples (0.5 s) at 5.5 g pass, 6 samples (0.6 s) fail
    for samples, safe in ((5, True), (6, False)):
        force = plateau('z', 5.5, samples * 0.1, period=0.1)
        assert evaluate(EAGER_2016, force, 0.1).safe is safe


def test_envelope_allowed_levels() -> None:
    allowed = EAGER_2016.allowed(np.array([0.05, 0.2, np.sqrt(0.3), 1.5, np.sqrt(18.0), 12, 60]))
    np.testing.assert_allclose(allowed[2], [6.0, 6.0, 5.5, 5.0, 3.5, 2.0, 2.0])
    np.testing.assert_allclose(allowed[5], [2.0, 2.0, 1.75, 1.5, 1.3, 1.1, 1.1])


def test_envelope_step_rule() -> None:
    envelope = Envelope(
        durations=np.array([1.5]),
        upper=np.array([[5.0], [2.5], [5.0]]),
        lower=np.array([[-1.5], [-2.5], [-1.5]]),
        rule=Rule.STEP,
    )
    allowed = envelope.allowed(np.array([0.2, 1.5, 1.6]))
    np.testing.assert_array_equal(allowed[0], [np.inf, np.inf, 5.0])


def test_envelope_margin_and_exposure() -> None:
    verdict = evaluate(EAGER_2016, plateau('z', 1.9, 20.0), PERIOD)
    assert verdict.margin[2] == pytest.approx(0.1)
    assert verdict.level[2] == pytest.approx(1.9)
    assert verdict.exposure[2] == pytest.approx(12.0)  # every exposure longer counts as 12 s
    verdict = evaluate(EAGER_2016, plateau('z', 3.0, 20.0), PERIOD)
    # 3 g is allowed for 6.1 s (log-linear from 5 g at 1.5 s to 2 g at 12 s): beyond for the rest
    allowed_for = 1.5 * (12 / 1.5) ** ((5.0 - 3.0) / (5.0 - 2.0))
    assert verdict.violated_seconds[2] == pytest.approx(20.0 - allowed_for, abs=2 * PERIOD)


def test_envelope_time_beyond_counts_a_sample_once() -> None:
    # 3 s of x at -2.5 g and y at +3.5 g together: beyond the 0.2 s row (-2 g, +3 g) from
    # their first sample, so each side is beyond for 3 s and the ride for 3 s, not 6
    force = plateau('x', -2.5, 3.0)
    force[:, 1] = plateau('y', 3.5, 3.0)[:, 1]
    verdict = evaluate(EAGER_2016, force, PERIOD)
    np.testing.assert_allclose(verdict.violated_seconds, [0.0, 3.0, 0.0, 3.0, 0.0, 0.0])
    assert verdict.beyond_seconds == pytest.approx(3.0)
    monitor = SafetyMonitor(EAGER_2016, period=PERIOD)
    for k, sample in enumerate(force):
        status = monitor.update(k * PERIOD, sample)
    np.testing.assert_allclose(status.violated_seconds, verdict.violated_seconds)
    assert status.beyond_seconds == pytest.approx(3.0)
    assert status.message == 'within the envelope; violated for 3.00 s earlier'


@pytest.mark.parametrize('seed', [1, 2, 3])
def test_monitor_equals_offline_verdict(seed: int) -> None:
    rng = np.random.default_rng(seed)
    period = 0.05
    force = np.cumsum(rng.normal(0.0, 0.08, (3000, 3)), axis=0) + np.array([1.0, 0.0, 1.0])
    force[rng.integers(0, 3000, 20), rng.integers(0, 3, 20)] = np.nan
    verdict = evaluate(EAGER_2016, force, period)
    violated, margins, _ = online(force, period)
    assert verdict.violated.any()
    np.testing.assert_array_equal(violated, verdict.violated)
    np.testing.assert_allclose(margins.min(axis=0), verdict.margin, atol=1e-12)
    np.testing.assert_array_equal(np.isnan(force).any(axis=1), verdict.invalid)


def test_envelope_nan_is_flagged_not_safe() -> None:
    force = plateau('z', 1.0, 1.0)
    force[100, 1] = np.nan
    verdict = evaluate(EAGER_2016, force, PERIOD)
    assert not verdict.safe
    assert verdict.invalid[100]
    assert verdict.invalid.sum() == 1
    _, _, levels = online(force)
    assert levels[100] is Level.ERROR
    assert levels[101] is Level.OK


@pytest.mark.parametrize(
    'table',
    [
        {'durations': [1.5, 0.2], 'upper': [[6, 5]] * 3, 'lower': [[-2, -1]] * 3},
        {'durations': [0.2, 1.5], 'upper': [[5, 6]] * 3, 'lower': [[-2, -1]] * 3},
        {'durations': [0.2, 1.5], 'upper': [[6, 5]] * 2, 'lower': [[-2, -1]] * 2},
        {'durations': [0.2, 1.5], 'upper': [[6, np.nan]] * 3, 'lower': [[-2, -1]] * 3},
    ],
)
def test_envelope_refuses_bad_tables(table: dict) -> None:
    with pytest.raises(RideError, match='envelope'):
        Envelope(**{k: np.array(v, dtype=float) for k, v in table.items()})


def test_evaluate_refuses_bad_input() -> None:
    with pytest.raises(RideError, match=r'\(N, 3\)'):
        evaluate(EAGER_2016, np.zeros((10, 2)), PERIOD)
    with pytest.raises(RideError, match='period'):
        evaluate(EAGER_2016, np.zeros((10, 3)), -0.1)
