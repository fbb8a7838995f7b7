"""Musculotendon paths of an OpenSim model: lengths and moment arms, vectorised over muscles.

A path is its points in order: fixed points on a body, conditional points
(active while a coordinate is within a range) and moving points (whose
location on the body is a function of a coordinate). The length is the sum of
the straight segments between the active points (gait2392 has no wrapping; a
path with wrap objects loads, with a warning naming the muscle, and is taken
straight). The moment arm about coordinate j is r_j = -dL/dq_j, computed from
Pinocchio's joint Jacobians and, for moving points, the derivative of their
location (not by finite differences):
dL/dq = sum_k u_k . (dp_{k+1}/dq - dp_k/dq), u_k the unit vector of segment k.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from kinestream.core.errors import ModelError
from kinestream.core.model.custom import MIRROR, REFERENCE_HEIGHT, read_rows
from kinestream.core.model.functions import Constant, FunctionBank
from kinestream.core.model.multibody import JointFrames, moving_coordinates
from kinestream.core.model.osim import XmlReader, parse_xml
from kinestream.core.muscles import path_kernels
from kinestream.core.muscles.hill import THELEN, read_thelen_curves

if TYPE_CHECKING:
    import xml.etree.ElementTree as ET
    from collections.abc import Sequence

    import numpy.typing as npt

    from kinestream.core.model.functions import Function
    from kinestream.core.model.multibody import Multibody
    from kinestream.core.muscles.hill import ThelenCurves

    FloatArray = npt.NDArray[np.float64]
    IntArray = npt.NDArray[np.intp]

LOG = logging.getLogger(__name__)
MUSCLE_TYPES = (
    'Thelen2003Muscle',
    'Millard2012EquilibriumMuscle',
    'DeGrooteFregly2016Muscle',
    'Schutte1993Muscle_Deprecated',
)


@dataclass(frozen=True, slots=True)
class PathPoint:
    """A point of a path on ``body``.

    Attributes:
        location: (3,) in the body frame, m (for a moving point: unused).
        condition: (coordinate, low, high): active only while low <= q <= high.
        moving: (coordinate, function) per axis x, y, z: the location is f(q).

    """

    body: str
    location: FloatArray
    condition: tuple[str, float, float] | None = None
    moving: tuple[tuple[str, Function], ...] | None = None


@dataclass(frozen=True, slots=True)
class Muscle:
    """A muscle: its path and Hill-model parameters (N, m, rad).

    Attributes:
        min_control: lowest activation static optimisation may give it (OpenSim's
            ``min_control``; 0.01 for gait2392's muscles).
        max_control: highest activation.
        curves: force-length-velocity curves of its muscle model, None where the
            source gives none (CusToM's tables).

    """

    name: str
    points: tuple[PathPoint, ...]
    max_isometric_force: float
    optimal_fiber_length: float
    tendon_slack_length: float
    pennation_angle: float
    min_control: float = 0.0
    max_control: float = 1.0
    curves: ThelenCurves | None = None


def _coordinate(path: str) -> str:
    return path.rstrip('/').rsplit('/', 1)[-1]


def _point(reader: XmlReader, element: ET.Element, where: str) -> PathPoint:
    body = _coordinate(reader.text(element, 'socket_parent_frame', where))
    if element.tag == 'MovingPathPoint':
        axes = []
        for axis in 'xyz':
            holder = element.find(f'{axis}_location')
            if holder is None or len(holder) != 1:
                reader.fail(where, f'MovingPathPoint without a {axis}_location function')
            coordinate = _coordinate(reader.text(element, f'socket_{axis}_coordinate', where, ''))
            axes.append((coordinate, reader.function(holder[0], where)))
        return PathPoint(body=body, location=np.zeros(3), moving=tuple(axes))
    location = reader.numbers(element, 'location', where, 3)
    if element.tag == 'ConditionalPathPoint':
        low, high = reader.numbers(element, 'range', where, 2)
        coordinate = _coordinate(reader.text(element, 'socket_coordinate', where))
        return PathPoint(
            body=body, location=location, condition=(coordinate, float(low), float(high))
        )
    if element.tag != 'PathPoint':
        reader.fail(where, f'unsupported path point type {element.tag}')
    return PathPoint(body=body, location=location)


def read_muscles(path: Path) -> tuple[Muscle, ...]:
    """The muscles of an OpenSim model file, with their paths.

    Raises:
        ModelError: a malformed muscle or path point, naming it.

    """
    reader = XmlReader(path)
    root = parse_xml(path)
    muscles = []
    for kind in MUSCLE_TYPES:
        for element in root.iterfind(f'.//ForceSet/objects/{kind}'):
            name = element.get('name', '')
            where = f'{kind} "{name}"'
            points = tuple(
                _point(reader, p, f'{where} / {p.tag} "{p.get("name", "")}"')
                for p in element.findall('GeometryPath/PathPointSet/objects/*')
            )
            if len(points) < 2:  # noqa: PLR2004
                reader.fail(where, 'a path needs at least two points')
            if element.findall('GeometryPath/PathWrapSet/objects/*'):
                LOG.warning(
                    '%s: %s: wrapping is not modelled; its path is taken straight', path, name
                )

            def number(
                tag: str,
                default: str | None = None,
                where: str = where,
                element: ET.Element = element,
            ) -> float:
                return float(reader.text(element, tag, where, default))

            muscles.append(
                Muscle(
                    name=name,
                    points=points,
                    max_isometric_force=number('max_isometric_force'),
                    optimal_fiber_length=number('optimal_fiber_length'),
                    tendon_slack_length=number('tendon_slack_length'),
                    pennation_angle=number('pennation_angle_at_optimal', '0'),
                    min_control=number('min_control', '0.01' if kind == THELEN else '0'),
                    max_control=number('max_control', '1'),
                    curves=read_thelen_curves(element, reader, where) if kind == THELEN else None,
                )
            )
    return tuple(muscles)


class MusclePaths:
    """Lengths and moment arms of muscles on a model, frame by frame.

    Args:
        multibody: the model.
        muscles: its muscles.

    Raises:
        ModelError: no muscles, a path point on an unknown body, or a coordinate
            the model lacks.

    """

    def __init__(self, multibody: Multibody, muscles: Sequence[Muscle]) -> None:
        if not muscles:
            msg = f'no muscles on the model (kinds read: {", ".join(MUSCLE_TYPES)})'
            raise ModelError(msg)
        self.multibody = multibody
        self.muscles = tuple(muscles)
        self.names = tuple(m.name for m in muscles)
        index = {c: i for i, c in enumerate(multibody.coordinates)}
        points = [p for m in muscles for p in m.points]
        for muscle in muscles:
            for point in muscle.points:
                if point.body not in multibody.body_frames:
                    msg = f'muscle {muscle.name}: path point on unknown body {point.body!r}'
                    raise ModelError(msg)
                used = [point.condition[0]] if point.condition else []
                used += [c for c, _ in point.moving or () if c]
                for coordinate in used:
                    if coordinate not in index:
                        msg = (
                            f'muscle {muscle.name}: path point on unknown coordinate {coordinate!r}'
                        )
                        raise ModelError(msg)
        self._points = points
        self._muscle_of = np.repeat(np.arange(len(muscles)), [len(m.points) for m in muscles])
        self._index = index
        model = multibody.model
        self.data = model.createData()  # Pinocchio data, at the q of the last frame() call
        self.slopes = np.ones(model.nv)  # dq_pin/dq of each dof at that q
        frames = [model.frames[multibody.body_frames[p.body]] for p in points]
        joints = sorted({f.parentJoint for f in frames})
        self._joints = JointFrames(model, joints)
        self._joint_of = np.array([joints.index(f.parentJoint) for f in frames], dtype=np.intp)
        # body frame in its joint frame
        self._rotation_in_joint = np.stack([f.placement.rotation for f in frames])
        self._translation_in_joint = np.stack([f.placement.translation for f in frames])
        self._fixed = np.stack([p.location for p in points])
        # moving points: constant axes set once, the others (point, axis, coordinate, f) per frame
        self._sliding: list[tuple[int, int, int, Function]] = []
        for k, point in enumerate(points):
            for axis, (coordinate, function) in enumerate(point.moving or ()):
                if isinstance(function, Constant) or not coordinate:
                    self._fixed[k, axis] = function(np.zeros(1))[0]
                else:
                    self._sliding.append((k, axis, index[coordinate], function))
        # (point, axis, coordinate) of each sliding location, and its functions
        slide_point, slide_axis, slide_coordinate = (
            np.array([entry[i] for entry in self._sliding], dtype=np.intp) for i in range(3)
        )
        self._slides: tuple[IntArray, IntArray, IntArray] = (
            slide_point,
            slide_axis,
            slide_coordinate,
        )
        self._slide_functions = FunctionBank([entry[3] for entry in self._sliding])
        conditions = [(k, p.condition) for k, p in enumerate(points) if p.condition is not None]
        self._conditional = np.array([k for k, _ in conditions], dtype=np.intp)
        self._condition_coordinate = np.array([index[c[0]] for _, c in conditions], dtype=np.intp)
        self._condition_range = np.array([c[1:] for _, c in conditions], dtype=np.float64).reshape(
            -1, 2
        )
        # one frame, so that the compiled kernel is loaded now, not at a stream's first frame
        self._lengths_and_arms(np.zeros(multibody.nq))

    def structure(self) -> npt.NDArray[np.bool_]:
        """(M, n) true where a moment arm can be nonzero, from the model's structure.

        A coordinate can move a muscle's path when its joint moves one of the
        path's bodies relative to another (it supports some of them but not all),
        or when it moves a point along its body.
        """
        result = np.zeros((len(self.muscles), self.multibody.nq), dtype=bool)
        for m, muscle in enumerate(self.muscles):
            result[m, moving_coordinates(self.multibody, [p.body for p in muscle.points])] = True
            for point in muscle.points:
                for coordinate, _ in point.moving or ():
                    if coordinate:
                        result[m, self._index[coordinate]] = True
        return result

    def crossed(self) -> tuple[str, ...]:
        """The coordinates some muscle's path depends on (:meth:`structure`), in model order."""
        used = np.flatnonzero(self.structure().any(axis=0))
        return tuple(self.multibody.coordinates[j] for j in used)

    def _locations(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Point locations in their body frames (P, 3), and the slope (S,) of each sliding one."""
        locations = self._fixed.copy()
        if not self._sliding:
            return locations, np.zeros(0)
        point, axis, coordinate = self._slides
        value, slope, _ = self._slide_functions(q[coordinate])
        locations[point, axis] = value
        return locations, slope

    def active(self, q: FloatArray) -> npt.NDArray[np.bool_]:
        """(P,) which path points count at coordinates q (n,)."""
        active = np.ones(len(self._points), dtype=bool)
        value = np.asarray(q, dtype=np.float64)[self._condition_coordinate]
        low, high = self._condition_range[:, 0], self._condition_range[:, 1]
        active[self._conditional] = (low <= value) & (value <= high)
        return active

    def frame(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Lengths (M,) m and moment arms (M, n) m (m/m for translations) at coordinates q (n,).

        A segment from point A to point B, unit vector u, lengthens at
        u . (v_B - v_A); a point p on joint j moves at v_O + w x p from the joint's
        Jacobian, so u . v_p = [u, p x u] . J_j v: each point's pull (the sum of
        its segments' +-u) puts a wrench [pull, p x pull] (ground frame) on its
        joint, and dL/dq_pin is the sum of the wrenches . J_j
        (:func:`kinestream.core.muscles.path_kernels.lengths_and_arms`).
        """
        lengths, arms, zero = self._lengths_and_arms(np.asarray(q, dtype=np.float64))
        if zero.any():
            names = sorted(self.names[m] for m in np.flatnonzero(zero))
            msg = f'muscles {", ".join(names)}: zero-length path segment'
            raise ModelError(msg)
        return lengths, arms

    def _lengths_and_arms(
        self, q: FloatArray
    ) -> tuple[FloatArray, FloatArray, npt.NDArray[np.bool_]]:
        """:meth:`frame`'s lengths and arms, and the muscles with a zero-length segment."""
        model, data, joints = self.multibody.model, self.data, self._joints
        q_pin, slopes, _ = self.multibody.terms(q[None, :])
        self.slopes = slopes[0]
        pin.computeJointJacobians(model, data, q_pin[0])
        local, slide = self._locations(q)
        rotations, origins = joints.placements(data)
        return path_kernels.lengths_and_arms(
            (
                np.ascontiguousarray(rotations),
                np.ascontiguousarray(origins),
                self._joint_of,
                self._rotation_in_joint,
                self._translation_in_joint,
            ),
            (local, np.flatnonzero(self.active(q)), self._muscle_of),
            (np.ascontiguousarray(data.J), joints.masks, self.multibody.drivers, slopes[0]),
            (*self._slides, slide),
            len(self.muscles),
            self.multibody.nq,
        )


CUSTOM_SEGMENTS = {'Pelvis': 'PelvisSacrum', 'Thigh': 'Thigh', 'Shank': 'Shank', 'Foot': 'Foot'}


def custom_leg_muscles(folder: Path | str, *, height: float) -> tuple[Muscle, ...]:
    """CusToM's 41 leg muscles per side (leg_muscles.csv, leg_muscle_path_points.csv).

    Points are in their segment's frame (origin at its centre of mass, as the
    bodies of :func:`~kinestream.core.model.custom.custom_leg_model`), scaled by
    height / 1.80 m, and mirrored (z negated) for the left side; names end in
    ``_r`` and ``_l``. No wrapping in this model.

    Raises:
        ModelError: a missing table, or a point on an unknown segment.

    """
    folder = Path(folder)
    k = height / REFERENCE_HEIGHT
    parameters = {r['muscle']: r for r in read_rows(folder / 'leg_muscles.csv')}
    paths: dict[str, list[tuple[int, str, FloatArray]]] = {}
    for row in read_rows(folder / 'leg_muscle_path_points.csv'):
        if row['segment'] not in CUSTOM_SEGMENTS:
            where = folder / 'leg_muscle_path_points.csv'
            msg = f'{where}: {row["muscle"]} on unknown segment {row["segment"]!r}'
            raise ModelError(msg)
        point = k * np.array([float(row[a]) for a in 'xyz'])
        paths.setdefault(row['muscle'], []).append((int(row['order']), row['segment'], point))
    muscles = []
    for side, mirror in (('R', np.ones(3)), ('L', MIRROR)):
        for name, points in paths.items():
            values = parameters.get(name)
            if values is None:
                msg = f'{folder / "leg_muscles.csv"}: no parameters for muscle {name}'
                raise ModelError(msg)

            def body(segment: str, side: str = side) -> str:
                mapped = CUSTOM_SEGMENTS[segment]
                return mapped if mapped == 'PelvisSacrum' else f'{side}{mapped}'

            muscles.append(
                Muscle(
                    name=f'{name}_{side.lower()}',
                    points=tuple(
                        PathPoint(body(segment), location * mirror)
                        for _, segment, location in sorted(points, key=lambda p: p[0])
                    ),
                    max_isometric_force=float(values['f0_N']),
                    optimal_fiber_length=float(values['l0_m']),
                    tendon_slack_length=float(values['ls_m']),
                    pennation_angle=float(np.deg2rad(float(values['pennation_deg']))),
                )
            )
    return tuple(muscles)
