"""One block's quadratic programme, set up once and solved again every frame."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import osqp
from scipy import sparse

from kinestream.core.muscles.recruitment.active_set import ACTIVE_DUAL, pivot
from kinestream.core.muscles.recruitment.highs import highs_qp
from kinestream.core.muscles.recruitment.solution import SolverStatus

if TYPE_CHECKING:
    import highspy
    import numpy.typing as npt

    from kinestream.core.muscles.recruitment.active_set import Active

    FloatArray = npt.NDArray[np.float64]

#: Cost of 1 N m (or N) of overflow; above every multiplier of a feasible frame.
PENALTY = 1e4
OSQP_SETTINGS = {
    'verbose': False,
    'eps_abs': 1e-5,
    'eps_rel': 1e-5,
    'max_iter': 20000,
    'polishing': True,
    'warm_starting': True,
}


class Programme:
    """One frame's quadratic programme of a block, solved again every frame.

    Variables z = [x (V), and with ``overflow`` s+ and s- (E each)]. Without
    overflow variables: OSQP, with a fixed sparsity pattern (``pattern`` (E, V),
    the structure of the equations' coefficients of x; constraint rows =
    [E equations; bounds of z]) and warm-started from the last solution. With
    them (a frame found infeasible): HiGHS's active-set QP solver, ``highs``,
    as ADMM stalls on the exact penalty's large linear costs.
    """

    def __init__(
        self,
        pattern: npt.NDArray[np.bool_],
        *,
        overflow: bool,
        highs: highspy.Highs | None = None,
    ) -> None:
        equations, variables = pattern.shape
        self.equations, self.variables, self.overflow = equations, variables, overflow
        self.size = variables + (2 * equations if overflow else 0)
        self._highs = highs
        self._solver: osqp.OSQP | None = None
        self._costs = (np.zeros(0), np.zeros(0))  # the solver's hessian diagonal and linear cost
        self._limits = (np.zeros((0, 2)), np.zeros(0), np.zeros(0))  # bounds, lower, upper rows
        self._resume = False  # the solver's own iterate is not its last solution: warm-start
        self._active: Active | None = None
        self.quadratic = np.zeros(self.size)  # the hessian diagonal of sum x^2
        self._linear = np.concatenate(
            [np.zeros(variables), np.full(self.size - variables, PENALTY)]
        )
        self.quadratic[:variables] = 2.0
        self._linear.flags.writeable = False
        self.quadratic.flags.writeable = False
        self._start: tuple[FloatArray, FloatArray] | None = None
        constraint = sparse.csc_matrix(
            sparse.vstack(
                [sparse.csc_matrix(pattern.astype(np.float64)), sparse.identity(variables)],
                format='csc',
            )
        )
        constraint.sort_indices()
        self.constraint = constraint
        # the entries of the constraint's data that hold the equations' coefficients
        rows = constraint.indices
        chosen = np.flatnonzero(rows < equations)
        owner = np.repeat(np.arange(variables), np.diff(constraint.indptr))
        self._chosen, self._rows, self._columns = chosen, rows[chosen], owner[chosen]

    def limits(self, target: FloatArray, bounds: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Lower and upper bounds of the constraint rows for equations = ``target``."""
        if not np.array_equal(bounds, self._limits[0]):
            slack = 2 * self.equations if self.overflow else 0
            lower = np.concatenate([target, bounds[:, 0], np.zeros(slack)])
            upper = np.concatenate([target, bounds[:, 1], np.full(slack, np.inf)])
            self._limits = (bounds.copy(), lower, upper)
        _, lower, upper = self._limits
        lower, upper = lower.copy(), upper.copy()
        lower[: self.equations] = upper[: self.equations] = target
        return lower, upper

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
        """(E,) s+ - s- of a solution (zero without overflow variables)."""
        if not self.overflow:
            return np.zeros(self.equations)
        v, e = self.variables, self.equations
        return z[v : v + e] - z[v + e : v + 2 * e]

    def solve(
        self,
        hessian: FloatArray,
        linear: FloatArray,
        coefficients: FloatArray,
        target: FloatArray,
        bounds: FloatArray,
    ) -> tuple[FloatArray, SolverStatus, int]:
        """Solve with diagonal ``hessian`` (size,); (z, status, iterations).

        See the class docstring for the solver used. The status is ``solved`` or
        ``failed`` (any other of OSQP's: not solved, or inaccurately).
        """
        lower, upper = self.limits(target, bounds)
        if self.overflow:
            if self._highs is None:
                msg = 'internal error: a programme with overflow variables needs HiGHS'
                raise RuntimeError(msg)
            eye = np.eye(self.equations)
            z, status = highs_qp(
                self._highs,
                hessian=hessian,
                linear=linear,
                matrix=np.hstack([coefficients, eye, -eye]),
                target=target,
                lower=lower[self.equations :],
                upper=upper[self.equations :],
            )
            return z, status, 0
        kept = self._keep_active_set(hessian, linear, coefficients, target, bounds)
        if kept is not None:
            return kept, SolverStatus.SOLVED, 0
        values = self.constraint.data.copy()
        values[self._chosen] = coefficients[self._rows, self._columns]
        if self._solver is None:
            self._solver = osqp.OSQP()
            self._solver.setup(
                P=sparse.csc_matrix(
                    (hessian, np.arange(self.size), np.arange(self.size + 1)),
                    shape=(self.size, self.size),
                ),
                q=linear,
                A=sparse.csc_matrix((values, self.constraint.indices, self.constraint.indptr)),
                l=lower,
                u=upper,
                **OSQP_SETTINGS,
            )
            self._costs = (hessian, linear)
        elif np.array_equal(hessian, self._costs[0]) and np.array_equal(linear, self._costs[1]):
            self._solver.update(l=lower, u=upper, Ax=values)
        else:
            self._solver.update(q=linear, l=lower, u=upper, Px=hessian, Ax=values)
            self._costs = (hessian, linear)
        if self._resume and self._start is not None:
            self._solver.warm_start(x=self._start[0], y=self._start[1])
        result = self._solver.solve(raise_error=False)
        solved = str(result.info.status) == SolverStatus.SOLVED
        status = SolverStatus.SOLVED if solved else SolverStatus.FAILED
        self._resume = not solved
        if solved:
            self._start = (result.x, result.y)
            duals = result.y[self.equations :]  # of the bound rows: < 0 lower, > 0 upper active
            self._active = (duals < -ACTIVE_DUAL, duals > ACTIVE_DUAL)
        return np.asarray(result.x), status, int(result.info.iter)

    def _keep_active_set(
        self,
        hessian: FloatArray,
        linear: FloatArray,
        coefficients: FloatArray,
        target: FloatArray,
        bounds: FloatArray,
    ) -> FloatArray | None:
        """The solution from the last solution's active bounds (:func:`pivot`), else None.

        Motion is smooth, so the active set changes little from frame to frame;
        when a few exchanges do not find it, ADMM solves the frame.
        """
        if self._active is None:
            return None
        h, g = hessian[: self.variables], linear[: self.variables]
        if not np.all(h > 0):
            return None
        pivoted = pivot(h, g, coefficients, target, bounds, active=self._active)
        if pivoted is None:
            return None
        x, duals, self._active = pivoted
        self._start = (x, duals)
        self._resume = True  # the solver's own iterate is older than this solution
        return x
