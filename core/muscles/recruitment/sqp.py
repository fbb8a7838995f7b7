"""The polynomial criterion ``sum |x|^p`` (p >= 1) by sequential quadratic programming.

Each step minimises the second-order model of J at the iterate on the
(linear) constraints, one quadratic programme of the block; a backtracking
(Armijo) line search on J along the step keeps every iterate feasible, so J
decreases monotonically from the p = 2 solution it starts at.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from kinestream.core.muscles.recruitment.solution import SolverStatus

if TYPE_CHECKING:
    import numpy.typing as npt

    from kinestream.core.muscles.recruitment.programme import Programme

    FloatArray = npt.NDArray[np.float64]

MAX_STEPS = 50  # SQP steps
TINY = 1e-6  # smallest |x| in J's derivatives, and the shortest line-search step
ARMIJO = 1e-4  # sufficient decrease of the line search, relative to the slope
STEP_TOLERANCE = 1e-8  # largest change of a variable that ends the SQP
#: Smallest curvature of the model, relative to its largest: for a large p, |x|^(p - 2)
#: spans many decades (1e-58 to 1e3 at p = 32), which no QP solver takes; the floor
#: changes the steps only, never the optimum they lead to (the gradient is J's own).
CURVATURE_FLOOR = 1e-8
#: A step whose QP fails is tried again with the floor this many times higher, up to
#: LARGEST_FLOOR: DAQP fails some steps at large p (gait2392 at p = 32) that it solves
#: with a better conditioned model.
FLOOR_RAISE = 100.0
LARGEST_FLOOR = 1e-4


def sequential(
    programme: Programme,
    coefficients: FloatArray,
    target: FloatArray,
    bounds: FloatArray,
    p: float,
) -> tuple[FloatArray, SolverStatus, int]:
    """Minimise sum |x|^p on a block's programme: (z, status, iterations).

    A step whose quadratic programme fails ends the iteration at the last
    (feasible) iterate.

    Args:
        programme: the block's programme (its z = x and any overflow variables).
        coefficients: (E, V) the equations' coefficients.
        target: (E,) their right-hand side, N m or N.
        bounds: (V, 2) lower and upper bounds of x.
        p: the exponent, at least 1.

    """
    z, status, total = programme.least_squares(coefficients, target, bounds)
    if status != SolverStatus.SOLVED:
        return z, status, total
    decision = slice(0, programme.variables)
    penalty = programme.linear()
    floor = CURVATURE_FLOOR
    for _ in range(MAX_STEPS):
        magnitude = np.maximum(np.abs(z[decision]), TINY)
        scale = float(np.sum(magnitude**p))  # J at z: the QP stays well scaled for large p

        def cost(x: FloatArray, scale: float = scale) -> float:
            return float(np.sum(np.abs(x[decision]) ** p) / scale + penalty @ x)

        gradient = np.zeros_like(z)
        hessian = np.zeros_like(z)
        gradient[decision] = p * magnitude ** (p - 1) * np.sign(z[decision]) / scale
        curvature = p * (p - 1) * magnitude ** (p - 2) / scale
        while True:
            hessian[decision] = np.maximum(curvature, floor * curvature.max())
            candidate, status, iterations = programme.solve(
                hessian, gradient - hessian * z + penalty, coefficients, target, bounds
            )
            total += iterations
            if status == SolverStatus.SOLVED or floor * FLOOR_RAISE > LARGEST_FLOOR:
                break
            floor *= FLOOR_RAISE
        if status != SolverStatus.SOLVED:
            # a step that fails at every floor leaves the last iterate: feasible, and no
            # worse than the p = 2 start; it stands
            break
        direction = candidate - z
        now, slope = cost(z), float((gradient + penalty) @ direction)
        step = 1.0
        while step > TINY and cost(z + step * direction) > now + ARMIJO * step * slope:
            step *= 0.5
        z = z + step * direction
        if np.abs(step * direction[decision]).max() < STEP_TOLERANCE:
            break
    return z, SolverStatus.SOLVED, total
