"""Marker-based inverse kinematics, frame by frame, and its streaming form with derivatives.

For each frame, the coordinates q minimise

    sum_m w_m |p_m(q) - x_m|^2  +  W sum_c w_c (q_c - v_c)^2,    W = sum_m w_m

over the visible markers m (NaN ones are dropped for the frame, and from W)
and the coordinate tasks c, within the coordinates' ranges, by a projected
Levenberg-Marquardt iteration warm-started from the previous frame (with an
active set at the range limits, and a faint pull toward the start,
``ANCHOR_WEIGHT`` W |q - q_start|^2, so that directions the markers leave
free stay put instead of drifting; the reported cost leaves it out). This is
OpenSim's InverseKinematicsSolver objective (Simbody's Assembler: a markers
goal sum w |e|^2 / (2 W) plus each coordinate goal w_c (q_c - v_c)^2 / 2)
multiplied by 2 W: a coordinate task's weight is relative to the markers'
weighted mean squared distance, m^2 against rad^2 (or m^2).

Rotational coordinates whose range spans a full turn or more (a free joint's
rotations) are unbounded for the solver, so a trajectory goes on through
+-pi instead of sticking at the range's end; they stay continuous from frame
to frame (the first frame's are wrapped to within pi of the reference pose).

The first frame has no previous frame to start from (nor has a frame after
one without any visible marker): it is solved to convergence (more
iterations, tighter tolerances) from several starts, the reference pose
turned about the vertical (the root rotation whose axis is closest to
gravity) every 1/8 turn, and the lowest cost is kept (of equivalent minima,
the one nearest the reference); or from a given start alone. Each frame
reports whether its iteration met its tolerances (:attr:`FrameFit.converged`).

Locked coordinates stay at their reference value. A coordinate that no
visible marker (nor task) depends on in a frame keeps its previous value, and
the frame is flagged (coordinates no marker of the model ever depends on,
such as gait2392's mtp angles without a task, are held and reported once).
Positions are in the ground frame, m.

:class:`StreamingInverseKinematics` adds causal derivatives (Savitzky-Golay,
:class:`~kinestream.core.gait.filtering.CausalDifferentiator`) and the validity of
each estimate, as the inverse kinematics node publishes them;
:func:`stream_inverse_kinematics` runs a whole capture through it.
"""

from __future__ import annotations

import logging
from collections import deque
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from kinestream.core.errors import ModelError
from kinestream.core.gait import ik_kernels
from kinestream.core.gait.filtering import CausalDifferentiator
from kinestream.core.model.multibody import JointFrames

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

    import numpy.typing as npt

    from kinestream.core.model.multibody import Multibody
    from kinestream.core.model.osim import Marker

    FloatArray = npt.NDArray[np.float64]
    BoolArray = npt.NDArray[np.bool_]
    IntArray = npt.NDArray[np.intp]

LOG = logging.getLogger(__name__)
MAX_ITERATIONS = 50
STEP_TOLERANCE = 1e-6  # rad or m
COST_TOLERANCE = 1e-7  # relative decrease of the cost that ends the iteration
#: the first frame: solved to convergence
FIRST_MAX_ITERATIONS = 500
FIRST_STEP_TOLERANCE = 1e-10
FIRST_COST_TOLERANCE = 1e-14
FIRST_FRAMES_KEPT = 16  # first-frame solutions remembered (a loop's, a seek's)
HEADINGS = 8  # first-frame starts: the reference turned about the vertical every 1/8 turn
VERTICAL = 0.9  # |cos| between a root rotation axis and gravity for it to be the heading
TIE = 1e-9  # relative cost difference within which two first-frame minima are equivalent
NEAR = 1e-6  # rad^2 (m^2): squared distances to the reference this close are the same
DAMPING = 1e-9
#: weight of the pull toward a frame's start, per unit of marker weight, m^2/rad^2 (m^2/m^2)
ANCHOR_WEIGHT = 1e-9
STALLED = 1e8  # Levenberg-Marquardt damping beyond which no step decreases the cost
UNIFORM_TOLERANCE = 1e-9  # a Jacobian column equal for every marker: a root translation
FULL_TURN = 2 * np.pi - 1e-6  # a rotational range this wide is unbounded
#: a frame whose marker RMS exceeds this multiple of the median of the converged
#: frames before it (and RESIDUAL_FLOOR) is not trusted
RESIDUAL_FACTOR = 3.0
RESIDUAL_FLOOR = 0.01  # m
RESIDUAL_HISTORY = 200  # converged frames the median is taken over


_REPORTED: set[str] = set()


def _once(message: str) -> None:
    """Log a warning the first time this process sees it."""
    if message not in _REPORTED:
        _REPORTED.add(message)
        LOG.warning(message)


@dataclass(frozen=True, slots=True)
class CoordinateTask:
    """A coordinate's target in the cost (OpenSim's IKCoordinateTask).

    Attributes:
        weight: w_c, relative to the markers' weighted mean squared distance
            (per rad^2, or m^2 for a translation).
        value: v_c, rad or m.

    """

    weight: float
    value: float


@dataclass(frozen=True, slots=True)
class FrameFit:
    """Inverse kinematics of one frame.

    Attributes:
        q: (n,) coordinates, rad or m, model order.
        cost: the minimised objective (module docstring), m^2.
        rms: root-mean-square marker distance over the visible markers, m (NaN: none).
        max: largest marker distance, m (NaN: none visible).
        iterations: Levenberg-Marquardt iterations (all starts' for a first frame).
        converged: the iteration met its tolerances (not stopped by its iteration limit).
        flagged: an observable coordinate lost its markers and was held.

    """

    q: FloatArray
    cost: float
    rms: float
    max: float
    iterations: int
    converged: bool
    flagged: bool


@dataclass(frozen=True, slots=True)
class IKResult:
    """Inverse kinematics of F frames.

    Attributes:
        q: (F, n) coordinates, rad or m, model order.
        rms: (F,) root-mean-square marker residual, m, over the visible markers.
        max: (F,) largest marker residual, m.
        visible: (F, M) markers used in each frame (M: the markers matched to the data).
        flagged: (F,) frames where an observable coordinate lost its markers and was held.
        iterations: (F,) iterations used.
        converged: (F,) frames whose iteration met its tolerances.

    """

    q: FloatArray
    rms: FloatArray
    max: FloatArray
    visible: BoolArray
    flagged: BoolArray
    iterations: npt.NDArray[np.int64]
    converged: BoolArray


class InverseKinematics:
    """Inverse kinematics of a model against the labelled markers of a capture.

    Args:
        multibody: the model.
        markers: the model's markers.
        labels: the capture's marker labels, (M_data,): markers are matched by name.
        weights: weight per marker name; markers not named weigh ``default_weight``.
        default_weight: weight of the markers ``weights`` does not name (OpenSim's
            MarkersReference: 0 when a task set lists the markers to track).
        coordinate_tasks: a target per coordinate name (module docstring).
        reference: (n,) reference pose, rad or m (the model's default values;
            zeros when not given): locked coordinates are held at it, and the
            first frame starts from it.

    Markers of weight 0 are not used (:attr:`untracked`). Weighted markers of
    the model that the capture lacks, and capture labels the model lacks, are
    logged once and ignored (:attr:`missing`, :attr:`unknown`).

    Raises:
        ModelError: no marker to use, a negative weight, or a task for a
            coordinate the model does not have.

    """

    def __init__(
        self,
        multibody: Multibody,
        markers: Sequence[Marker],
        labels: Sequence[str],
        *,
        weights: Mapping[str, float] | None = None,
        default_weight: float = 1.0,
        coordinate_tasks: Mapping[str, CoordinateTask] | None = None,
        reference: FloatArray | None = None,
    ) -> None:
        self.multibody = multibody
        weights = weights or {}
        negative = {k: v for k, v in weights.items() if not v >= 0} | (
            {'(default)': default_weight} if not default_weight >= 0 else {}
        )
        if negative:
            msg = f'marker weights must be >= 0: {negative}'
            raise ModelError(msg)
        model_markers = {m.name: m for m in markers}
        by_name = {
            name: m
            for name, m in model_markers.items()
            if float(weights.get(name, default_weight)) > 0
        }
        self.untracked = tuple(name for name in model_markers if name not in by_name)
        self.used = tuple(label for label in labels if label in by_name)
        if not self.used:
            msg = f'no capture label matches a weighted model marker (labels {list(labels)[:5]}...)'
            raise ModelError(msg)
        self.columns = np.array([list(labels).index(name) for name in self.used], dtype=np.intp)
        self.missing = tuple(name for name in by_name if name not in set(labels))
        self.unknown = tuple(label for label in labels if label not in model_markers)
        if self.missing:
            _once('model markers missing from the capture, ignored: ' + ', '.join(self.missing))
        if self.unknown:
            _once('capture labels the model lacks, ignored: ' + ', '.join(self.unknown))
        self.weights = np.array([float(weights.get(name, default_weight)) for name in self.used])
        # first frames solved, by their targets and start: a replay that loops or seeks back
        # meets the same first frame again, and it has the same solution
        self._first_frames: dict[bytes, FrameFit] = {}
        self.model = pin.Model(multibody.model)
        self.frames = [self._add_marker_frame(by_name[name]) for name in self.used]
        self.data = self.model.createData()
        # the Pinocchio configuration and slopes of the last q placed, by its bytes: a step's
        # Jacobian is taken where its residual was, which need not expand q again
        self._placed: tuple[bytes, FloatArray, FloatArray] = (b'', np.empty(0), np.empty(0))
        self._placements()
        self.free = ~multibody.locked
        self.reference = (
            np.zeros(multibody.nq)
            if reference is None
            else np.asarray(reference, dtype=np.float64).copy()
        )
        self._tasks(coordinate_tasks or {})
        rotational = multibody.rotational
        ranges = multibody.ranges
        self.unbounded = rotational & (ranges[:, 1] - ranges[:, 0] >= FULL_TURN)
        self.low = np.where(self.unbounded, -np.inf, ranges[:, 0])
        self.high = np.where(self.unbounded, np.inf, ranges[:, 1])
        # coordinates some marker depends on (structurally: at a generic configuration)
        generic = np.random.default_rng(0).uniform(-0.1, 0.1, multibody.nq)
        positions, jacobian = self.markers_and_jacobian(generic)
        moves = np.abs(jacobian.reshape(len(self.frames), 3, -1)).sum(axis=1) > 0  # (M, n)
        self._moves = moves
        self._tasked = np.isin(np.arange(multibody.nq), self.task_index)
        self.observable = moves.any(axis=0) | self._tasked
        # the root's rotations: they move every marker
        self.root_rotations = np.flatnonzero(moves.all(axis=0) & rotational & self.free)
        self.unobservable = tuple(
            c for c, seen in zip(multibody.coordinates, self.observable, strict=True) if not seen
        )
        if self.unobservable:
            _once(
                'coordinates no marker depends on, held at their start: '
                + ', '.join(self.unobservable)
            )
        # one step, so that the compiled kernels are loaded now, not at a stream's first frame
        self.solve_frame(positions, generic, max_iterations=1)

    def _tasks(self, tasks: Mapping[str, CoordinateTask]) -> None:
        names = self.multibody.coordinates
        unknown = [name for name in tasks if name not in names]
        if unknown:
            msg = f'coordinate tasks for coordinates the model lacks: {unknown}'
            raise ModelError(msg)
        bad = {k: t.weight for k, t in tasks.items() if not t.weight >= 0}
        if bad:
            msg = f'coordinate task weights must be >= 0: {bad}'
            raise ModelError(msg)
        kept = [
            (names.index(name), task)
            for name, task in tasks.items()
            if task.weight > 0 and not self.multibody.locked[names.index(name)]
        ]
        self.task_index = np.array([i for i, _ in kept], dtype=np.intp)
        self.task_weights = np.array([t.weight for _, t in kept], dtype=np.float64)
        self.task_values = np.array([t.value for _, t in kept], dtype=np.float64)
        self._task_rows = np.eye(self.multibody.nq)[self.task_index]  # (T, n)

    def _add_marker_frame(self, marker: Marker) -> int:
        body = self.multibody.body_frames.get(marker.body)
        if body is None:
            msg = f'marker {marker.name}: the model has no body {marker.body!r}'
            raise ModelError(msg)
        parent = self.model.frames[body]
        placement = parent.placement * pin.SE3(
            np.eye(3), np.asarray(marker.location, dtype=np.float64)
        )
        return int(
            self.model.addFrame(
                pin.Frame(
                    f'marker:{marker.name}',
                    parent.parentJoint,
                    body,
                    placement,
                    pin.FrameType.OP_FRAME,
                )
            )
        )

    def _placements(self) -> None:
        parents = [self.model.frames[f].parentJoint for f in self.frames]
        joints = sorted(set(parents))
        self.joints = JointFrames(self.model, joints)
        self.joint_of = np.array([joints.index(j) for j in parents], dtype=np.intp)
        self.offsets = np.stack([self.model.frames[f].placement.translation for f in self.frames])

    def set_locations(self, locations: FloatArray) -> None:
        """Move the matched markers to (M, 3) locations in their bodies, m."""
        for frame_id, location in zip(self.frames, locations, strict=True):
            frame = self.model.frames[frame_id]
            body = self.model.frames[frame.parentFrame]
            frame.placement = body.placement * pin.SE3(
                np.eye(3), np.asarray(location, dtype=np.float64)
            )
            self.model.frames[frame_id] = frame
        self._placements()
        self._first_frames.clear()

    def locations(self) -> FloatArray:
        """(M, 3) current locations of the matched markers in their bodies, m."""
        out = np.empty((len(self.frames), 3))
        for i, frame_id in enumerate(self.frames):
            frame = self.model.frames[frame_id]
            body = self.model.frames[frame.parentFrame]
            out[i] = (body.placement.inverse() * frame.placement).translation
        return out

    def marker_positions(self, q: FloatArray) -> FloatArray:
        """Marker positions (M, 3) in ground at coordinates q (n,)."""
        q_pin, _ = self._terms(q)
        pin.forwardKinematics(self.model, self.data, q_pin)
        return self._positions()

    def _terms(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Pinocchio configuration and slopes (nv,) each at q (n,), the last ones kept."""
        key = np.asarray(q, dtype=np.float64).tobytes()
        if key != self._placed[0]:
            q_pin, slopes, _ = self.multibody.terms(q[None, :])
            self._placed = (key, q_pin[0], slopes[0])
        return self._placed[1], self._placed[2]

    def _positions(self) -> FloatArray:
        return self.joints.points(self.data, self.joint_of, self.offsets)[1]

    def markers_and_jacobian(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Marker positions (M, 3) in ground and their Jacobian (3M, n) with respect to q."""
        positions = self.marker_positions(q)
        return positions, self._jacobian(q, positions)

    def _jacobian(self, q: FloatArray, positions: FloatArray) -> FloatArray:
        """(3M, n) Jacobian of the marker positions (M, 3), which are those at q (n,)."""
        every = np.arange(3 * len(self.frames))
        return self._marker_jacobian(q, positions, every, np.ones(len(every)))

    def _marker_jacobian(
        self, q: FloatArray, positions: FloatArray, rows: IntArray, sqrt_w: FloatArray
    ) -> FloatArray:
        """(R, n) ``rows`` of :meth:`_jacobian`, each times its ``sqrt_w`` (R,)."""
        q_pin, slopes = self._terms(q)
        pin.computeJointJacobians(self.model, self.data, q_pin)
        return np.asarray(
            ik_kernels.weighted_jacobian(
                np.ascontiguousarray(self.data.J),
                self.joints.masks,
                self.joint_of,
                positions,
                self.multibody.drivers,
                slopes,
                rows,
                sqrt_w,
                self.multibody.nq,
            )
        )

    def _residual(
        self,
        q: FloatArray,
        targets: FloatArray,
        rows: BoolArray,
        sqrt_w: FloatArray,
        task_sqrt: FloatArray,
    ) -> tuple[FloatArray, FloatArray, FloatArray, float]:
        """Marker positions and errors (M, 3) each, the weighted residual (R,), and the cost.

        ``rows``: (3M,) the visible markers' coordinates; ``sqrt_w`` their
        square-root weights; ``task_sqrt`` (T,) the coordinate tasks', whose
        rows end the residual.
        """
        positions = self.marker_positions(q)
        errors = positions - targets
        residual = errors.reshape(-1)[rows] * sqrt_w
        if self.task_index.size:
            residual = np.concatenate(
                [residual, task_sqrt * (q[self.task_index] - self.task_values)]
            )
        return positions, errors, residual, float(residual @ residual)

    def _weighted_jacobian(
        self,
        q: FloatArray,
        positions: FloatArray,
        rows: IntArray,
        sqrt_w: FloatArray,
        tasks: FloatArray,
    ) -> FloatArray:
        """(R, n) Jacobian of :meth:`_residual`'s residual at q (markers at ``positions``).

        ``rows``: (R_m,) the visible markers' coordinates (3 m + axis);
        ``tasks``: (T, n) the coordinate tasks' weighted rows, which end it.
        """
        weighted = self._marker_jacobian(q, positions, rows, sqrt_w)
        return np.vstack([weighted, tasks]) if len(tasks) else weighted

    def solve_frame(
        self,
        targets: FloatArray,
        q: FloatArray,
        *,
        max_iterations: int = MAX_ITERATIONS,
        step_tolerance: float = STEP_TOLERANCE,
        cost_tolerance: float = COST_TOLERANCE,
    ) -> FrameFit:
        """One frame: (M, 3) matched targets (NaN: occluded), m, from start q (n,).

        Each step leaves out the coordinates held at a range limit that the
        descent would cross (an active set). The iteration ends when a step
        moves every coordinate by less than ``step_tolerance`` (rad or m) or
        decreases the cost by less than ``cost_tolerance`` of it (converged),
        when no damped step decreases the cost (converged: a minimum to
        rounding), or after ``max_iterations`` (not converged).
        """
        targets = np.asarray(targets, dtype=np.float64)
        visible = np.isfinite(targets).all(axis=1)
        rows = np.repeat(visible, 3)
        total = float(self.weights[visible].sum())
        sqrt_w = np.repeat(np.sqrt(self.weights), 3)[rows]
        task_sqrt = np.sqrt(total * self.task_weights)
        low, high = self.low, self.high
        q = np.clip(np.asarray(q, dtype=np.float64), low, high)
        # a faint pull toward the start: where the markers leave a direction free (a trunk
        # twisting one way at the lumbar joint and back at the thoracic), it stays where it
        # was; its weight w adds w |q - start|^2 to the objective, not to the cost
        held_at = q.copy()
        pull = total * ANCHOR_WEIGHT
        # the coordinates the visible markers (or tasks) depend on, structurally: at a pose
        # where a coordinate's column happens to vanish (a glenohumeral J1 while J2 is 0) it is
        # still solved for
        observed = self.free & (self._moves[visible].any(axis=0) | self._tasked)

        marker_rows = np.flatnonzero(rows)
        tasks = self._task_rows * task_sqrt[:, None]
        observed_index = np.flatnonzero(observed)

        def normal_equations(
            q: FloatArray, positions: FloatArray, residual: FloatArray
        ) -> tuple[FloatArray, FloatArray]:
            weighted = self._weighted_jacobian(q, positions, marker_rows, sqrt_w, tasks)
            hessian, gradient = ik_kernels.normal_equations(
                weighted, observed_index, residual, pull, q - held_at
            )
            return np.asarray(hessian), np.asarray(gradient)

        positions, errors, residual, cost = self._residual(q, targets, rows, sqrt_w, task_sqrt)
        objective = cost + pull * float(np.sum((q - held_at) ** 2))
        hessian, gradient = normal_equations(q, positions, residual)
        damping = 1e-6
        iterations = 0
        converged = False
        while iterations < max_iterations:
            iterations += 1
            # coordinates held at a range limit that the descent would cross: out of this step
            # (a step clipped at the limit would only creep along it)
            current = q[observed]
            held = ((current <= low[observed]) & (gradient > 0)) | (
                (current >= high[observed]) & (gradient < 0)
            )
            step = np.asarray(ik_kernels.damped_step(hessian, gradient, ~held, damping, DAMPING))
            trial = q.copy()
            trial[observed] = np.clip(current + step, low[observed], high[observed])
            trial_positions, trial_errors, trial_residual, trial_cost = self._residual(
                trial, targets, rows, sqrt_w, task_sqrt
            )
            trial_objective = trial_cost + pull * float(np.sum((trial - held_at) ** 2))
            if trial_objective <= objective:
                moved = np.abs(trial - q).max()
                decrease = objective - trial_objective
                q, errors, residual = trial, trial_errors, trial_residual
                objective, cost = trial_objective, trial_cost
                damping = max(damping / 10, 1e-12)
                if moved < step_tolerance or decrease <= cost_tolerance * objective:
                    converged = True
                    break
                # the Jacobian only where a next step is taken from
                hessian, gradient = normal_equations(q, trial_positions, residual)
            else:
                damping *= 10
                if damping > STALLED:
                    converged = True
                    break
        distances = np.linalg.norm(errors[visible], axis=1)
        return FrameFit(
            q=q,
            cost=cost,
            rms=float(np.sqrt(np.mean(distances**2))) if distances.size else float('nan'),
            max=float(distances.max()) if distances.size else float('nan'),
            iterations=iterations,
            converged=converged,
            flagged=bool((~observed & self.free & self.observable).any()),
        )

    def initial_guess(self, targets: FloatArray, q: FloatArray | None = None) -> FloatArray:
        """``q`` (default: the reference pose) moved so the markers' centroid meets the targets'.

        The root translations are the coordinates that move every marker the
        same way; they take the least-squares shift between the two centroids.
        """
        q = self.reference.copy() if q is None else np.array(q, dtype=np.float64)
        visible = np.isfinite(targets).all(axis=1)
        if not visible.any():
            return q
        positions, jacobian = self.markers_and_jacobian(q)
        columns = jacobian.reshape(len(self.frames), 3, -1)
        uniform = np.all(np.abs(columns - columns[:1]) < UNIFORM_TOLERANCE, axis=(0, 1)) & (
            np.abs(columns[0]).sum(axis=0) > 0
        )
        if not uniform.any():
            return q
        shift = (targets[visible] - positions[visible]).mean(axis=0)
        step, *_ = np.linalg.lstsq(columns[0][:, uniform], shift, rcond=None)
        q[uniform] += step
        return q

    def heading(self, q: FloatArray) -> int | None:
        """The root rotation whose axis at q (n,) is closest to vertical, if one is near it."""
        gravity = np.asarray(self.model.gravity.linear, dtype=np.float64)
        if not self.root_rotations.size or not np.linalg.norm(gravity) > 0:
            return None
        q_pin, slopes, _ = self.multibody.terms(np.asarray(q, dtype=np.float64)[None, :])
        pin.computeJointJacobians(self.model, self.data, q_pin[0])
        axes = np.asarray(self.data.J[3:]) @ (slopes[0][:, None] * self.multibody.incidence)
        axes = axes[:, self.root_rotations]  # (3, R) angular velocity per unit rate
        norms = np.linalg.norm(axes, axis=0)
        cosines = np.abs(gravity @ axes) / (np.linalg.norm(gravity) * np.maximum(norms, 1e-300))
        best = int(np.argmax(cosines))
        return int(self.root_rotations[best]) if cosines[best] >= VERTICAL else None

    def first_frame(self, targets: FloatArray, start: FloatArray | None = None) -> FrameFit:
        """The first frame of (M, 3) matched targets, m, solved to convergence.

        From ``start`` (n,) alone when given. Else from several starts: the
        reference pose, then it turned about the vertical every 1/8 turn
        (within the heading's range); the lowest cost is kept, and of minima
        within a relative ``TIE`` of it the one nearest the reference (the
        earliest start of those within ``NEAR`` of the nearest). Every start has its root
        translations put on the targets' centroid first. Unbounded rotations
        are wrapped to within pi of the reference (of ``start`` when given).
        The same targets from the same start (a replay looping or seeking back
        to its first frame) give the solution found the first time, at once.
        """
        base = self.reference if start is None else np.asarray(start, dtype=np.float64)
        base = np.clip(base, self.low, self.high)
        key = bytes([start is None]) + np.asarray(targets, np.float64).tobytes() + base.tobytes()
        known = self._first_frames.get(key)
        if known is None:
            known = self._first_frame(targets, base, searched=start is None)
            if len(self._first_frames) >= FIRST_FRAMES_KEPT:
                self._first_frames.pop(next(iter(self._first_frames)))
            self._first_frames[key] = known
        return known

    def _first_frame(self, targets: FloatArray, base: FloatArray, *, searched: bool) -> FrameFit:
        """:meth:`first_frame` from ``base``, turned about the vertical when ``searched``."""
        starts = [self.initial_guess(targets, base)]
        heading = self.heading(base) if searched else None
        if heading is not None:
            turns = base[heading] + 2 * np.pi * np.arange(1, HEADINGS) / HEADINGS
            turns = np.clip(turns, self.low[heading], self.high[heading])
            for value in np.unique(turns[turns != base[heading]]):
                turned = base.copy()
                turned[heading] = value
                starts.append(self.initial_guess(targets, turned))
        fits = [
            self.solve_frame(
                targets,
                q,
                max_iterations=FIRST_MAX_ITERATIONS,
                step_tolerance=FIRST_STEP_TOLERANCE,
                cost_tolerance=FIRST_COST_TOLERANCE,
            )
            for q in starts
        ]
        costs = np.array([fit.cost for fit in fits])
        offsets = np.stack([self._wrapped(fit.q, base) - base for fit in fits])
        distances = np.where(costs <= costs.min() * (1 + TIE), (offsets**2).sum(axis=1), np.inf)
        best = int(np.flatnonzero(distances <= distances.min() + NEAR)[0])
        fit = fits[best]
        return FrameFit(
            q=base + offsets[best],
            cost=fit.cost,
            rms=fit.rms,
            max=fit.max,
            iterations=sum(f.iterations for f in fits),
            converged=fit.converged,
            flagged=fit.flagged,
        )

    def _wrapped(self, q: FloatArray, base: FloatArray) -> FloatArray:
        """The coordinates q (n,) with their unbounded rotations within pi of ``base``."""
        offset = q - base
        turns = np.round(offset / (2 * np.pi))
        return np.where(self.unbounded, q - 2 * np.pi * turns, q)

    def track(
        self, targets: FloatArray, previous: FrameFit | None, start: FloatArray | None = None
    ) -> FrameFit:
        """The next frame of (M, 3) matched targets, warm-started from the previous fit's q.

        Without a previous fit, or after a frame without any visible marker,
        :meth:`first_frame` (from ``start`` when given; after such a frame its
        unbounded rotations are then taken within pi of the previous q). The
        offline :meth:`solve` and the streaming :class:`StreamingInverseKinematics`
        both go through it.
        """
        if previous is None:
            return self.first_frame(targets, start)
        if not np.isfinite(previous.rms):
            fit = self.first_frame(targets, start)
            return replace(fit, q=self._wrapped(fit.q, previous.q))
        return self.solve_frame(targets, previous.q)

    def solve(self, positions: FloatArray, q0: FloatArray | None = None) -> IKResult:
        """Every frame of (F, M_data, 3) capture positions (m, ground frame), warm-started.

        The first frame is solved to convergence: from ``q0`` (n,) when given,
        else from several starts (:meth:`first_frame`), as the IK node does.
        """
        targets = np.asarray(positions, dtype=np.float64)[:, self.columns]
        fits: list[FrameFit] = []
        previous: FrameFit | None = None
        for frame in targets:
            previous = self.track(frame, previous, q0)
            fits.append(previous)
        return IKResult(
            q=np.stack([f.q for f in fits]).reshape(len(fits), self.multibody.nq),
            rms=np.array([f.rms for f in fits]),
            max=np.array([f.max for f in fits]),
            visible=np.asarray(np.isfinite(targets).all(axis=2)),
            flagged=np.array([f.flagged for f in fits], dtype=bool),
            iterations=np.array([f.iterations for f in fits], dtype=np.int64),
            converged=np.array([f.converged for f in fits], dtype=bool),
        )

    def residuals(self, q: FloatArray, targets: FloatArray) -> tuple[FloatArray, FloatArray]:
        """RMS and largest marker distance (F,) at q (F, n) to matched targets (F, M, 3), m."""
        distances = np.full(targets.shape[:2], np.nan)
        for i in range(q.shape[0]):
            positions = self.marker_positions(q[i])
            distances[i] = np.linalg.norm(positions - targets[i], axis=1)
        return np.sqrt(np.nanmean(distances**2, axis=1)), np.nanmax(distances, axis=1)


@dataclass(frozen=True, slots=True)
class KinematicsEstimate:
    """One estimate of :class:`StreamingInverseKinematics`: the frame at its window's centre.

    Attributes:
        time: that frame's capture time, s.
        q: (n,) coordinates, rad or m; u (n,) rad/s or m/s; udot (n,) rad/s^2 or m/s^2.
        valid: every frame of the derivative window was trusted.
        marker_rms: that frame's RMS marker distance, m.

    """

    time: float
    q: FloatArray
    u: FloatArray
    udot: FloatArray
    valid: bool
    marker_rms: float


class StreamingInverseKinematics:
    """Inverse kinematics frame by frame with causal derivatives, as the IK node publishes it.

    Each pushed frame is fitted by :meth:`InverseKinematics.track` (the first
    to convergence from several starts, the next ones warm-started) and
    judged: it is trusted when its iteration converged, no observable
    coordinate lost its markers, some marker was visible, and its RMS marker
    distance is at most ``RESIDUAL_FACTOR`` times the median of the last
    ``RESIDUAL_HISTORY`` converged frames' (or ``RESIDUAL_FLOOR``, m, whichever
    is larger): a sudden worse fit (a swapped label) is not trusted, a lasting
    one (a marker that slipped) becomes the trial's after about half the
    history. Once ``window`` frames are in, each push returns the
    Savitzky-Golay estimate of the window's centre frame, a lag of
    ``(window - 1) / 2`` frames, valid only if every frame of the window was
    trusted.

    Args:
        ik: the inverse kinematics.
        rate: frame rate, Hz.
        window: derivative window, frames (odd).

    """

    def __init__(self, ik: InverseKinematics, rate: float, *, window: int = 9) -> None:
        self.ik = ik
        self._differentiator = CausalDifferentiator(rate, window=window)
        self._quality: deque[tuple[bool, float]] = deque(maxlen=window)
        self._history: deque[float] = deque(maxlen=RESIDUAL_HISTORY)
        self._previous: FrameFit | None = None

    @property
    def previous(self) -> FrameFit | None:
        """The fit of the last frame pushed (None before the first)."""
        return self._previous

    def trusted(self, fit: FrameFit) -> bool:
        """Whether a fit is trusted (class docstring), given the converged frames before it."""
        if not (fit.converged and not fit.flagged and np.isfinite(fit.rms)):
            return False
        if not self._history:
            return True
        return fit.rms <= max(RESIDUAL_FLOOR, RESIDUAL_FACTOR * float(np.median(self._history)))

    def push(self, time: float, targets: FloatArray) -> KinematicsEstimate | None:
        """Add the frame at ``time`` s of (M, 3) matched targets (m, NaN: occluded)."""
        fit = self.ik.track(targets, self._previous)
        self._previous = fit
        trusted = self.trusted(fit)
        if fit.converged and np.isfinite(fit.rms):
            self._history.append(fit.rms)
        self._quality.append((trusted, fit.rms))
        estimate = self._differentiator.push(time, fit.q)
        if estimate is None:
            return None
        t, q, u, udot = estimate
        return KinematicsEstimate(
            time=t,
            q=q,
            u=u,
            udot=udot,
            valid=all(ok for ok, _ in self._quality),
            marker_rms=self._quality[len(self._quality) // 2][1],
        )


@dataclass(frozen=True, slots=True)
class StreamedKinematics:
    """What the IK node publishes for a capture, one row per published frame (P of them).

    Attributes:
        times: (P,) stamps, s: the capture time of each window's centre frame.
        q: (P, n) coordinates, rad or m, model order.
        u: (P, n) velocities, rad/s or m/s.
        udot: (P, n) accelerations, rad/s^2 or m/s^2.
        valid: (P,) every frame of the derivative window was trusted.
        marker_rms: (P,) RMS marker distance of the centre frame, m.

    """

    times: FloatArray
    q: FloatArray
    u: FloatArray
    udot: FloatArray
    valid: BoolArray
    marker_rms: FloatArray


def stream_inverse_kinematics(
    ik: InverseKinematics,
    times: FloatArray,
    positions: FloatArray,
    *,
    rate: float,
    window: int = 9,
) -> StreamedKinematics:
    """A capture through :class:`StreamingInverseKinematics`, frame by frame, as the IK node runs.

    Args:
        ik: the inverse kinematics (its ``columns`` pick the capture's markers).
        times: (F,) frame times, s (the stamps of the marker frames).
        positions: (F, M_data, 3) capture positions, m, ground frame; NaN: occluded.
        rate: frame rate, Hz.
        window: derivative window, frames (odd).

    Returns:
        The P = F - window + 1 published frames (none when F < window).

    """
    stream = StreamingInverseKinematics(ik, rate, window=window)
    targets = np.asarray(positions, dtype=np.float64)[:, ik.columns]
    estimates = [
        e
        for e in (stream.push(float(t), frame) for t, frame in zip(times, targets, strict=True))
        if e is not None
    ]
    n = ik.multibody.nq
    return StreamedKinematics(
        times=np.array([e.time for e in estimates], dtype=np.float64),
        q=np.array([e.q for e in estimates], dtype=np.float64).reshape(-1, n),
        u=np.array([e.u for e in estimates], dtype=np.float64).reshape(-1, n),
        udot=np.array([e.udot for e in estimates], dtype=np.float64).reshape(-1, n),
        valid=np.array([e.valid for e in estimates], dtype=bool),
        marker_rms=np.array([e.marker_rms for e in estimates], dtype=np.float64),
    )
