"""The two-stage min/max criterion on hand-solved problems."""

from __future__ import annotations

import numpy as np

from kinestream.core.muscles.recruitment.highs import new_highs
from kinestream.core.muscles.recruitment.min_max import MIN_MAX_SLACK, min_max
from kinestream.core.muscles.recruitment.programme import Programme
from kinestream.core.muscles.recruitment.solution import SolverStatus

# a1 + a2 + c = target; a3 acts on nothing: the least maximum leaves it anywhere
# in [0, t], the second stage takes the least sum a^2 (a3 = 0)
COEFFICIENTS = np.array([[1.0, 1.0, 0.0, 1.0]])
BOUNDS = np.array([[0.0, 1.0], [0.0, 1.0], [0.0, 1.0], [-1.0, 1.0]])


def test_min_max_least_largest_activation_then_least_squares() -> None:
    # cost t + |c| with a1 = a2 = t = (1 - c) / 2: least at c = 0, t = 0.5
    x, overflow, status, _ = min_max(
        new_highs(), Programme(1, 3), COEFFICIENTS, np.array([1.0]), BOUNDS, muscles=3
    )
    assert status == SolverStatus.SOLVED
    np.testing.assert_allclose(x, [0.5, 0.5, 0.0, 0.0], atol=MIN_MAX_SLACK)
    np.testing.assert_allclose(overflow, [0.0], atol=1e-9)


def test_min_max_beyond_capacity_overflows() -> None:
    # at most 1 + 1 + 1 = 3 of a target 4: everything at its upper bound, 1 overflows
    x, overflow, status, _ = min_max(
        new_highs(), Programme(1, 3), COEFFICIENTS, np.array([4.0]), BOUNDS, muscles=3
    )
    assert status == SolverStatus.SOLVED
    np.testing.assert_allclose(x, [1.0, 1.0, 0.0, 1.0], atol=1e-6)
    np.testing.assert_allclose(overflow, [1.0], atol=1e-9)


def test_min_max_tie_break_does_not_depend_on_the_frames_before() -> None:
    # frame after frame on one block's solvers (warm) and each frame on new ones (cold); the
    # LP is degenerate (several optimal vertices trade a control for an activation below the
    # maximum), so the warm basis may pick another: equal to 1e-4, not to rounding
    rng = np.random.default_rng(3)
    equations, muscles = 3, 10
    coefficients = np.hstack([rng.normal(size=(equations, muscles)), np.eye(equations)[:, :1]])
    bounds = np.vstack([np.tile([0.0, 1.0], (muscles, 1)), [[-1.0, 1.0]]])
    highs, programme = new_highs(), Programme(equations, muscles)
    for frame in range(200):
        target = 4.0 * np.sin(0.3 * frame + np.arange(equations)) * rng.random()
        warm = min_max(highs, programme, coefficients, target, bounds, muscles=muscles)
        cold = min_max(
            new_highs(),
            Programme(equations, muscles),
            coefficients,
            target,
            bounds,
            muscles=muscles,
        )
        assert warm[2] == cold[2] == SolverStatus.SOLVED
        np.testing.assert_allclose(warm[0], cold[0], atol=1e-4)
        np.testing.assert_allclose(warm[1], cold[1], atol=1e-4)
