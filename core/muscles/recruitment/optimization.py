"""The static optimisation of a model's muscles and actuators, frame by frame.

The front of the recruitment (see :mod:`kinestream.core.muscles.recruitment`):
a frame's coefficients from the model, the feasible point nearest a guess
by :func:`~.active_set.pivot` on the whole problem, else each block's
programme, and the frame's :class:`~.solution.Solution`.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from kinestream.core.errors import ModelError
from kinestream.core.model.actuators import ActuatorMap
from kinestream.core.muscles.hill import RigidTendon
from kinestream.core.muscles.recruitment.active_set import pivot
from kinestream.core.muscles.recruitment.blocks import decompose
from kinestream.core.muscles.recruitment.criteria import QUADRATIC, PolynomialCriterion
from kinestream.core.muscles.recruitment.solution import (
    OVERFLOW_TOLERANCE,
    Solution,
    SolverStatus,
)

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    import numpy.typing as npt

    from kinestream.core.model.actuators import Actuator
    from kinestream.core.muscles.paths import MusclePaths
    from kinestream.core.muscles.recruitment.active_set import Active
    from kinestream.core.muscles.recruitment.criteria import Criterion

    FloatArray = npt.NDArray[np.float64]


class StaticOptimization:
    """Static optimisation of a model's muscles and actuators, one frame at a time.

    Args:
        paths: the muscles on their model.
        actuators: residual and reserve actuators (see :func:`read_actuators`).
        criterion: :class:`~.criteria.PolynomialCriterion` or :class:`~.criteria.MinMax`.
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
        if isinstance(criterion, PolynomialCriterion) and not criterion.p >= 1:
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
        self.blocks = decompose(pattern, muscles=self.muscles)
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
        # frame()'s Jacobians and slopes are at q
        actuators = self.actuators.matrix(q, data=self.paths.data, slopes=self.paths.slopes)
        return np.concatenate([arms.T * optimal, actuators], axis=1), optimal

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
            if status != SolverStatus.SOLVED:
                return self._failed(started, SolverStatus.FAILED, total)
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
            status=SolverStatus.OVERFLOW if flagged else SolverStatus.SOLVED,
            iterations=total,
            seconds=time.perf_counter() - started,
        )

    def invalid(self, started: float) -> Solution:
        """The solution of a frame with non-finite input, begun at ``started``: all NaN."""
        return self._failed(started, SolverStatus.INVALID, 0)

    def _failed(self, started: float, status: SolverStatus, iterations: int) -> Solution:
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
