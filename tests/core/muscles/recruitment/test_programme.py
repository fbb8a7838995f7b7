"""A block's programme (OSQP, its active set, HiGHS with overflow) on hand-solved problems."""

from __future__ import annotations

import numpy as np

from kinestream.core.muscles.recruitment.highs import new_highs
from kinestream.core.muscles.recruitment.programme import PENALTY, Programme
from kinestream.core.muscles.recruitment.solution import SolverStatus

PATTERN = np.array([[True, True]])
COEFFICIENTS = np.array([[1.0, 1.0]])


def test_programme_least_squares_then_its_active_set() -> None:
    programme = Programme(PATTERN, overflow=False)
    bounds = np.array([[0.0, 0.5], [0.0, 10.0]])
    # min x1^2 + x2^2 with x1 + x2 = 2, x1 <= 0.5: x = (0.5, 1.5), by ADMM
    x, status, iterations = programme.least_squares(COEFFICIENTS, np.array([2.0]), bounds)
    assert status == SolverStatus.SOLVED
    assert iterations > 0
    np.testing.assert_allclose(x, [0.5, 1.5], atol=1e-4)
    # the next frame from the same active bounds: exact, without an ADMM iteration
    x, status, iterations = programme.least_squares(COEFFICIENTS, np.array([3.0]), bounds)
    assert (status, iterations) == (SolverStatus.SOLVED, 0)
    np.testing.assert_allclose(x, [0.5, 2.5], atol=1e-12)


def test_programme_least_squares_toward_a_point() -> None:
    programme = Programme(PATTERN, overflow=False)
    wide = np.array([[0.0, 10.0], [0.0, 10.0]])
    # min (x1 - 1)^2 + x2^2 with x1 + x2 = 2: x = (1.5, 0.5)
    x, status, _ = programme.least_squares(
        COEFFICIENTS, np.array([2.0]), wide, toward=np.array([1.0, 0.0])
    )
    assert status == SolverStatus.SOLVED
    np.testing.assert_allclose(x, [1.5, 0.5], atol=1e-4)


def test_programme_overflow_is_what_the_bounds_leave() -> None:
    programme = Programme(PATTERN, overflow=True, highs=new_highs())
    assert programme.size == 4  # x, s+, s-
    np.testing.assert_array_equal(programme.linear(), [0.0, 0.0, PENALTY, PENALTY])
    tight = np.array([[0.0, 0.5], [0.0, 0.5]])
    z, status, _ = programme.least_squares(COEFFICIENTS, np.array([2.0]), tight)
    assert status == SolverStatus.SOLVED
    np.testing.assert_allclose(z[:2], [0.5, 0.5], atol=1e-9)
    np.testing.assert_allclose(programme.overflow_of(z), [1.0], atol=1e-9)
    z, _, _ = programme.least_squares(COEFFICIENTS, np.array([-1.0]), tight)
    np.testing.assert_allclose(programme.overflow_of(z), [-1.0], atol=1e-9)
