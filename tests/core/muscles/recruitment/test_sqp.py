"""The polynomial criterion by SQP against its Lagrange solution."""

from __future__ import annotations

import numpy as np

from kinestream.core.muscles.recruitment.programme import Programme
from kinestream.core.muscles.recruitment.solution import SolverStatus
from kinestream.core.muscles.recruitment.sqp import sequential


def test_sqp_minimises_the_cubic_criterion() -> None:
    # min x1^3 + x2^3 with x1 + 2 x2 = 3, x >= 0: 3 x1^2 = lambda, 3 x2^2 = 2 lambda,
    # so x2 = sqrt(2) x1 and x1 = 3 / (1 + 2 sqrt(2))
    programme = Programme(1, 2)
    bounds = np.array([[0.0, 10.0], [0.0, 10.0]])
    z, status, iterations = sequential(
        programme, np.array([[1.0, 2.0]]), np.array([3.0]), bounds, 3.0
    )
    assert status == SolverStatus.SOLVED
    assert iterations > 0
    x1 = 3.0 / (1.0 + 2.0 * np.sqrt(2.0))
    np.testing.assert_allclose(z[:2], [x1, np.sqrt(2.0) * x1], atol=1e-4)


def test_sqp_with_p_two_is_the_least_squares_solution() -> None:
    # min x1^2 + x2^2 with x1 + 2 x2 = 3: x = (0.6, 1.2)
    programme = Programme(1, 2)
    bounds = np.array([[0.0, 10.0], [0.0, 10.0]])
    z, status, _ = sequential(programme, np.array([[1.0, 2.0]]), np.array([3.0]), bounds, 2.0)
    assert status == SolverStatus.SOLVED
    np.testing.assert_allclose(z[:2], [0.6, 1.2], atol=1e-9)
