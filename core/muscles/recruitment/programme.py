"""One block's quadratic programme, solved again every frame by DAQP from the last active set.

Variables z = [x (V), s+ (E), s- (E)]: the block's activations and controls,
and the overflow of each equation on either side (A x + s+ - s- = target,
s+, s- >= 0) at an exact penalty, so a frame beyond the muscles' capacity
is solved as one within it. DAQP (a dual active-set solver for small dense
programmes; its proximal iterations take the zero curvature of s) starts each
frame from the bounds active at the last solution: motion is smooth, so a
frame takes a few exchanges. Chosen by measurement (``make bench``,
bench/static_optimization.py): on the CusToM side step, several times faster
than the earlier OSQP with active-set pivoting and HiGHS for the overflow,
at equal accuracy, and far faster than proxsuite on the same frames.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import daqp
import numpy as np

from kinestream.core.muscles.recruitment.solution import SolverStatus

if TYPE_CHECKING:
    import numpy.typing as npt

    FloatArray = npt.NDArray[np.float64]

#: Cost of 1 N m (or N) of overflow; above every multiplier of a feasible frame.
PENALTY = 1e4
#: DAQP's primal feasibility tolerance: the equations and bounds to 1e-9.
PRIMAL_TOLERANCE = 1e-9
#: Curvature given the overflow variables, so DAQP's hessian is definite and its
#: solution exact, without proximal iterations: it moves an overflowing equation's
#: multiplier (the PENALTY) by 1e-6 s, s the overflow, N m: a relative 1e-10 per N m.
#: The overflow itself comes out to about eps PENALTY / OVERFLOW_CURVATURE (2e-6 N m),
#: far below what flags a frame (OVERFLOW_TOLERANCE); it is clipped at zero.
OVERFLOW_CURVATURE = 1e-6
UNBOUNDED = 1e30  # DAQP's infinity
# DAQP's constraint senses: an equality; a bound active at its upper, at its lower side
EQUALITY, ACTIVE_UPPER, ACTIVE_LOWER = 5, 1, 3
SOLVED = 1  # DAQP's exit flag of an optimal solution


class Programme:
    """One block's quadratic programme of ``equations`` equations in ``variables`` variables.

    ``solve`` minimises z.H.z / 2 + linear.z for a diagonal H (the overflow's
    entries zero), ``least_squares`` sum x^2 or sum (x - toward)^2, each plus
    the overflow's penalty ``PENALTY (s+ + s-)``.
    """

    def __init__(self, equations: int, variables: int) -> None:
        self.equations, self.variables = equations, variables
        self.size = variables + 2 * equations
        self.quadratic = np.zeros(self.size)  # the hessian diagonal of sum x^2
        self.quadratic[:variables] = 2.0
        self._linear = np.concatenate([np.zeros(variables), np.full(2 * equations, PENALTY)])
        self.quadratic.flags.writeable = False
        self._linear.flags.writeable = False
        self._slacks = np.hstack([np.eye(equations), -np.eye(equations)])  # s+, s- columns
        self._overflow = np.arange(variables, self.size)
        # DAQP's senses with no bound active (the equations held); of the last solution
        self._none = np.zeros(self.size + equations, dtype=np.int32)
        self._none[self.size :] = EQUALITY
        self._none.flags.writeable = False
        self._sense = self._none

    def linear(self) -> FloatArray:
        """The linear cost: the exact penalty on the overflow (read-only)."""
        return self._linear

    def least_squares(
        self,
        coefficients: FloatArray,
        target: FloatArray,
        bounds: FloatArray,
        *,
        toward: FloatArray | None = None,
    ) -> tuple[FloatArray, SolverStatus, int]:
        """Minimise sum x^2, or sum (x - toward)^2 (plus the overflow penalty), as :meth:`solve`.

        Args:
            coefficients: (E, V) the equations' coefficients.
            target: (E,) their right-hand side, N m or N.
            bounds: (V, 2) lower and upper bounds of x.
            toward: (V,) the point to stay nearest to (0 when None).

        """
        linear = self.linear()
        if toward is not None:
            linear = linear.copy()
            linear[: self.variables] -= 2.0 * toward
        return self.solve(self.quadratic, linear, coefficients, target, bounds)

    def overflow_of(self, z: FloatArray) -> FloatArray:
        """(E,) s+ - s- of a solution."""
        v, e = self.variables, self.equations
        return z[v : v + e] - z[v + e :]

    def solve(
        self,
        hessian: FloatArray,
        linear: FloatArray,
        coefficients: FloatArray,
        target: FloatArray,
        bounds: FloatArray,
    ) -> tuple[FloatArray, SolverStatus, int]:
        """Solve with diagonal ``hessian`` (size,): (z (size,), status, iterations).

        Warm-started from the last solution's active bounds; a frame that fails
        from there is solved again from none. The status is ``solved`` or
        ``failed``; z is NaN when failed.
        """
        upper = np.concatenate([bounds[:, 1], np.full(2 * self.equations, UNBOUNDED), target])
        lower = np.concatenate([bounds[:, 0], np.zeros(2 * self.equations), target])
        matrix = np.hstack([coefficients, self._slacks])
        curvature = np.diag(hessian)
        curvature[self._overflow, self._overflow] += OVERFLOW_CURVATURE
        total = 0
        for sense in (self._sense, self._none):
            z, _, flag, info = daqp.solve(
                curvature,
                np.array(linear, dtype=np.float64),
                matrix,
                upper,
                lower,
                sense.copy(),
                primal_tol=PRIMAL_TOLERANCE,
            )
            total += int(info['iterations'])
            if flag == SOLVED:
                duals = np.asarray(info['lam'])[: self.size]
                warm = self._none.copy()
                warm[: self.size][duals > 0] = ACTIVE_UPPER
                warm[: self.size][duals < 0] = ACTIVE_LOWER
                self._sense = warm
                z = np.asarray(z, dtype=np.float64)
                z[self._overflow] = np.maximum(z[self._overflow], 0.0)  # s+, s- >= 0 to rounding
                return z, SolverStatus.SOLVED, total
        self._sense = self._none
        return np.full(self.size, np.nan), SolverStatus.FAILED, total
