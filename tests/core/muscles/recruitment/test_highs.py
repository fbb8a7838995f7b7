"""HiGHS's QP solver on hand-solved programmes."""

from __future__ import annotations

import numpy as np

from kinestream.core.muscles.recruitment.highs import QP_ITERATIONS, highs_qp, new_highs
from kinestream.core.muscles.recruitment.solution import SolverStatus


def test_highs_solves_a_quadratic_programme_at_a_bound() -> None:
    # min x1^2 + x2^2 with x1 + x2 = 2, x1 <= 0.5: x = (0.5, 1.5)
    x, status = highs_qp(
        new_highs(),
        hessian=np.array([2.0, 2.0]),
        linear=np.zeros(2),
        matrix=np.array([[1.0, 1.0]]),
        target=np.array([2.0]),
        lower=np.zeros(2),
        upper=np.array([0.5, 10.0]),
    )
    assert status == SolverStatus.SOLVED
    np.testing.assert_allclose(x, [0.5, 1.5], atol=1e-7)


def test_highs_solves_a_linear_programme() -> None:
    # min x1 + 2 x2 with x1 + x2 = 2, 0 <= x <= 1.5: x = (1.5, 0.5)
    x, status = highs_qp(
        new_highs(),
        hessian=np.zeros(2),
        linear=np.array([1.0, 2.0]),
        matrix=np.array([[1.0, 1.0]]),
        target=np.array([2.0]),
        lower=np.zeros(2),
        upper=np.full(2, 1.5),
    )
    assert status == SolverStatus.SOLVED
    np.testing.assert_allclose(x, [1.5, 0.5], atol=1e-9)


def test_highs_infeasible_programme_fails_with_nan() -> None:
    highs = new_highs()
    x, status = highs_qp(
        highs,
        hessian=np.array([2.0, 2.0]),
        linear=np.zeros(2),
        matrix=np.array([[1.0, 1.0]]),
        target=np.array([2.0]),
        lower=np.zeros(2),
        upper=np.full(2, 0.5),
    )
    assert status == SolverStatus.FAILED
    assert np.isnan(x).all()
    assert highs.getOptionValue('qp_iteration_limit')[1] == QP_ITERATIONS  # gives up in time
