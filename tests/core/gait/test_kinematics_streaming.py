"""Streaming IK on the side step: what the IK node publishes, frame by frame, and which is valid."""

from __future__ import annotations

import logging
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
import pytest

from kinestream.core.capture.c3d import read_c3d
from kinestream.core.gait.filtering import CausalDifferentiator
from kinestream.core.gait.kinematics import (
    RESIDUAL_FACTOR,
    StreamingInverseKinematics,
    stream_inverse_kinematics,
)
from kinestream.core.model.custom import custom_leg_model
from kinestream.core.model.ik_setup import model_inverse_kinematics

if TYPE_CHECKING:
    from pathlib import Path

WINDOW = 9
FRAMES = 60  # of the side step's 203: enough for windows before and after a bad frame


@pytest.fixture(scope='module')
def side_step(data: Path):
    logging.disable(logging.WARNING)
    capture = read_c3d(data / 'custom' / 'ChgtDirection04.c3d')
    model = custom_leg_model(data / 'custom', height=1.78, mass=80.0)
    logging.disable(logging.NOTSET)
    ik = model_inverse_kinematics(model, capture.markers.labels)
    return capture, model, ik


def invalid_windows(bad: int, published: int) -> np.ndarray:
    """(P,) which published frames have frame ``bad`` in their window (frames p..p+WINDOW-1)."""
    p = np.arange(published)
    return (p <= bad) & (p + WINDOW - 1 >= bad)


def test_streaming_publishes_the_offline_ik_at_window_centres(side_step) -> None:
    """Stamps are the centre frames' times; values the offline IK's, differentiated causally."""
    capture, _, ik = side_step
    times, positions = capture.frame_times, capture.markers.positions
    streamed = stream_inverse_kinematics(ik, times, positions, rate=capture.point_rate)
    offline = ik.solve(positions)
    differentiator = CausalDifferentiator(capture.point_rate, window=WINDOW)
    estimates = [
        e
        for e in (differentiator.push(t, q) for t, q in zip(times, offline.q, strict=True))
        if e is not None
    ]
    lag = (WINDOW - 1) // 2
    assert len(streamed.times) == len(times) - WINDOW + 1
    np.testing.assert_array_equal(streamed.times, times[lag : len(times) - lag])
    for k, name in enumerate(('q', 'u', 'udot')):
        np.testing.assert_allclose(
            getattr(streamed, name), np.array([e[k + 1] for e in estimates]), rtol=0, atol=1e-12
        )
    np.testing.assert_array_equal(streamed.marker_rms, offline.rms[lag : len(times) - lag])
    assert streamed.valid.all()
    assert streamed.q.shape == (len(streamed.times), ik.multibody.nq)


@pytest.mark.parametrize('fault', ['foot occluded', 'heels swapped'])
def test_streaming_untrusted_frame_invalidates_its_windows(side_step, fault: str) -> None:
    """A frame whose coordinate lost its markers, or whose residual is far above the trial's."""
    capture, model, ik = side_step
    positions = capture.markers.positions[:FRAMES].copy()
    bad = 30
    labels = list(capture.markers.labels)
    if fault == 'foot occluded':
        foot = [labels.index(m.name) for m in model.markers if m.body == 'RFoot']
        positions[bad, foot] = np.nan
    else:  # the heels' labels swapped
        heels = [labels.index('RHEE'), labels.index('LHEE')]
        positions[bad, heels] = positions[bad, heels[::-1]]
    streamed = stream_inverse_kinematics(
        ik, capture.frame_times[:FRAMES], positions, rate=capture.point_rate
    )
    np.testing.assert_array_equal(streamed.valid, ~invalid_windows(bad, len(streamed.valid)))


def test_streaming_residual_gate_against_the_trusted_median(side_step) -> None:
    """The gate: RESIDUAL_FACTOR times the median RMS of the converged frames before."""
    capture, _, ik = side_step
    targets = capture.markers.positions[:20, ik.columns]
    stream = StreamingInverseKinematics(ik, capture.point_rate, window=WINDOW)
    for t, frame in zip(capture.frame_times[:20], targets, strict=True):
        stream.push(float(t), frame)
    fit = stream.previous
    assert fit is not None
    median = float(np.median(ik.solve(capture.markers.positions[:20]).rms))
    assert stream.trusted(fit)
    assert not stream.trusted(replace(fit, rms=1.01 * RESIDUAL_FACTOR * median))
    assert stream.trusted(replace(fit, rms=0.99 * RESIDUAL_FACTOR * median))


def test_kinematics_iteration_limit_is_not_converged_nor_trusted(side_step) -> None:
    capture, _, ik = side_step
    targets = capture.markers.positions[0, ik.columns]
    start = ik.initial_guess(targets)
    assert ik.solve_frame(targets, start, max_iterations=500).converged
    stopped = ik.solve_frame(targets, start, max_iterations=2)
    assert not stopped.converged
    stream = StreamingInverseKinematics(ik, capture.point_rate)
    assert not stream.trusted(stopped)


def test_kinematics_first_frame_is_the_best_of_many_random_starts(side_step) -> None:
    """A brute-force search from 24 random poses finds no lower cost than the first-frame solve."""
    capture, _, ik = side_step
    targets = capture.markers.positions[0, ik.columns]
    first = ik.first_frame(targets)
    assert first.converged
    rng = np.random.default_rng(12)
    rotational = ik.multibody.rotational
    costs = []
    for _ in range(24):
        start = np.where(rotational, rng.uniform(-np.pi, np.pi, ik.multibody.nq), 0.0)
        start = np.clip(start, ik.low, ik.high)
        fit = ik.solve_frame(targets, ik.initial_guess(targets, start), max_iterations=500)
        costs.append(fit.cost)
    print(
        f'\nfirst-frame cost {first.cost:.6e} m^2; random starts: best {min(costs):.6e}, '
        f'median {np.median(costs):.6e}'
    )
    assert first.cost <= min(costs) * (1 + 1e-6)
    # its unbounded rotations are wrapped to within pi of the reference pose
    assert np.all(np.abs(first.q - ik.reference)[ik.unbounded] <= np.pi)


def test_kinematics_frame_without_markers_is_held_then_the_first_frame_solve(side_step) -> None:
    """A frame with no marker holds q (flagged); the next is solved as a first frame, continuous."""
    capture, _, ik = side_step
    positions = capture.markers.positions[:40].copy()
    positions[[0, 20]] = np.nan
    result = ik.solve(positions)
    assert result.flagged[[0, 20]].all()
    assert not result.flagged[np.r_[1:20, 21:40]].any()
    np.testing.assert_array_equal(result.q[20], result.q[19])
    np.testing.assert_array_equal(result.q[1], ik.solve(positions[1:]).q[0])
    steps = np.abs(np.diff(result.q, axis=0))
    assert np.all(steps[20] <= 5 * np.median(steps, axis=0))
    streamed = stream_inverse_kinematics(
        ik, capture.frame_times[:40], positions, rate=capture.point_rate
    )
    np.testing.assert_array_equal(
        streamed.valid, ~(invalid_windows(0, 32) | invalid_windows(20, 32))
    )


def test_streaming_lasting_worse_fit_is_trusted_again(side_step) -> None:
    """Three markers that slip 30 cm for good: untrusted at first, the trial's new fit later."""
    capture, _, ik = side_step
    positions = capture.markers.positions.copy()
    positions[40:, ik.columns[:3], 0] += 0.3
    streamed = stream_inverse_kinematics(
        ik, capture.frame_times, positions, rate=capture.point_rate
    )
    lag = (WINDOW - 1) // 2
    assert streamed.valid[: 40 - 2 * lag].all()
    assert not streamed.valid[40 - lag]  # the slip: a sudden worse fit
    # no longer sudden once it is most of the history: valid again, not locked out
    assert streamed.valid[120:180].all()
