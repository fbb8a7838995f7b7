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


class FlakyProgramme(Programme):
    """A programme whose QP solver fails the first SQP step (as DAQP did at p = 32)."""

    def __init__(self, equations: int, variables: int) -> None:
        super().__init__(equations, variables)
        self.calls = 0

    def solve(
        self,
        hessian: np.ndarray,
        linear: np.ndarray,
        coefficients: np.ndarray,
        target: np.ndarray,
        bounds: np.ndarray,
    ) -> tuple[np.ndarray, SolverStatus, int]:
        self.calls += 1
        if self.calls == 2:  # the least squares start, then the first step
            return np.full(self.size, np.nan), SolverStatus.FAILED, 0
        return super().solve(hessian, linear, coefficients, target, bounds)


def test_sqp_step_whose_qp_fails_is_tried_again_better_conditioned() -> None:
    # the cubic case above: without the retry the p = 2 start (0.6, 1.2) would stand
    programme = FlakyProgramme(1, 2)
    bounds = np.array([[0.0, 10.0], [0.0, 10.0]])
    z, status, _ = sequential(programme, np.array([[1.0, 2.0]]), np.array([3.0]), bounds, 3.0)
    assert status == SolverStatus.SOLVED
    x1 = 3.0 / (1.0 + 2.0 * np.sqrt(2.0))
    np.testing.assert_allclose(z[:2], [x1, np.sqrt(2.0) * x1], atol=1e-4)
    assert programme.calls > 3
