"""Quadratic programmes with a diagonal hessian solved from a guess of their active bounds.

Motion is smooth, so from frame to frame the bounds that hold change little:
held as equalities, they leave an equality-constrained programme, solved
exactly by one Schur-complement system, and a few exchanges of bounds (block
principal pivoting) find the new set when it changed.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import numpy.typing as npt

    FloatArray = npt.NDArray[np.float64]
    BoolArray = npt.NDArray[np.bool_]
    Active = tuple[BoolArray, BoolArray]  # (V,) each: the variables at lower, at upper bound

#: A bound is active when its multiplier exceeds this, relative to 1 + max |h x|.
ACTIVE_DUAL = 1e-9
#: How far past a bound a variable of an equality-constrained solution may be, rounding.
FEASIBLE = 1e-9
#: Active-set exchanges tried before the blocks' programmes take the frame.
PIVOTS = 4


def pivot(
    h: FloatArray,
    g: FloatArray,
    coefficients: FloatArray,
    target: FloatArray,
    bounds: FloatArray,
    *,
    active: Active,
) -> tuple[FloatArray, FloatArray, Active] | None:
    """Min sum h x^2 / 2 + g x, A x = target, within bounds, from a guess of its active bounds.

    With a set of bounds held (``active``: at lower, at upper), the optimum is
    the equality-constrained one: h x + g = A^T lambda on the free variables,
    A x = target. It is the solution when the free variables lie within their
    bounds and the held ones have multipliers of the right sign (the KKT
    conditions, checked here). Otherwise the violated bounds are held and the
    wrong-signed ones released, and the system solved again (block principal
    pivoting), at most ``PIVOTS`` times.

    Returns:
        x (V,), the duals of [equations; bounds] (E + V,: -lambda, then > 0 at an
        upper bound, < 0 at a lower one) and the active set;
        None when no solution was found (h must be positive).

    """
    at_lower, at_upper = active
    low, high = bounds[:, 0] - FEASIBLE, bounds[:, 1] + FEASIBLE
    for _ in range(PIVOTS):
        solved = _equality_solution(
            h, g, coefficients, target, bounds, at_lower=at_lower, at_upper=at_upper
        )
        if solved is None:
            return None
        x, multipliers, reduced = solved
        tolerance = ACTIVE_DUAL * (1.0 + float(np.abs(h * x).max()))
        free = ~(at_lower | at_upper)
        below, above = free & (x < low), free & (x > high)
        release = (at_lower & (reduced < -tolerance)) | (at_upper & (reduced > tolerance))
        if not (below | above | release).any():
            reduced[free] = 0.0
            x = np.clip(x, bounds[:, 0], bounds[:, 1])
            return x, np.concatenate([-multipliers, -reduced]), (at_lower, at_upper)
        at_lower = (at_lower & ~release) | below
        at_upper = (at_upper & ~release) | above
    return None


def _equality_solution(
    h: FloatArray,
    g: FloatArray,
    coefficients: FloatArray,
    target: FloatArray,
    bounds: FloatArray,
    *,
    at_lower: BoolArray,
    at_upper: BoolArray,
) -> tuple[FloatArray, FloatArray, FloatArray] | None:
    """Min sum h x^2 / 2 + g x with A x = target and the given bounds held.

    Returns x (V,), the equations' multipliers lambda (E,) and the reduced
    gradient h x + g - A^T lambda (V,), the held bounds' multipliers; None when
    the free columns do not span the equations.
    """
    weights = np.where(at_lower | at_upper, 0.0, 1.0 / h)  # h^-1 on the free variables, else 0
    held = np.where(at_lower, bounds[:, 0], np.where(at_upper, bounds[:, 1], 0.0))
    schur = (coefficients * weights) @ coefficients.T
    try:
        multipliers = np.asarray(
            np.linalg.solve(schur, target - coefficients @ (held - weights * g)), dtype=np.float64
        )
    except np.linalg.LinAlgError:
        return None
    x = held + weights * (coefficients.T @ multipliers - g)
    error = float(np.abs(coefficients @ x - target).max(initial=0.0))
    if not error <= 1e-9 * (1.0 + float(np.abs(target).max(initial=0.0))):
        return None  # nearly singular: the equations are not met
    return x, multipliers, h * x + g - coefficients.T @ multipliers
