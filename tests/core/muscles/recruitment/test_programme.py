"""A block's programme (DAQP, warm-started, exact overflow penalty) on hand-solved problems."""

from __future__ import annotations

import numpy as np

from kinestream.core.muscles.recruitment.highs import highs_qp, new_highs
from kinestream.core.muscles.recruitment.programme import PENALTY, Programme
from kinestream.core.muscles.recruitment.solution import SolverStatus

COEFFICIENTS = np.array([[1.0, 1.0]])


def test_programme_least_squares_then_from_its_active_set() -> None:
    programme = Programme(1, 2)
    bounds = np.array([[0.0, 0.5], [0.0, 10.0]])
    # min x1^2 + x2^2 with x1 + x2 = 2, x1 <= 0.5: x = (0.5, 1.5)
    z, status, cold = programme.least_squares(COEFFICIENTS, np.array([2.0]), bounds)
    assert status == SolverStatus.SOLVED
    np.testing.assert_allclose(z[:2], [0.5, 1.5], atol=1e-9)
    np.testing.assert_allclose(programme.overflow_of(z), [0.0], atol=1e-9)
    # the next frame from the same active bound (x1 at 0.5) takes fewer iterations
    z, status, warm = programme.least_squares(COEFFICIENTS, np.array([3.0]), bounds)
    assert status == SolverStatus.SOLVED
    assert warm < cold
    np.testing.assert_allclose(z[:2], [0.5, 2.5], atol=1e-9)


def test_programme_least_squares_toward_a_point() -> None:
    programme = Programme(1, 2)
    wide = np.array([[0.0, 10.0], [0.0, 10.0]])
    # min (x1 - 1)^2 + x2^2 with x1 + x2 = 2: x = (1.5, 0.5)
    z, status, _ = programme.least_squares(
        COEFFICIENTS, np.array([2.0]), wide, toward=np.array([1.0, 0.0])
    )
    assert status == SolverStatus.SOLVED
    np.testing.assert_allclose(z[:2], [1.5, 0.5], atol=1e-9)


def test_programme_overflow_is_what_the_bounds_leave() -> None:
    programme = Programme(1, 2)
    assert programme.size == 4  # x, s+, s-
    np.testing.assert_array_equal(programme.linear(), [0.0, 0.0, PENALTY, PENALTY])
    tight = np.array([[0.0, 0.5], [0.0, 0.5]])
    z, status, _ = programme.least_squares(COEFFICIENTS, np.array([2.0]), tight)
    assert status == SolverStatus.SOLVED
    np.testing.assert_allclose(z[:2], [0.5, 0.5], atol=1e-9)
    np.testing.assert_allclose(programme.overflow_of(z), [1.0], atol=1e-9)
    z, _, _ = programme.least_squares(COEFFICIENTS, np.array([-1.0]), tight)
    np.testing.assert_allclose(programme.overflow_of(z), [-1.0], atol=1e-9)


def test_programme_equals_highs_on_random_frames_in_and_beyond_capacity() -> None:
    # a second algorithm (HiGHS's primal active set) on the same programmes, frame after frame
    rng = np.random.default_rng(7)
    equations, variables = 4, 12
    programme = Programme(equations, variables)
    highs = new_highs()
    coefficients = rng.normal(size=(equations, variables))
    bounds = np.tile([0.0, 1.0], (variables, 1))
    overflowed = 0
    for frame in range(40):
        target = 2.5 * np.sin(0.2 * frame + np.arange(equations)) + rng.normal(size=equations)
        z, status, _ = programme.least_squares(coefficients, target, bounds)
        eye = np.eye(equations)
        reference, reference_status = highs_qp(
            highs,
            hessian=programme.quadratic,
            linear=programme.linear(),
            matrix=np.hstack([coefficients, eye, -eye]),
            target=target,
            lower=np.concatenate([bounds[:, 0], np.zeros(2 * equations)]),
            upper=np.concatenate([bounds[:, 1], np.full(2 * equations, np.inf)]),
        )
        assert status == reference_status == SolverStatus.SOLVED
        np.testing.assert_allclose(z[:variables], reference[:variables], atol=1e-6)
        np.testing.assert_allclose(
            programme.overflow_of(z), programme.overflow_of(reference), atol=1e-6
        )
        overflowed += bool(np.abs(programme.overflow_of(z)).max() > 1e-4)
    assert 0 < overflowed < 40  # both kinds of frame were met
