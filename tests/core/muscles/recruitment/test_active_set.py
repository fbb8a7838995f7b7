"""Block principal pivoting against hand-solved programmes."""

from __future__ import annotations

import numpy as np

from kinestream.core.muscles.recruitment.active_set import pivot

# min x1^2 + x2^2 with x1 + x2 = 2, 0 <= x1 <= 0.5, 0 <= x2 <= 10: x = (0.5, 1.5)
H = np.array([2.0, 2.0])
G = np.zeros(2)
A = np.array([[1.0, 1.0]])
TARGET = np.array([2.0])
BOUNDS = np.array([[0.0, 0.5], [0.0, 10.0]])
NONE = np.zeros(2, dtype=bool)


def test_active_set_finds_the_bound_that_holds() -> None:
    pivoted = pivot(H, G, A, TARGET, BOUNDS, active=(NONE, NONE))
    assert pivoted is not None
    x, duals, (at_lower, at_upper) = pivoted
    np.testing.assert_allclose(x, [0.5, 1.5], atol=1e-12)
    assert at_lower.tolist() == [False, False]
    assert at_upper.tolist() == [True, False]
    # the duals: the equation's -lambda (2 x2 = lambda = 3), then the
    # bounds' (> 0 at an upper bound): -(2 x1 - lambda) = 2 for x1, 0 for the free x2
    np.testing.assert_allclose(duals, [-3.0, 2.0, 0.0], atol=1e-12)


def test_active_set_releases_a_bound_that_does_not_hold() -> None:
    # x2 held at its upper bound: its multiplier has the wrong sign, it is released
    pivoted = pivot(H, G, A, TARGET, BOUNDS, active=(NONE, np.array([False, True])))
    assert pivoted is not None
    np.testing.assert_allclose(pivoted[0], [0.5, 1.5], atol=1e-12)


def test_active_set_linear_cost_moves_the_optimum() -> None:
    # min x1^2 + x2^2 - 2 x2 with x1 + x2 = 2 (bounds wide): x1 = 0.5, x2 = 1.5
    wide = np.array([[-10.0, 10.0], [-10.0, 10.0]])
    pivoted = pivot(H, np.array([0.0, -2.0]), A, TARGET, wide, active=(NONE, NONE))
    assert pivoted is not None
    np.testing.assert_allclose(pivoted[0], [0.5, 1.5], atol=1e-12)


def test_active_set_gives_up_on_equations_no_free_variable_meets() -> None:
    zero = np.zeros((1, 2))
    assert pivot(H, G, zero, TARGET, BOUNDS, active=(NONE, NONE)) is None
