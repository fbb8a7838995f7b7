"""The min/max criterion in two stages: the least largest activation, then its least sum a^2.

Rasmussen, Damsgaard and Voigt (2001). The first stage is a linear
programme, solved by HiGHS's simplex in equality form over
[a, c+, c-, s+, s-, t, w, c]: minimise the largest activation t (a + w = t,
w >= 0), the actuators priced as ``sum |c|`` (c = c+ - c- within its own
bounds) and the overflow by the exact penalty. The min/max solution is not
unique below the maximum: the second stage, with the first one's controls and
overflow held and every activation at most t, takes the activations of least
``sum a^2`` (the block's own programme on DAQP, :mod:`.programme`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from kinestream.core.muscles.recruitment.highs import highs_qp
from kinestream.core.muscles.recruitment.programme import PENALTY
from kinestream.core.muscles.recruitment.solution import OVERFLOW_TOLERANCE, SolverStatus

if TYPE_CHECKING:
    import highspy
    import numpy.typing as npt

    from kinestream.core.muscles.recruitment.programme import Programme

    FloatArray = npt.NDArray[np.float64]

MIN_MAX_SLACK = 1e-6  # activation above the least maximum allowed in the second stage


def min_max(
    highs: highspy.Highs,
    programme: Programme,
    coefficients: FloatArray,
    target: FloatArray,
    bounds: FloatArray,
    *,
    muscles: int,
) -> tuple[FloatArray, FloatArray, SolverStatus, int]:
    """Least largest activation t (plus sum |c|), by HiGHS; then least sum a^2 below t.

    Args:
        highs: the block's HiGHS instance, for the first stage.
        programme: the block's programme of its E equations in its ``muscles``
            activations, for the second.
        coefficients: (E, V) the equations' coefficients, the ``muscles``
            activations' columns first, then the controls'.
        target: (E,) their right-hand side, N m or N.
        bounds: (V, 2) lower and upper bounds of [a, c].
        muscles: how many of the V variables are activations.

    Returns:
        x (V,), the overflow (E,), the status and the second stage's iterations.

    """
    m, e = muscles, len(target)
    k = coefficients.shape[1] - m
    # LP variables [a (m), c+ (k), c- (k), s+ (e), s- (e), t, w (m), c (k)], rows:
    # the equations on a and c = c+ - c-; a - t + w = 0 (a <= t); c+ - c- - c = 0
    eye_e, eye_m, eye_k = np.eye(e), np.eye(m), np.eye(k)
    matrix = np.vstack(
        [
            np.hstack(
                [
                    coefficients[:, :m],
                    np.zeros((e, 2 * k)),
                    eye_e,
                    -eye_e,
                    np.zeros((e, 1 + m)),
                    coefficients[:, m:],
                ]
            ),
            np.hstack(
                [eye_m, np.zeros((m, 2 * k + 2 * e)), -np.ones((m, 1)), eye_m, np.zeros((m, k))]
            ),
            np.hstack([np.zeros((k, m)), eye_k, -eye_k, np.zeros((k, 2 * e + 1 + m)), -eye_k]),
        ]
    )
    unbounded = np.full(2 * k + 2 * e + 1 + m, np.inf)  # c+, c-, s+, s-, t, w >= 0
    cost = [np.zeros(m), np.ones(2 * k), np.full(2 * e, PENALTY), np.ones(1), np.zeros(m + k)]
    x, status = highs_qp(
        highs,
        hessian=np.zeros(matrix.shape[1]),
        linear=np.concatenate(cost),
        matrix=matrix,
        target=np.concatenate([target, np.zeros(m + k)]),
        lower=np.concatenate([bounds[:m, 0], np.zeros(len(unbounded)), bounds[m:, 0]]),
        upper=np.concatenate([bounds[:m, 1], unbounded, bounds[m:, 1]]),
        warm=True,
    )
    if status != SolverStatus.SOLVED:
        return np.full(m + k, np.nan), np.full(e, np.nan), SolverStatus.FAILED, 0
    largest = x[m + 2 * k + 2 * e]
    controls = x[m : m + k] - x[m + k : m + 2 * k]
    overflow = x[m + 2 * k : m + 2 * k + e] - x[m + 2 * k + e : m + 2 * k + 2 * e]
    # among the activations with that largest one, the least sum a^2 (controls kept)
    upper = np.minimum(bounds[:m, 1], largest + MIN_MAX_SLACK)
    z, status, iterations = programme.least_squares(
        coefficients[:, :m],
        target - overflow - coefficients[:, m:] @ controls,
        np.column_stack([np.minimum(bounds[:m, 0], upper), upper]),
    )
    # the held overflow leaves the equations feasible; a second stage that fails or
    # overflows anyway keeps the LP's vertex, a min/max solution too, without the tie-break
    spill = programme.overflow_of(z) if status == SolverStatus.SOLVED else np.full(e, np.inf)
    activations = z[:m] if np.abs(spill).max(initial=0.0) <= OVERFLOW_TOLERANCE else x[:m]
    return np.concatenate([activations, controls]), overflow, SolverStatus.SOLVED, iterations
