"""The min/max criterion in two stages: the least largest activation, then its least sum a^2.

Rasmussen, Damsgaard and Voigt (2001). The first stage is a linear
programme (HiGHS's simplex)
over [a, c+, c-, s+, s-, t]: minimise the largest activation t, the
actuators priced as ``sum |c|`` and the overflow by the exact penalty. The
min/max solution is not unique below the maximum: the second stage, with the
first one's controls and overflow held and every activation at most t, takes
the activations of least ``sum a^2`` (HiGHS's active-set QP solver).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import linprog

from kinestream.core.muscles.recruitment.highs import highs_qp
from kinestream.core.muscles.recruitment.programme import PENALTY
from kinestream.core.muscles.recruitment.solution import SolverStatus

if TYPE_CHECKING:
    import highspy
    import numpy.typing as npt

    FloatArray = npt.NDArray[np.float64]

MIN_MAX_SLACK = 1e-6  # activation above the least maximum allowed in the second stage


def min_max(
    highs: highspy.Highs,
    coefficients: FloatArray,
    target: FloatArray,
    bounds: FloatArray,
    *,
    muscles: int,
) -> tuple[FloatArray, FloatArray, SolverStatus, int]:
    """Least largest activation t (plus sum |c|), by HiGHS; then least sum a^2 below t.

    Args:
        highs: the HiGHS instance of the second stage.
        coefficients: (E, V) the equations' coefficients, the ``muscles``
            activations' columns first, then the controls'.
        target: (E,) their right-hand side, N m or N.
        bounds: (V, 2) lower and upper bounds of [a, c].
        muscles: how many of the V variables are activations.

    Returns:
        x (V,), the overflow (E,), the status and the LP's iterations.

    """
    m, e = muscles, len(target)
    k = coefficients.shape[1] - m
    # LP variables: [a (m), c+ (k), c- (k), s+ (e), s- (e), t]
    eye_e = np.eye(e)
    cost = np.concatenate([np.zeros(m), np.ones(2 * k), np.full(2 * e, PENALTY), [1.0]])
    equality = np.hstack(
        [
            coefficients[:, :m],
            coefficients[:, m:],
            -coefficients[:, m:],
            eye_e,
            -eye_e,
            np.zeros((e, 1)),
        ]
    )
    # a_i - t <= 0, and the controls' own bounds on c+ - c-
    below = np.hstack([np.eye(m), np.zeros((m, 2 * k + 2 * e)), -np.ones((m, 1))])
    control = np.hstack([np.zeros((k, m)), np.eye(k), -np.eye(k), np.zeros((k, 2 * e + 1))])
    result = linprog(
        cost,
        A_ub=np.vstack([below, control, -control]),
        b_ub=np.concatenate([np.zeros(m), bounds[m:, 1], -bounds[m:, 0]]),
        A_eq=equality,
        b_eq=target,
        bounds=[*map(tuple, bounds[:m]), *[(0.0, None)] * (2 * k + 2 * e + 1)],
        method='highs',
    )
    if result.status != 0:
        failed = SolverStatus.FAILED
        return np.full(m + k, np.nan), np.full(e, np.nan), failed, int(result.nit)
    x = result.x
    largest = x[-1]
    controls = x[m : m + k] - x[m + k : m + 2 * k]
    overflow = x[m + 2 * k : m + 2 * k + e] - x[m + 2 * k + e : m + 2 * k + 2 * e]
    # among the activations with that largest one, the least sum a^2 (controls kept)
    upper = np.minimum(bounds[:m, 1], largest + MIN_MAX_SLACK)
    activations, status = highs_qp(
        highs,
        hessian=np.full(m, 2.0),
        linear=np.zeros(m),
        matrix=coefficients[:, :m],
        target=target - overflow - coefficients[:, m:] @ controls,
        lower=np.minimum(bounds[:m, 0], upper),
        upper=upper,
    )
    if status != SolverStatus.SOLVED:
        # HiGHS's QP can fail on a nearly-point set: keep the LP's vertex, a min/max
        # solution too, without the tie-break
        activations = x[:m]
    solved = SolverStatus.SOLVED
    return np.concatenate([activations, controls]), overflow, solved, int(result.nit)
