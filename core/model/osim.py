"""Read an OpenSim model (.osim, format 40000 and later) into plain records.

Bodies with their inertial parameters, joints with their parent and child
offset frames and their spatial transform (six transform axes, each a
function of one coordinate or a constant), coordinates with ranges and locks,
markers. PinJoint, SliderJoint and WeldJoint are written as the transform axes
they stand for; other joint types are refused with their name.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

import numpy as np

from kinestream.core.errors import ModelError
from kinestream.core.model.functions import (
    Constant,
    Function,
    Linear,
    Multiplier,
    NaturalSpline,
    PiecewiseLinear,
    Polynomial,
    SimmSpline,
)

if TYPE_CHECKING:
    import numpy.typing as npt

    FloatArray = npt.NDArray[np.float64]

GROUND = 'ground'
ROTATION = 'rotation'
TRANSLATION = 'translation'


@dataclass(frozen=True, slots=True)
class Body:
    """A rigid body: mass (kg), centre of mass (3,) and inertia (3, 3) about it, body frame."""

    name: str
    mass: float
    com: FloatArray
    inertia: FloatArray


@dataclass(frozen=True, slots=True)
class OffsetFrame:
    """A frame fixed on a body (or ground): translation (m) and rotation matrix in the body."""

    name: str
    body: str
    translation: FloatArray
    rotation: FloatArray


@dataclass(frozen=True, slots=True)
class Coordinate:
    """A generalized coordinate: range, default value, locked; rad or m."""

    name: str
    default: float
    range: tuple[float, float]
    locked: bool
    clamped: bool


@dataclass(frozen=True, slots=True)
class TransformAxis:
    """One axis of a spatial transform: rotation about or translation along ``axis``.

    The amount is ``function(q[coordinate])``, or ``function(0)`` without a coordinate.
    """

    kind: str
    axis: FloatArray
    coordinate: str | None
    function: Function


@dataclass(frozen=True, slots=True)
class Joint:
    """A joint: child frame pose in the parent frame, X_FM = translation then rotations.

    Translations are along axes of the parent frame F; rotations are applied in
    order, each about its axis in the frame left by the previous ones (body-fixed).
    """

    name: str
    kind: str
    parent: OffsetFrame
    child: OffsetFrame
    coordinates: tuple[Coordinate, ...]
    axes: tuple[TransformAxis, ...]


@dataclass(frozen=True, slots=True)
class Marker:
    """A marker fixed on a body, location (3,) in the body frame, m."""

    name: str
    body: str
    location: FloatArray


@dataclass(frozen=True, slots=True)
class OsimModel:
    """What a .osim file describes, in the file's order (its CoordinateSet order)."""

    source: Path
    name: str
    gravity: FloatArray
    bodies: dict[str, Body]
    joints: tuple[Joint, ...]
    markers: tuple[Marker, ...]

    @property
    def coordinates(self) -> tuple[Coordinate, ...]:
        """Every coordinate, in CoordinateSet order (joint by joint)."""
        return tuple(c for joint in self.joints for c in joint.coordinates)


class XmlReader:
    """Reads values out of an OpenSim XML file; errors name the file and the element."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def error(self, where: str, what: str) -> ModelError:
        """The error to raise about element ``where``."""
        return ModelError(f'{self.path}: {where}: {what}')

    def fail(self, where: str, what: str) -> NoReturn:
        """Raise the error about element ``where``."""
        raise self.error(where, what)

    def text(self, element: ET.Element, tag: str, where: str, default: str | None = None) -> str:
        """The stripped text of child ``tag``, ``default`` when absent (an error without one)."""
        found = element.find(tag)
        if found is None or found.text is None:
            if default is not None:
                return default
            raise self.error(where, f'missing <{tag}>')
        return found.text.strip()

    def numbers(
        self, element: ET.Element, tag: str, where: str, count: int | None = None
    ) -> FloatArray:
        """The numbers of child ``tag`` (exactly ``count`` of them when given)."""
        text = self.text(element, tag, where)
        try:
            values = np.array([float(v) for v in text.split()], dtype=np.float64)
        except ValueError as err:
            raise self.error(where, f'<{tag}> is not a list of numbers: {text!r}') from err
        if count is not None and values.size != count:
            raise self.error(where, f'<{tag}> has {values.size} numbers, expected {count}')
        return values

    def function(self, element: ET.Element, where: str) -> Function:
        """The OpenSim function that ``element`` describes."""
        kind = element.tag
        if kind == 'Constant':
            return Constant(float(self.text(element, 'value', where)))
        if kind == 'LinearFunction':
            slope, intercept = self.numbers(element, 'coefficients', where, 2)
            return Linear(float(slope), float(intercept))
        if kind == 'MultiplierFunction':
            inner = element.find('function')
            if inner is None or len(inner) != 1:
                self.fail(where, 'MultiplierFunction without one inner <function>')
            return simplified(
                Multiplier(
                    float(self.text(element, 'scale', where, '1')), self.function(inner[0], where)
                )
            )
        if kind == 'PolynomialFunction':
            return Polynomial(tuple(self.numbers(element, 'coefficients', where).tolist()))
        if kind in ('SimmSpline', 'NaturalCubicSpline', 'PiecewiseLinearFunction'):
            x = tuple(self.numbers(element, 'x', where).tolist())
            y = tuple(self.numbers(element, 'y', where).tolist())
            splines: dict[str, type[SimmSpline | NaturalSpline | PiecewiseLinear]] = {
                'SimmSpline': SimmSpline,
                'NaturalCubicSpline': NaturalSpline,
                'PiecewiseLinearFunction': PiecewiseLinear,
            }
            try:
                return splines[kind](x, y)
            except ValueError as err:
                raise self.error(where, f'{kind}: {err}') from err
        raise self.error(where, f'unsupported function type {kind}')


def simplified(function: Multiplier) -> Function:
    """A multiplier of a constant or linear function as that function, scaled."""
    inner, scale = function.function, function.scale
    if isinstance(inner, Constant):
        return Constant(scale * inner.value)
    if isinstance(inner, Linear):
        return Linear(scale * inner.slope, scale * inner.intercept)
    return function


def rotation_xyz(angles: FloatArray) -> FloatArray:
    """Rotation matrix of body-fixed x-y-z angles (OpenSim frame orientations), (3, 3)."""
    a, b, c = angles
    rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    rz = np.array([[np.cos(c), -np.sin(c), 0], [np.sin(c), np.cos(c), 0], [0, 0, 1]])
    return np.asarray(rx @ ry @ rz, dtype=np.float64)


def _body_name(path: str) -> str:
    name = path.rstrip('/').rsplit('/', 1)[-1]
    return GROUND if name == GROUND else name


def _frames(reader: XmlReader, joint: ET.Element, where: str) -> dict[str, OffsetFrame]:
    frames = {}
    for frame in joint.findall('frames/PhysicalOffsetFrame'):
        name = frame.get('name', '')
        at = f'{where} / PhysicalOffsetFrame "{name}"'
        frames[name] = OffsetFrame(
            name=name,
            body=_body_name(reader.text(frame, 'socket_parent', at)),
            translation=reader.numbers(frame, 'translation', at, 3),
            rotation=rotation_xyz(reader.numbers(frame, 'orientation', at, 3)),
        )
    return frames


def _frame(
    reader: XmlReader, joint: ET.Element, socket: str, frames: dict[str, OffsetFrame], where: str
) -> OffsetFrame:
    path = reader.text(joint, socket, where)
    name = path.rstrip('/').rsplit('/', 1)[-1]
    if name in frames:
        return frames[name]
    return OffsetFrame(
        name=name, body=_body_name(path), translation=np.zeros(3), rotation=np.eye(3)
    )


def _coordinates(reader: XmlReader, joint: ET.Element, where: str) -> tuple[Coordinate, ...]:
    coordinates = []
    for element in joint.findall('coordinates/Coordinate'):
        name = element.get('name', '')
        at = f'{where} / Coordinate "{name}"'
        low, high = reader.numbers(element, 'range', at, 2)
        coordinates.append(
            Coordinate(
                name=name,
                default=float(reader.text(element, 'default_value', at, '0')),
                range=(float(low), float(high)),
                locked=reader.text(element, 'locked', at, 'false').lower() == 'true',
                clamped=reader.text(element, 'clamped', at, 'false').lower() == 'true',
            )
        )
    return tuple(coordinates)


def _custom_axes(
    reader: XmlReader, joint: ET.Element, names: set[str], where: str
) -> tuple[TransformAxis, ...]:
    axes = []
    for element in joint.findall('SpatialTransform/TransformAxis'):
        axis_name = element.get('name', '')
        at = f'{where} / TransformAxis "{axis_name}"'
        kind = ROTATION if axis_name.startswith(ROTATION) else TRANSLATION
        driver = reader.text(element, 'coordinates', at, '').split()
        if len(driver) > 1:
            reader.fail(at, f'functions of several coordinates {driver} are not supported')
        if driver and driver[0] not in names:
            reader.fail(at, f"coordinate {driver[0]!r} is not one of the joint's")
        functions = [
            child for child in element if child.get('name') == 'function' or child.tag == 'function'
        ]
        if len(functions) != 1:
            reader.fail(at, 'expected one function')
        function = functions[0][0] if functions[0].tag == 'function' else functions[0]
        axis = reader.numbers(element, 'axis', at, 3)
        norm = np.linalg.norm(axis)
        if norm == 0:
            reader.fail(at, 'axis is zero')
        axes.append(
            TransformAxis(
                kind, axis / norm, driver[0] if driver else None, reader.function(function, at)
            )
        )
    if [a.kind for a in axes] != [ROTATION] * 3 + [TRANSLATION] * 3:
        reader.fail(where, 'SpatialTransform must list rotation1-3 then translation1-3')
    return tuple(axes)


def _joint(reader: XmlReader, element: ET.Element) -> Joint:
    kind, name = element.tag, element.get('name', '')
    where = f'{kind} "{name}"'
    frames = _frames(reader, element, where)
    coordinates = _coordinates(reader, element, where)
    names = {c.name for c in coordinates}
    unit = Linear(1.0)
    if kind == 'CustomJoint':
        axes = _custom_axes(reader, element, names, where)
    elif kind in ('PinJoint', 'SliderJoint') and len(coordinates) == 1:
        axes = (
            TransformAxis(
                ROTATION if kind == 'PinJoint' else TRANSLATION,
                np.array([0.0, 0.0, 1.0]) if kind == 'PinJoint' else np.array([1.0, 0.0, 0.0]),
                coordinates[0].name,
                unit,
            ),
        )
    elif kind == 'WeldJoint':
        axes = ()
    else:
        reader.fail(
            where,
            f'unsupported joint type {kind} '
            '(supported: CustomJoint, PinJoint, SliderJoint, WeldJoint)',
        )
    return Joint(
        name=name,
        kind=kind,
        parent=_frame(reader, element, 'socket_parent_frame', frames, where),
        child=_frame(reader, element, 'socket_child_frame', frames, where),
        coordinates=coordinates,
        axes=axes,
    )


def tree_order(joints: tuple[Joint, ...] | list[Joint], path: Path) -> tuple[Joint, ...]:
    """Joints depth first from ground (children in file order): every subtree is contiguous.

    Pinocchio's algorithms on the joint-space inertia (CRBA, Jacobians) need
    the degrees of freedom of a subtree to follow its root's.

    Raises:
        ModelError: a joint does not connect to ground, or a body has two parent joints.

    """
    children: dict[str, list[Joint]] = {}
    for joint in joints:
        children.setdefault(joint.parent.body, []).append(joint)
    ordered: list[Joint] = []
    placed = {GROUND}
    stack = list(reversed(children.get(GROUND, [])))
    while stack:
        joint = stack.pop()
        if joint.child.body in placed:
            msg = f'{path}: joint {joint.name}: body {joint.child.body} has two parent joints'
            raise ModelError(msg)
        placed.add(joint.child.body)
        ordered.append(joint)
        stack.extend(reversed(children.get(joint.child.body, [])))
    done = {id(j) for j in ordered}
    missing = [j for j in joints if id(j) not in done]
    if missing:
        names = ', '.join(f'{j.name} ({j.parent.body} -> {j.child.body})' for j in missing)
        msg = f'{path}: joints {names} do not connect to ground (a loop or a missing body)'
        raise ModelError(msg)
    return tuple(ordered)


def parse_xml(path: Path) -> ET.Element:
    """The root element of an OpenSim XML file (model, setup, loads).

    Raises:
        ModelError: the file is missing or not well-formed XML.

    """
    try:
        return ET.parse(path).getroot()  # noqa: S314 - the user's own model and setup files
    except FileNotFoundError as err:
        msg = f'{path}: no such file'
        raise ModelError(msg) from err
    except ET.ParseError as err:
        msg = f'{path}: not well-formed XML: {err}'
        raise ModelError(msg) from err


def read_osim(path: Path | str) -> OsimModel:
    """Read an OpenSim model file.

    Raises:
        ModelError: missing or malformed file, or an unsupported element; the
            message names the file and the element.

    """
    path = Path(path)
    reader = XmlReader(path)
    root = parse_xml(path)
    model = root.find('Model')
    if model is None:
        reader.fail('OpenSimDocument', 'no <Model>')
    bodies = {}
    for element in model.findall('BodySet/objects/Body'):
        name = element.get('name', '')
        where = f'Body "{name}"'
        ixx, iyy, izz, ixy, ixz, iyz = reader.numbers(element, 'inertia', where, 6)
        bodies[name] = Body(
            name=name,
            mass=float(reader.text(element, 'mass', where)),
            com=reader.numbers(element, 'mass_center', where, 3),
            inertia=np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]),
        )
    joints = [_joint(reader, element) for element in model.findall('JointSet/objects/*')]
    for joint in joints:
        for frame in (joint.parent, joint.child):
            if frame.body != GROUND and frame.body not in bodies:
                reader.fail(
                    f'{joint.kind} "{joint.name}"',
                    f'frame {frame.name} is on unknown body {frame.body!r}',
                )
    tree_order(joints, path)
    markers = []
    for element in model.findall('MarkerSet/objects/Marker'):
        name = element.get('name', '')
        where = f'Marker "{name}"'
        body = _body_name(reader.text(element, 'socket_parent_frame', where))
        if body != GROUND and body not in bodies:
            reader.fail(where, f'unknown body {body!r}')
        markers.append(
            Marker(name=name, body=body, location=reader.numbers(element, 'location', where, 3))
        )
    gravity = (
        reader.numbers(model, 'gravity', 'Model', 3)
        if model.find('gravity') is not None
        else np.array([0.0, -9.80665, 0.0])
    )
    return OsimModel(
        source=path,
        name=model.get('name', path.stem),
        gravity=gravity,
        bodies=bodies,
        joints=tuple(joints),
        markers=tuple(markers),
    )
