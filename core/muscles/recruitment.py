"""Muscle recruitment by static optimisation, frame by frame.

At each frame the muscle activations a (M,) and actuator controls c (K,) solve

    minimise   J(a, c)
    subject to R(q)^T (F_opt a) + G(q) c + s+ - s- = tau,
               a_min <= a <= a_max,  c_min <= c <= c_max,  s+, s- >= 0,

where R (M, n) are the moment arms, F_opt (M,) each muscle's optimal force
(its maximal isometric force, or with ``physiology`` its rigid-tendon
force-length-velocity capacity, as OpenSim's static optimisation), G (n, K)
the actuators' generalized forces at unit control and tau (n,) the joint
torques. Equations are written for every coordinate that is not locked.

The overflow s+ - s- (n,) is the torque that neither the muscles nor the
actuators can produce. It is priced by an exact penalty (a large linear cost),
so it is zero whenever the torque is feasible and otherwise as small as
possible: a frame beyond the model's capacity is solved, never refused, and
flagged ``overflow``.

Criteria:

* :class:`Polynomial`: ``J = sum |a_i|^p + sum |c_k|^p`` (OpenSim's
  ``activation_exponent``; the controls of OpenSim's residual actuators take
  part with the same exponent). p = 2 is one quadratic programme. It is
  first solved with the previous frame's active bounds held (an
  equality-constrained solve, a few principal pivots when the set changed,
  accepted only when the KKT conditions hold: exact, and a fraction of
  ADMM's time); otherwise by OSQP, warm-started. Other p >= 1 are solved by
  sequential quadratic programming: each step minimises the second-order
  model of J on the (linear) constraints, then a backtracking line search on J
  along the step keeps every iterate feasible, so J decreases monotonically.
* :class:`MinMax` (Rasmussen, Damsgaard, Voigt 2001): minimise the largest
  activation t (with the actuators priced as ``sum |c_k|``): a linear
  programme, solved by HiGHS (ADMM is slow and inexact on linear
  programmes); then, with those controls and that largest activation, the
  activations of least ``sum a^2`` (the min/max solution is not unique below
  the maximum), a quadratic programme solved by HiGHS's active-set QP solver.

The problem falls apart into independent blocks (connected components of
the structure of [R^T, G]: gait2392 has the pelvis with its residuals, each
leg and the lumbar joint), each solved as its own programme: smaller, better
scaled and warm-started on its own. Min/max is then min/max in every block:
the largest activation overall is still the least possible.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple, Protocol

import highspy
import numpy as np
import osqp
from scipy import sparse
from scipy.optimize import linprog
from scipy.sparse.csgraph import connected_components

from kinestream.core.errors import ModelError
from kinestream.core.model.actuators import ActuatorMap
from kinestream.core.muscles.hill import RigidTendon

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    import numpy.typing as npt

    from kinestream.core.model.actuators import Actuator
    from kinestream.core.muscles.paths import MusclePaths

    FloatArray = npt.NDArray[np.float64]
    Active = tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_]]  # at lower, at upper bound

SOLVED = 'solved'
OVERFLOW = 'overflow'
INVALID = 'invalid'
FAILED = 'failed'
PENALTY = 1e4  # cost of 1 N m (or N) of overflow; above every multiplier of a feasible frame
OVERFLOW_TOLERANCE = 1e-4  # N m (or N) of overflow that flags a frame
MAX_STEPS = 50  # SQP steps
TINY = 1e-6
ARMIJO = 1e-4
STEP_TOLERANCE = 1e-8  # largest change of a variable that ends the SQP
MIN_MAX_SLACK = 1e-6  # activation above the least maximum allowed in the second stage
#: A bound is active when its multiplier exceeds this: relative to 1 + max |h x| in
#: :func:`pivot`, absolute on OSQP's duals (of programmes scaled to activations).
ACTIVE_DUAL = 1e-9
#: How far past a bound a variable of an equality-constrained solution may be, rounding.
FEASIBLE = 1e-9
#: HiGHS QP iterations before it gives up (its active set can cycle).
QP_ITERATIONS = 20_000
#: Active-set exchanges tried before ADMM takes the frame.
PIVOTS = 4
OSQP_SETTINGS = {
    'verbose': False,
    'eps_abs': 1e-5,
    'eps_rel': 1e-5,
    'max_iter': 20000,
    'polishing': True,
    'warm_starting': True,
}


class Polynomial(NamedTuple):
    """The criterion ``sum |a|^p`` (p >= 1)."""

    p: float = 2.0


class MinMax(NamedTuple):
    """The min/max criterion: the largest activation is minimal."""


QUADRATIC = Polynomial(2.0)


Criterion = Polynomial | MinMax


class Recruiter(Protocol):
    """What recruits a model's muscles frame by frame (static optimisation, MusIC)."""

    @property
    def paths(self) -> MusclePaths:
        """The muscles on their model."""
        ...

    def solve(self, q: FloatArray, u: FloatArray, tau: FloatArray) -> Solution:
        """One frame's recruitment from coordinates, speeds and generalized forces (n,)."""
        ...


@dataclass(frozen=True, slots=True)
class Solution:
    """One frame's recruitment.

    Attributes:
        activations: (M,) muscle activations, in [a_min, a_max].
        forces: (M,) muscle forces along their tendons, N.
        optimal_forces: (M,) the muscles' optimal forces at this state, N.
        controls: (K,) actuator controls.
        actuator_forces: (K,) actuator forces, N or N m.
        overflow: (n,) generalized force neither produced, N m or N.
        status: ``solved``, ``overflow`` (beyond capacity: see ``overflow``),
            ``invalid`` (a non-finite input; all outputs NaN) or ``failed``.
        iterations: solver iterations (summed over SQP steps or stages).
        seconds: time spent on the frame, moment arms included.

    """

    activations: FloatArray
    forces: FloatArray
    optimal_forces: FloatArray
    controls: FloatArray
    actuator_forces: FloatArray
    overflow: FloatArray
    status: str
    iterations: int
    seconds: float


class _Programme:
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
        self._active: tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_]] | None = None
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
    ) -> tuple[FloatArray, str, int]:
        """Solve with diagonal ``hessian`` (size,); (z, status, iterations).

        See the class docstring for the solver used.
        """
        lower, upper = self.limits(target, bounds)
        if self.overflow:
            if self._highs is None:
                msg = 'internal error: a programme with overflow variables needs HiGHS'
                raise RuntimeError(msg)
            eye = np.eye(self.equations)
            z, status = _highs_qp(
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
            return kept, SOLVED, 0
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
        status = str(result.info.status)
        self._resume = status != SOLVED
        if status == SOLVED:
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
        x (V,), OSQP's duals of [equations; bounds] (E + V,) and the active set;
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
    at_lower: npt.NDArray[np.bool_],
    at_upper: npt.NDArray[np.bool_],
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


def _unique_point(
    coefficients: FloatArray, target: FloatArray, bounds: FloatArray
) -> FloatArray | None:
    """The one solution of a square, regular system when it is within bounds, else None.

    Whatever the criterion, a regular square system leaves a single feasible
    point; a singular one, or a point out of bounds, goes to the programme.
    """
    try:
        x = np.asarray(np.linalg.solve(coefficients, target), dtype=np.float64)
    except np.linalg.LinAlgError:
        return None
    inside = bool(np.all(x >= bounds[:, 0]) and np.all(x <= bounds[:, 1]))
    error = float(np.abs(coefficients @ x - target).max())
    return x if inside and error <= 1e-9 + 1e-10 * float(np.abs(target).max()) else None


class _Block:
    """An independent part of the problem: equations ``rows``, variables ``columns`` of [a, c].

    The first ``muscles`` columns are muscle activations. A frame is solved
    first without overflow variables (ADMM converges several times faster
    without them), and with them only when that finds the frame infeasible.
    """

    def __init__(
        self,
        pattern: npt.NDArray[np.bool_],
        rows: npt.NDArray[np.intp],
        columns: npt.NDArray[np.intp],
        muscles: int,
    ) -> None:
        self.rows, self.columns, self.muscles = rows, columns, muscles
        self.equations, self.variables = len(rows), len(columns)
        self._pattern = pattern
        self._programmes: dict[bool, _Programme] = {}
        self._overflowed = False  # the last frame needed the overflow
        self._highs: highspy.Highs | None = None

    def programme(self, *, overflow: bool) -> _Programme:
        """The block's programme with or without overflow variables, made on first use."""
        if overflow not in self._programmes:
            self._programmes[overflow] = _Programme(
                self._pattern, overflow=overflow, highs=self.highs() if overflow else None
            )
        return self._programmes[overflow]

    def highs(self) -> highspy.Highs:
        """The block's HiGHS instance, made on first use."""
        if self._highs is None:
            self._highs = _new_highs()
        return self._highs

    def solve(
        self,
        criterion: Criterion,
        coefficients: FloatArray,
        target: FloatArray,
        bounds: FloatArray,
        *,
        toward: FloatArray | None = None,
    ) -> tuple[FloatArray, FloatArray, str, int]:
        """Solve the block: x (V,), overflow (E,), status, iterations.

        With ``toward`` (V,), minimise sum (x - toward)^2 whatever the criterion.
        """
        if not self.variables:  # nothing acts on these coordinates: all of it overflows
            return np.zeros(0), target.copy(), SOLVED, 0
        if self.variables == self.equations:  # e.g. residuals alone: one feasible point at most
            unique = _unique_point(coefficients, target, bounds)
            if unique is not None:
                return unique, np.zeros(self.equations), SOLVED, 0
        if isinstance(criterion, MinMax) and self.muscles and toward is None:
            return self._min_max(coefficients, target, bounds)
        total = 0
        # a block that overflowed last frame likely does again: skip ADMM's infeasibility proof
        for overflow in (True,) if self._overflowed else (False, True):
            programme = self.programme(overflow=overflow)
            if toward is not None or isinstance(criterion, MinMax) or criterion.p == 2:  # noqa: PLR2004
                z, status, iterations = self._quadratic(
                    programme, coefficients, target, bounds, toward=toward
                )
            else:
                z, status, iterations = self._sequential(
                    programme, coefficients, target, bounds, criterion.p
                )
            total += iterations
            if status == SOLVED:
                break
        spill = programme.overflow_of(z)
        self._overflowed = status == SOLVED and bool(np.abs(spill).max() > OVERFLOW_TOLERANCE)
        return z[: self.variables], spill, status, total

    def _quadratic(
        self,
        programme: _Programme,
        coefficients: FloatArray,
        target: FloatArray,
        bounds: FloatArray,
        *,
        toward: FloatArray | None = None,
    ) -> tuple[FloatArray, str, int]:
        """Minimise sum x^2, or sum (x - toward)^2 (plus the overflow penalty)."""
        linear = programme.linear()
        if toward is not None:
            linear = linear.copy()
            linear[: self.variables] -= 2.0 * toward
        return programme.solve(programme.quadratic, linear, coefficients, target, bounds)

    def _sequential(
        self,
        programme: _Programme,
        coefficients: FloatArray,
        target: FloatArray,
        bounds: FloatArray,
        p: float,
    ) -> tuple[FloatArray, str, int]:
        """Minimise sum |x|^p by SQP with an Armijo line search, from the p = 2 solution.

        A step whose quadratic programme fails ends the iteration at the last
        (feasible) iterate.
        """
        z, status, total = self._quadratic(programme, coefficients, target, bounds)
        if status != SOLVED:
            return z, status, total
        decision = slice(0, self.variables)
        penalty = programme.linear()
        for _ in range(MAX_STEPS):
            magnitude = np.maximum(np.abs(z[decision]), TINY)
            scale = float(np.sum(magnitude**p))  # J at z: the QP stays well scaled for large p

            def cost(x: FloatArray, scale: float = scale) -> float:
                return float(np.sum(np.abs(x[decision]) ** p) / scale + penalty @ x)

            gradient = np.zeros_like(z)
            hessian = np.zeros_like(z)
            gradient[decision] = p * magnitude ** (p - 1) * np.sign(z[decision]) / scale
            hessian[decision] = p * (p - 1) * magnitude ** (p - 2) / scale
            candidate, status, iterations = programme.solve(
                hessian, gradient - hessian * z + penalty, coefficients, target, bounds
            )
            total += iterations
            if status != SOLVED:
                # HiGHS can cycle on a degenerate step (overflow's exact penalty): the last
                # iterate is feasible and no worse than the p = 2 start; it stands
                break
            direction = candidate - z
            now, slope = cost(z), float((gradient + penalty) @ direction)
            step = 1.0
            while step > TINY and cost(z + step * direction) > now + ARMIJO * step * slope:
                step *= 0.5
            z = z + step * direction
            if np.abs(step * direction[decision]).max() < STEP_TOLERANCE:
                break
        return z, SOLVED, total

    def _min_max(
        self, coefficients: FloatArray, target: FloatArray, bounds: FloatArray
    ) -> tuple[FloatArray, FloatArray, str, int]:
        """Least largest activation t (plus sum |c|), by HiGHS; then least sum a^2 below t."""
        m, e = self.muscles, self.equations
        k = self.variables - m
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
            return np.full(self.variables, np.nan), np.full(e, np.nan), FAILED, int(result.nit)
        x = result.x
        largest = x[-1]
        controls = x[m : m + k] - x[m + k : m + 2 * k]
        overflow = x[m + 2 * k : m + 2 * k + e] - x[m + 2 * k + e : m + 2 * k + 2 * e]
        # among the activations with that largest one, the least sum a^2 (controls kept)
        upper = np.minimum(bounds[:m, 1], largest + MIN_MAX_SLACK)
        activations, status = _highs_qp(
            self.highs(),
            hessian=np.full(m, 2.0),
            linear=np.zeros(m),
            matrix=coefficients[:, :m],
            target=target - overflow - coefficients[:, m:] @ controls,
            lower=np.minimum(bounds[:m, 0], upper),
            upper=upper,
        )
        if status != SOLVED:  # HiGHS's QP can fail on a nearly-point set: keep the LP's vertex,
            activations = x[:m]  # a min/max solution too, without the tie-break
        return np.concatenate([activations, controls]), overflow, SOLVED, int(result.nit)


def _new_highs() -> highspy.Highs:
    """A silent HiGHS instance (HiGHS prints its banner once per process).

    Its QP solver can cycle on degenerate programmes (seen on min/max node
    problems of MusIC's databases): an iteration limit makes it give up, and
    the caller falls back (the LP's vertex, or a failed frame), in bounded time.
    """
    highs = highspy.Highs()  # type: ignore[no-untyped-call]
    highs.silent()
    highs.setOptionValue('qp_iteration_limit', QP_ITERATIONS)
    return highs


def _highs_qp(
    highs: highspy.Highs,
    *,
    hessian: FloatArray,
    linear: FloatArray,
    matrix: FloatArray,
    target: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
) -> tuple[FloatArray, str]:
    """Minimise x.H.x / 2 + linear.x subject to matrix x = target, lower <= x <= upper, H diagonal.

    HiGHS's active-set QP solver: exact where ADMM (OSQP) stalls, as on the
    min/max's second stage (many activations on their common upper bound, a
    feasible set that is nearly a point) or under the exact penalty's large costs.
    """
    rows, columns = matrix.shape
    model = highspy.HighsModel()
    lp = model.lp_
    lp.num_col_, lp.num_row_ = columns, rows
    lp.col_cost_ = np.asarray(linear, dtype=np.float64)
    lp.col_lower_, lp.col_upper_ = lower, upper
    lp.row_lower_ = lp.row_upper_ = target
    compressed = sparse.csc_matrix(matrix)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_ = compressed.indptr
    lp.a_matrix_.index_ = compressed.indices
    lp.a_matrix_.value_ = compressed.data
    curved = np.flatnonzero(hessian)
    if len(curved):
        quadratic = model.hessian_
        quadratic.dim_ = columns
        quadratic.format_ = highspy.HessianFormat.kTriangular
        quadratic.start_ = np.searchsorted(curved, np.arange(columns + 1))
        quadratic.index_ = curved
        quadratic.value_ = hessian[curved]
    highs.passModel(model)
    highs.run()
    if highs.getModelStatus() != highspy.HighsModelStatus.kOptimal:
        return np.full(columns, np.nan), FAILED
    return np.asarray(highs.getSolution().col_value), SOLVED


class StaticOptimization:
    """Static optimisation of a model's muscles and actuators, one frame at a time.

    Args:
        paths: the muscles on their model.
        actuators: residual and reserve actuators (see :func:`read_actuators`).
        criterion: :class:`Polynomial` or :class:`MinMax`.
        physiology: scale the maximal isometric forces by the rigid-tendon
            force-length-velocity curves (OpenSim's ``use_muscle_physiology``).
        coordinates: the coordinates whose generalized forces are to be produced
            (default: every unlocked one); the others are left free, and
            variables acting on none of them stay at the bound nearest zero.

    Raises:
        ModelError: an exponent below 1, physiology for muscles without curves,
            or an unknown or locked coordinate.

    """

    def __init__(
        self,
        paths: MusclePaths,
        actuators: Sequence[Actuator] = (),
        *,
        criterion: Criterion = QUADRATIC,
        physiology: bool = True,
        coordinates: Sequence[str] | None = None,
    ) -> None:
        if isinstance(criterion, Polynomial) and not criterion.p >= 1:
            msg = f'polynomial criterion: the exponent must be at least 1, not {criterion.p}'
            raise ModelError(msg)
        multibody = paths.multibody
        unlocked = [
            c
            for c, locked in zip(multibody.coordinates, multibody.locked, strict=True)
            if not locked
        ]
        chosen = unlocked if coordinates is None else list(coordinates)
        if not set(chosen) <= set(unlocked):
            unknown = sorted(set(chosen) - set(unlocked))
            msg = f'static optimisation: no such unlocked coordinate {", ".join(unknown)}'
            raise ModelError(msg)
        self.paths = paths
        self.criterion = criterion
        self.actuators = ActuatorMap(multibody, actuators)
        self.tendons = RigidTendon(paths.muscles) if physiology else None
        self.max_force = np.array([m.max_isometric_force for m in paths.muscles])
        self.rows = np.array(
            [multibody.coordinates.index(c) for c in unlocked if c in set(chosen)], dtype=np.intp
        )
        self.muscles, self.controls = len(paths.muscles), len(actuators)
        # bounds of [a, c]
        self.bounds = np.concatenate(
            [
                np.array([(m.min_control, m.max_control) for m in paths.muscles]).reshape(-1, 2),
                self.actuators.bounds,
            ]
        )
        pattern = np.concatenate([paths.structure().T, self.actuators.structure()], axis=1)[
            self.rows
        ]
        self.blocks = self._blocks(pattern)
        self._nearest_active: Active | None = None  # of the last correction (recruit toward)

    @property
    def names(self) -> tuple[str, ...]:
        """The muscles' names."""
        return self.paths.names

    def coefficients(self, q: FloatArray, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The equations' coefficients at one state, and the muscles' optimal forces.

        Returns:
            (n, M + K) generalized force of each muscle at full activation (moment
            arms times optimal force) and of each actuator at control 1; and the
            (M,) optimal forces, N.

        """
        lengths, arms = self.paths.frame(q)
        if self.tendons is None:
            optimal = self.max_force
        else:
            optimal = self.tendons.capacity(lengths, -(arms @ u))
        # frame()'s Jacobians and coupling are at q
        actuators = self.actuators.matrix(q, data=self.paths.data, coupling=self.paths.coupling)
        return np.concatenate([arms.T * optimal, actuators], axis=1), optimal

    def _blocks(self, pattern: npt.NDArray[np.bool_]) -> list[_Block]:
        """The connected components of the equations-variables graph."""
        equations = pattern.shape[0]
        graph = sparse.bmat(
            [[None, sparse.csr_matrix(pattern)], [sparse.csr_matrix(pattern.T), None]]
        )
        count, labels = connected_components(graph, directed=False)
        blocks = []
        for label in range(count):
            rows = np.flatnonzero(labels[:equations] == label)
            if not rows.size:  # acts on no equation: stays at its bound nearest zero
                continue
            columns = np.flatnonzero(labels[equations:] == label)
            muscles = int(np.sum(columns < self.muscles))
            blocks.append(_Block(pattern[np.ix_(rows, columns)], rows, columns, muscles))
        return blocks

    def solve(
        self,
        q: FloatArray,
        u: FloatArray,
        tau: FloatArray,
        *,
        guess: Callable[[FloatArray, FloatArray, FloatArray], FloatArray] | None = None,
    ) -> Solution:
        """Recruit the muscles for one frame.

        Args:
            q: (n,) coordinates, rad or m, in the model's order.
            u: (n,) speeds, rad/s or m/s (for the force-velocity curves).
            tau: (n,) generalized forces to produce, N m or N.
            guess: ``guess(q, coefficients, tau)``, (M + K,) activations and
                controls to recruit nearest to (``recruit``'s ``toward``), as
                MusIC's estimate; the criterion's optimum without it.

        """
        started = time.perf_counter()
        q, u = np.asarray(q, dtype=np.float64), np.asarray(u, dtype=np.float64)
        tau = np.asarray(tau, dtype=np.float64)
        if not (np.isfinite(q).all() and np.isfinite(u).all()):
            return self.invalid(started)
        coefficients, optimal = self.coefficients(q, u)
        toward = None if guess is None else guess(q, coefficients, tau)
        return self.recruit(coefficients, optimal, tau, toward=toward, started=started)

    def recruit(
        self,
        coefficients: FloatArray,
        optimal: FloatArray,
        tau: FloatArray,
        *,
        toward: FloatArray | None = None,
        started: float | None = None,
    ) -> Solution:
        """Recruit the muscles for one frame from its coefficients.

        Args:
            coefficients: (n, M + K) generalized forces at unit activation and
                control, as :meth:`coefficients` returns.
            optimal: (M,) the muscles' optimal forces at this state, N (idem).
            tau: (n,) generalized forces to produce, N m or N.
            toward: (M + K,) activations and controls to stay nearest to: the
                criterion becomes ``sum (x - toward)^2`` (the least-squares
                correction of an estimate, as MusIC's).
            started: ``time.perf_counter()`` when the frame began (for ``seconds``).

        """
        started = time.perf_counter() if started is None else started
        tau = np.asarray(tau, dtype=np.float64)
        coefficients = coefficients[self.rows]
        target = tau[self.rows]
        finite = np.isfinite(target).all() and np.isfinite(coefficients).all()
        if not (finite and (toward is None or np.isfinite(toward).all())):
            return self.invalid(started)
        overflow = np.zeros(self.paths.multibody.nq)
        nearest = None if toward is None else self._nearest(coefficients, target, toward)
        if nearest is not None:
            return self._solution(nearest, optimal, overflow, 0, started)
        # what acts on no equation: at its bound nearest zero, or nearest ``toward``
        x = np.clip(0.0 if toward is None else toward, self.bounds[:, 0], self.bounds[:, 1])
        total = 0
        for block in self.blocks:
            values, spill, status, iterations = block.solve(
                self.criterion,
                coefficients[np.ix_(block.rows, block.columns)],
                target[block.rows],
                self.bounds[block.columns],
                toward=None if toward is None else toward[block.columns],
            )
            total += iterations
            if status != SOLVED:
                return self._failed(started, FAILED, total)
            x[block.columns] = values
            overflow[self.rows[block.rows]] = spill
        return self._solution(x, optimal, overflow, total, started)

    def _nearest(
        self, coefficients: FloatArray, target: FloatArray, toward: FloatArray
    ) -> FloatArray | None:
        """The feasible x nearest ``toward``, the whole problem at once, by :func:`pivot`.

        Starts from the last frame's active set (or the bounds ``toward`` is at
        or beyond); None when pivoting does not settle, and the blocks solve it.
        """
        low, high = self.bounds[:, 0], self.bounds[:, 1]
        active = self._nearest_active or (toward <= low, toward >= high)
        two = np.full(len(toward), 2.0)
        pivoted = pivot(two, -2.0 * toward, coefficients, target, self.bounds, active=active)
        if pivoted is None:
            self._nearest_active = None
            return None
        x, _, self._nearest_active = pivoted
        return x

    def _solution(
        self,
        x: FloatArray,
        optimal: FloatArray,
        overflow: FloatArray,
        iterations: int,
        started: float,
    ) -> Solution:
        """The frame's solution from [a, c] (M + K,) and the overflow (n,)."""
        total = iterations
        activations, control = x[: self.muscles], x[self.muscles :]
        flagged = np.abs(overflow).max(initial=0.0) > OVERFLOW_TOLERANCE
        return Solution(
            activations=activations,
            forces=activations * optimal,
            optimal_forces=optimal,
            controls=control,
            actuator_forces=control * self.actuators.optimal_force,
            overflow=overflow,
            status=OVERFLOW if flagged else SOLVED,
            iterations=total,
            seconds=time.perf_counter() - started,
        )

    def invalid(self, started: float) -> Solution:
        """The solution of a frame with non-finite input, begun at ``started``: all NaN."""
        return self._failed(started, INVALID, 0)

    def _failed(self, started: float, status: str, iterations: int) -> Solution:
        """A frame without a solution: every output NaN."""
        muscles, controls = np.full(self.muscles, np.nan), np.full(self.controls, np.nan)
        return Solution(
            activations=muscles,
            forces=muscles,
            optimal_forces=muscles,
            controls=controls,
            actuator_forces=controls,
            overflow=np.full(self.paths.multibody.nq, np.nan),
            status=status,
            iterations=iterations,
            seconds=time.perf_counter() - started,
        )
