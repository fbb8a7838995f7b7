"""CusToM's own models: a BiomechanicalModel.mat read into the model the .osim reader builds.

CusToM (github.com/anmuller/CusToM) saves its calibrated model as a MATLAB
struct ``BiomechanicalModel``. Its ``OsteoArticularModel`` is a tree of solids
(``mother``, ``child``, ``sister``: 1-based indices, 0 for none), each moved
by one joint coordinate of its own: a rotation (``joint`` 1) about, or a
translation (``joint`` 2) along, the unit axis ``a``. Solid j's frame follows
from its mother m's (forward kinematics, checked against CusToM's own
reconstruction errors and muscle lengths to 1e-15 m):

    p_j = p_m + R_m b_j,    R_j = R_m Rot(a_j, q_j) Rot(u_j, theta_j)

with ``b`` the joint's position in the mother's frame and ``Rot(u, theta)`` a
fixed rotation after the joint's (the feet's quarter turn). The root solid
``root0`` is fixed to the ground; the free joint is the chain of massless
solids 6dofTx, 6dofTy, 6dofTz (translations), 6dofRx, 6dofRy and the pelvis'
own rotation (about z): CusToM's ``FreeJointCoordinates`` in that order.
A solid's centre of mass ``c`` is in its frame, and its named points
(``anat_position``: joint nodes, muscle points, markers) are given from its
centre of mass: a point's location in the solid's frame is ``c + anat``.

Each joint coordinate is named after its solid (RHip_J1, RHip_J2, RThigh,
RShank, RAnkle_J1, RFoot, ...); a solid whose coordinate CusToM makes a
function of another's (``kinematic_dependancy``: the glenohumeral J3, minus
J1) is driven by that coordinate, so the model's coordinates are CusToM's
reduced ones. Muscles keep their CusToM names: path points on their solids,
``f0`` (N), ``l0`` and ``ls`` (m), ``alpha0`` (degrees), no force-length or
velocity curves (CusToM's simple muscle model: force = a f0). Lengths are
in m, angles in rad; CusToM's ground has z up, gravity 9.81 m/s^2.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.io
from scipy.io.matlab import MatReadError

from kinestream.core.errors import ModelError
from kinestream.core.model.custom import GRAVITY
from kinestream.core.model.functions import Constant, Linear
from kinestream.core.model.osim import (
    GROUND,
    ROTATION,
    TRANSLATION,
    Body,
    Coordinate,
    Joint,
    Marker,
    OffsetFrame,
    OsimModel,
    TransformAxis,
)
from kinestream.core.muscles.paths import Muscle, PathPoint

if TYPE_CHECKING:
    import numpy.typing as npt

    from kinestream.core.model.functions import Function

    FloatArray = npt.NDArray[np.float64]

SUFFIX = '.mat'
IDENTITY: Function = Linear(1.0, 0.0)
REVOLUTE, PRISMATIC = 1, 2
#: the free joint's coordinates, in the order of CusToM's FreeJointCoordinates
FREE_JOINT = ('6dofTx', '6dofTy', '6dofTz', '6dofRx', '6dofRy', 'PelvisSacrum')
SOLID_FIELDS = ('name', 'mother', 'child', 'sister', 'a', 'joint', 'b', 'c', 'm', 'I')
#: a dependency CusToM saves as a function handle, linear in one coordinate: @(q29)-q29
DEPENDENCY = re.compile(
    r'@\(q(?P<q>\d+)\)\s*(?P<scale>[+-]?\s*(\d+(\.\d*)?(e[+-]?\d+)?\s*\*\s*)?)q(?P=q)'
    r'\s*(?P<offset>[+-]\s*\d+(\.\d*)?(e[+-]?\d+)?)?$'
)


@dataclass(frozen=True, slots=True)
class CustomModel:
    """A CusToM model: the multibody description and its muscles.

    Attributes:
        osim: bodies, joints, coordinates and markers, as the .osim reader gives them.
        muscles: the muscles, in the file's order (CusToM's result rows).
        solids: every solid's name, in the file's order (CusToM's joint rows are
            the first 44).
        dependent: solid name to (driving solid, function) for the coordinates
            CusToM makes functions of others.

    """

    osim: OsimModel
    muscles: tuple[Muscle, ...]
    solids: tuple[str, ...]
    dependent: dict[str, tuple[str, Function]]


def is_custom_model(model: str | Path) -> bool:
    """Whether ``model`` names a CusToM model file (a .mat) rather than an .osim or ``custom``."""
    return str(model).lower().endswith(SUFFIX)


def _field(path: Path, record: Any, name: str, where: str) -> Any:  # noqa: ANN401 - MATLAB values
    if name not in getattr(record, '_fieldnames', ()):
        msg = f'{path}: not a CusToM model: no field {where}.{name}'
        raise ModelError(msg)
    return getattr(record, name)


def _vector(value: Any, where: str, path: Path) -> FloatArray:  # noqa: ANN401 - MATLAB values
    try:
        vector = np.asarray(value, dtype=np.float64).reshape(3)
    except (TypeError, ValueError) as err:
        msg = f'{path}: {where} is not a 3-vector: {value!r}'
        raise ModelError(msg) from err
    return vector


def _index(value: Any) -> int:  # noqa: ANN401 - MATLAB values
    """A 1-based MATLAB index as 0-based; -1 for none (0 or empty)."""
    return int(value) - 1 if np.size(value) else -1


def _unwrap(value: Any) -> Any:  # noqa: ANN401 - MATLAB values
    """The one element of a MATLAB object array (a function handle's parts), else the value."""
    if isinstance(value, np.ndarray) and value.dtype == object and value.size == 1:
        return value.flat[0]
    return value


def _dependency(path: Path, solid: Any, names: list[str]) -> tuple[str, Function] | None:  # noqa: ANN401
    """The (driving solid, function) of a solid's ``kinematic_dependancy``, None without one."""
    dependency: Any = getattr(solid, 'kinematic_dependancy', ())
    if not np.size(dependency) or not int(getattr(dependency, 'active', 0) or 0):
        return None
    where = f'OsteoArticularModel({solid.name}).kinematic_dependancy'
    try:
        handle = _unwrap(_unwrap(dependency.q).function_handle)
        text = str(_unwrap(handle.function)).split('@', 1)[1]
    except (AttributeError, IndexError) as err:
        msg = f'{path}: {where}: no readable function handle'
        raise ModelError(msg) from err
    found = DEPENDENCY.fullmatch('@' + text.replace(' ', ''))
    if found is None:
        msg = f'{path}: {where}: @{text} is not linear in one coordinate; not supported'
        raise ModelError(msg)
    scale_text = found['scale'].replace('*', '')
    scale = -1.0 if scale_text == '-' else 1.0 if scale_text in ('', '+') else float(scale_text)
    driver = int(found['q']) - 1
    if not 0 <= driver < len(names):
        msg = f'{path}: {where}: q{found["q"]} is not a solid of the model'
        raise ModelError(msg)
    return names[driver], Linear(scale, float(found['offset'] or 0.0))


def _point(path: Path, solids: Any, solid: int, number: int, where: str) -> tuple[str, FloatArray]:  # noqa: ANN401
    """Solid name and location (3,) in its frame of its ``anat_position`` row ``number``."""
    if not 0 <= solid < len(solids):
        msg = f'{path}: {where}: solid {solid + 1} is not in the model'
        raise ModelError(msg)
    points = np.atleast_2d(np.asarray(_field(path, solids[solid], 'anat_position', where)))
    if not 0 <= number < len(points):
        msg = f'{path}: {where}: point {number + 1} is not on solid {solids[solid].name}'
        raise ModelError(msg)
    centre = _vector(solids[solid].c, f'{solids[solid].name}.c', path)
    return str(solids[solid].name), centre + _vector(points[number][1], where, path)


def load_mat(path: Path | str, variable: str, what: str = 'CusToM file') -> Any:  # noqa: ANN401
    """Variable ``variable`` of a MATLAB .mat file CusToM wrote (structs as attributes).

    Raises:
        ModelError: no such file, not a .mat file, or no such variable; naming
            the file (and ``what`` it should have been).

    """
    path = Path(path)
    try:
        content = scipy.io.loadmat(path, squeeze_me=True, struct_as_record=False)
    except FileNotFoundError as err:
        msg = f'{path}: no such file'
        raise ModelError(msg) from err
    except (ValueError, TypeError, OSError, NotImplementedError, MatReadError) as err:
        msg = f'{path}: not a MATLAB .mat file CusToM wrote: {err}'
        raise ModelError(msg) from err
    if variable not in content:
        msg = f'{path}: not a {what}: no variable {variable}'
        raise ModelError(msg)
    return content[variable]


def _solid(
    path: Path,
    solid: Any,  # noqa: ANN401 - a MATLAB struct
    names: list[str],
) -> tuple[Body, Joint, tuple[str, Function] | None]:
    """A solid's body, the joint that carries it, and its coordinate's dependency if any."""
    name = str(solid.name)
    where = f'OsteoArticularModel({name})'
    mass = float(solid.m) if np.size(solid.m) else 0.0
    inertia = np.asarray(solid.I, dtype=np.float64) if np.size(solid.I) else np.zeros((3, 3))
    centre = _vector(solid.c, f'{where}.c', path) if np.size(solid.c) else np.zeros(3)
    mother = _index(solid.mother)
    parent = names[mother] if mother >= 0 else GROUND
    axes: list[TransformAxis] = []
    coordinates: tuple[Coordinate, ...] = ()
    dependency = None
    kind = int(solid.joint) if np.size(solid.joint) else 0
    if kind in (REVOLUTE, PRISMATIC):
        dependency = _dependency(path, solid, names)
        if dependency is None:
            driver, function = name, IDENTITY
            low = float(solid.limit_inf) if np.size(solid.limit_inf) else -np.inf
            high = float(solid.limit_sup) if np.size(solid.limit_sup) else np.inf
            coordinates = (Coordinate(name, 0.0, (low, high), locked=False, clamped=False),)
        else:
            driver, function = dependency
        axes.append(
            TransformAxis(
                ROTATION if kind == REVOLUTE else TRANSLATION,
                _vector(solid.a, f'{where}.a', path),
                driver,
                function,
            )
        )
    elif kind:
        msg = f'{path}: {where}.joint is {kind}: neither revolute (1) nor prismatic (2)'
        raise ModelError(msg)
    if np.size(getattr(solid, 'u', ())) and np.size(getattr(solid, 'theta', ())):
        fixed = _vector(solid.u, f'{where}.u', path)
        axes.append(TransformAxis(ROTATION, fixed, None, Constant(float(solid.theta))))
    translation = _vector(solid.b, f'{where}.b', path) if np.size(solid.b) else np.zeros(3)
    joint = Joint(
        name=name,
        kind='CustomJoint',
        parent=OffsetFrame(f'{name}_in_{parent}', parent, translation, np.eye(3)),
        child=OffsetFrame(f'{name}_joint', name, np.zeros(3), np.eye(3)),
        coordinates=coordinates,
        axes=tuple(axes),
    )
    return Body(name, mass, centre, inertia.reshape(3, 3)), joint, dependency


def _muscle(path: Path, solids: Any, muscle: Any, where: str) -> Muscle:  # noqa: ANN401
    label = str(_field(path, muscle, 'name', where))
    points = tuple(
        PathPoint(*_point(path, solids, _index(s), _index(n), f'{where} ({label})'))
        for s, n in zip(
            np.atleast_1d(_field(path, muscle, 'num_solid', where)),
            np.atleast_1d(_field(path, muscle, 'num_markers', where)),
            strict=True,
        )
    )
    return Muscle(
        name=label,
        points=points,
        max_isometric_force=float(_field(path, muscle, 'f0', where)),
        optimal_fiber_length=float(_field(path, muscle, 'l0', where)),
        tendon_slack_length=float(_field(path, muscle, 'ls', where)),
        pennation_angle=float(np.deg2rad(float(_field(path, muscle, 'alpha0', where)))),
    )


def _marker(path: Path, solids: Any, marker: Any, where: str) -> Marker:  # noqa: ANN401
    label = str(_field(path, marker, 'name', where))
    body, location = _point(
        path,
        solids,
        _index(_field(path, marker, 'num_solid', where)),
        _index(_field(path, marker, 'num_markers', where)),
        f'{where} ({label})',
    )
    return Marker(label, body, location)


def read_custom_model(path: Path | str) -> CustomModel:
    """Read CusToM's BiomechanicalModel.mat (see the module docstring).

    Raises:
        ModelError: not a .mat file, or not a CusToM model; the message names
            the file and the missing or malformed field.

    """
    path = Path(path)
    model = load_mat(path, 'BiomechanicalModel', 'CusToM model')
    solids = np.atleast_1d(_field(path, model, 'OsteoArticularModel', 'BiomechanicalModel'))
    for k, solid in enumerate(solids):
        for name in SOLID_FIELDS:
            _field(path, solid, name, f'OsteoArticularModel({k + 1})')
    names = [str(s.name) for s in solids]
    bodies: dict[str, Body] = {}
    joints: list[Joint] = []
    dependent: dict[str, tuple[str, Function]] = {}
    for solid in solids:
        body, joint, dependency = _solid(path, solid, names)
        bodies[body.name] = body
        joints.append(joint)
        if dependency is not None:
            dependent[body.name] = dependency
    markers = [
        _marker(path, solids, marker, f'Markers({k + 1})')
        for k, marker in enumerate(
            np.atleast_1d(_field(path, model, 'Markers', 'BiomechanicalModel'))
        )
    ]
    muscles = [
        _muscle(path, solids, muscle, f'Muscles({k + 1})')
        for k, muscle in enumerate(
            np.atleast_1d(_field(path, model, 'Muscles', 'BiomechanicalModel'))
        )
    ]
    osim = OsimModel(
        source=path,
        name=f'CusToM {path.name}',
        gravity=GRAVITY,
        bodies=bodies,
        joints=tuple(joints),
        markers=tuple(markers),
    )
    return CustomModel(osim=osim, muscles=tuple(muscles), solids=tuple(names), dependent=dependent)


def from_custom_rows(model: CustomModel, joints: FloatArray, free: FloatArray) -> FloatArray:
    """(F, n) the model's coordinates from CusToM's result rows.

    Args:
        model: the model.
        joints: (J, F) CusToM's ``JointCoordinates``: row i the coordinate of solid i.
        free: (6, F) its ``FreeJointCoordinates`` (:data:`FREE_JOINT` order).

    """
    coordinates = model.osim.coordinates
    q = np.empty((np.shape(joints)[1], len(coordinates)))
    rows = {name: k for k, name in enumerate(model.solids[: len(joints)])}
    free_rows = {name: k for k, name in enumerate(FREE_JOINT)}
    for j, coordinate in enumerate(coordinates):
        if coordinate.name in free_rows:
            q[:, j] = free[free_rows[coordinate.name]]
        else:
            q[:, j] = joints[rows[coordinate.name]]
    return q


def to_custom_rows(model: CustomModel, q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """CusToM's (J, F) joint rows and (6, F) free-joint rows of coordinates q (F, n).

    The inverse of :func:`from_custom_rows`: J is the number of solids before
    the free joint's (44); a dependent solid's row is its function of its
    driver; the pelvis' row is zero, its rotation the free joint's last.
    """
    q = np.atleast_2d(q)
    index = {c.name: j for j, c in enumerate(model.osim.coordinates)}
    count = model.solids.index('root0') if 'root0' in model.solids else len(model.solids)
    joints = np.zeros((count, q.shape[0]))
    for i, name in enumerate(model.solids[:count]):
        if name in FREE_JOINT:
            continue
        if name in model.dependent:
            driver, function = model.dependent[name]
            joints[i] = function(q[:, index[driver]])
        elif name in index:
            joints[i] = q[:, index[name]]
    free = np.stack([q[:, index[name]] for name in FREE_JOINT])
    return joints, free
