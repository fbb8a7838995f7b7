"""CusToM's pelvis and lower-limb model, generated for a subject's height and mass.

From the tables of ``shared/data/custom`` (leg_osteoarticular.csv,
leg_joint_nodes.csv, leg_markers.csv), themselves written from CusToM's model
files: points are for a 1.80 m reference subject, in each segment's frame
(origin at its centre of mass), right side; a subject's are scaled by
height / 1.80, and the left side is the mirror image (z negated; the x and y
rotation axes change sign). Segment masses are fractions of body mass;
inertias come from Dumas' radii of gyration (% of segment length; an ``i``
marks a negative product of inertia). The result is an
:class:`~kinestream.core.model.osim.OsimModel`, so it builds with
:func:`~kinestream.core.model.multibody.build_multibody` like an OpenSim model.

Per leg: hip (flexion z, adduction x, rotation y), knee (z), ankle (flexion z,
subtalar x, then a fixed quarter turn about z, as CusToM composes them); a free pelvis.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kinestream.core.errors import ModelError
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

if TYPE_CHECKING:
    import numpy.typing as npt

    FloatArray = npt.NDArray[np.float64]

REFERENCE_HEIGHT = 1.80  # m
#: each leg coordinate here, by the CusToM solid that carries it in CusToM's own models
SOLID_COORDINATES = {
    f'{side}{solid}': f'{coordinate}_{side.lower()}'
    for side in 'RL'
    for solid, coordinate in (
        ('Hip_J1', 'hip_flexion'),
        ('Hip_J2', 'hip_adduction'),
        ('Thigh', 'hip_rotation'),
        ('Shank', 'knee_angle'),
        ('Ankle_J1', 'ankle_angle'),
        ('Foot', 'subtalar_angle'),
    )
}
GRAVITY = np.array([0.0, 0.0, -9.81])  # CusToM's ground has z up
MIRROR = np.array([1.0, 1.0, -1.0])
X, Y, Z = np.eye(3)
#: segment lengths for the radii of gyration: pairs of nodes of each segment
LENGTHS = {
    'PelvisSacrum': ('Pelvis_SacrumJointNode', 'Pelvis_HipJointsCenterNode'),
    'Thigh': ('Thigh_HipJointNode', 'Thigh_KneeJointNode'),
    'Shank': ('Shank_KneeJointNode', 'Shank_AnkleJointNode'),
    'Foot': ('Foot_HeelNode', 'Foot_ToetipNode'),
}


def read_rows(path: Path) -> list[dict[str, str]]:
    """The rows of a CSV table as dicts by column name; a missing file is named."""
    try:
        with path.open(newline='', encoding='utf-8') as stream:
            return list(csv.DictReader(stream))
    except FileNotFoundError as err:
        msg = f'{path}: no such file'
        raise ModelError(msg) from err


def _gyration(text: str, where: str) -> tuple[FloatArray, FloatArray]:
    """Radii (xx, yy, zz) and signed product radii (xy, xz, yz), fractions of the length."""
    values = []
    for token in text.split():
        sign = -1.0 if token.endswith('i') else 1.0
        try:
            values.append((float(token.rstrip('i')) / 100.0, sign))
        except ValueError as err:
            msg = f'{where}: gyration coefficient {token!r} is not a number'
            raise ModelError(msg) from err
    if len(values) != 6:  # noqa: PLR2004
        msg = f'{where}: expected 6 gyration coefficients, got {len(values)}'
        raise ModelError(msg)
    radii = np.array([v for v, _ in values[:3]])
    products = np.array([s * v * v for v, s in values[3:]])
    return radii, products


def _inertia(mass: float, length: float, radii: FloatArray, products: FloatArray) -> FloatArray:
    moments = mass * (radii * length) ** 2
    xy, xz, yz = mass * products * length**2
    return np.array([[moments[0], xy, xz], [xy, moments[1], yz], [xz, yz, moments[2]]])


def _axis(
    kind: str, axis: FloatArray, coordinate: str | None, amount: float = 0.0
) -> TransformAxis:
    function = Linear(1.0) if coordinate else Constant(amount)
    return TransformAxis(kind, axis, coordinate, function)


def _rotary(
    name: str,
    parent: OffsetFrame,
    child: OffsetFrame,
    rotations: list[tuple[FloatArray, str | float, tuple[float, float] | None]],
) -> Joint:
    """A joint of up to three rotations and no translation.

    Each rotation is (axis, coordinate, its range) or (axis, fixed angle, None), in order.
    """
    axes = [
        _axis(ROTATION, axis, None, float(driver))
        if limit is None
        else _axis(ROTATION, axis, str(driver))
        for axis, driver, limit in rotations
    ]
    axes += [_axis(ROTATION, a, None) for a in (X, Y, Z)[: 3 - len(axes)]]
    axes += [_axis(TRANSLATION, a, None) for a in (X, Y, Z)]
    coordinates = tuple(
        Coordinate(str(driver), 0.0, limit, locked=False, clamped=False)
        for _, driver, limit in rotations
        if limit is not None
    )
    return Joint(
        name=name,
        kind='CustomJoint',
        parent=parent,
        child=child,
        coordinates=coordinates,
        axes=tuple(axes),
    )


def _frame(name: str, body: str, translation: FloatArray) -> OffsetFrame:
    return OffsetFrame(name=name, body=body, translation=translation, rotation=np.eye(3))


def calibration_axes(folder: Path | str) -> dict[str, npt.NDArray[np.bool_]]:
    """The local axes each marker of leg_markers.csv may move along in calibration, (3,) each."""
    axes = {}
    for row in read_rows(Path(folder) / 'leg_markers.csv'):
        text = row['calibrated'].strip().lower()
        inside = text[text.find('(') + 1 : text.find(')')] if '(' in text else ''
        axes[row['c3d_label']] = (
            np.array([a in inside for a in 'xyz'])
            if text.startswith('yes')
            else np.zeros(3, dtype=bool)
        )
    return axes


SEGMENTS = ('PelvisSacrum', 'RThigh', 'LThigh', 'RShank', 'LShank', 'RFoot', 'LFoot')


def _bodies(
    folder: Path,
    solids: dict[str, dict[str, str]],
    nodes: dict[str, FloatArray],
    mass: float,
    scale: dict[str, float],
) -> dict[str, Body]:
    """The pelvis and the segments of both legs, with masses and mirrored inertias."""
    bodies: dict[str, Body] = {}
    for segment, solid in (
        ('PelvisSacrum', 'PelvisSacrum'),
        ('Thigh', 'RThigh'),
        ('Shank', 'RShank'),
        ('Foot', 'RFoot'),
    ):
        row = solids[solid]
        first, second = LENGTHS[segment]
        length = float(np.linalg.norm(nodes[first] - nodes[second]))
        radii, products = _gyration(
            row['dumas_gyration_coeffs_percent'], f'{folder / "leg_osteoarticular.csv"}: {solid}'
        )
        segment_mass = float(row['mass_fraction_of_body_mass']) * mass
        if segment == 'PelvisSacrum':
            inertia = _inertia(segment_mass, length * scale[segment], radii, products)
            bodies['PelvisSacrum'] = Body('PelvisSacrum', segment_mass, np.zeros(3), inertia)
            continue
        for side, sign in (('R', np.ones(3)), ('L', MIRROR)):
            inertia = _inertia(segment_mass, length * scale[f'{side}{segment}'], radii, products)
            # a mirrored inertia tensor: M I M
            bodies[f'{side}{segment}'] = Body(
                f'{side}{segment}', segment_mass, np.zeros(3), inertia * np.outer(sign, sign)
            )
    return bodies


def _markers(
    folder: Path, bodies: dict[str, Body], k: float, scale: dict[str, float]
) -> list[Marker]:
    """The markers of leg_markers.csv on their segments, scaled."""
    markers = []
    for row in read_rows(folder / 'leg_markers.csv'):
        segment, side = row['segment'], row['side']
        body = segment if segment == 'PelvisSacrum' else f'{side}{segment}'
        if body not in bodies:
            where = folder / 'leg_markers.csv'
            msg = f'{where}: marker {row["c3d_label"]} on unknown segment {segment!r}'
            raise ModelError(msg)
        location = k * np.array([float(row[a]) for a in 'xyz'])
        markers.append(Marker(row['c3d_label'], body, location * scale[body]))
    return markers


def custom_leg_model(
    folder: Path | str, *, height: float, mass: float, scales: dict[str, float] | None = None
) -> OsimModel:
    """CusToM's pelvis and both legs for a subject of ``height`` m and ``mass`` kg.

    ``scales`` multiplies the geometry of single segments (joint centres and
    markers on them, and the length of their inertia), by name in ``SEGMENTS``:
    the length factors of CusToM's calibration (1 when absent).

    Raises:
        ModelError: a table is missing or malformed; the message names it.

    """
    folder = Path(folder)
    if not (height > 0 and mass > 0):
        msg = f'height {height} m and mass {mass} kg: both must be positive'
        raise ModelError(msg)
    k = height / REFERENCE_HEIGHT
    scale = dict.fromkeys(SEGMENTS, 1.0) | (scales or {})

    def on(segment: str, point: FloatArray) -> FloatArray:
        return point * scale[segment]

    solids = {r['solid']: r for r in read_rows(folder / 'leg_osteoarticular.csv')}
    nodes = {
        r['node']: k * np.array([float(r[a]) for a in 'xyz'])
        for r in read_rows(folder / 'leg_joint_nodes.csv')
    }
    for name in ('PelvisSacrum', 'RThigh', 'RShank', 'RFoot', 'RHip_J1', 'RHip_J2', 'RAnkle_J1'):
        if name not in solids:
            msg = f'{folder / "leg_osteoarticular.csv"}: no solid {name}'
            raise ModelError(msg)

    def limits(solid: str) -> tuple[float, float]:
        row = solids[solid]
        return float(row['limit_inf_rad']), float(row['limit_sup_rad'])

    bodies = _bodies(folder, solids, nodes, mass, scale)

    pelvis_coordinates = tuple(
        Coordinate(
            name,
            0.0,
            (-np.inf, np.inf) if name.startswith('pelvis_t') else (-np.pi, np.pi),
            locked=False,
            clamped=False,
        )
        for name in ('pelvis_tx', 'pelvis_ty', 'pelvis_tz', 'pelvis_rz', 'pelvis_rx', 'pelvis_ry')
    )
    joints = [
        Joint(
            name='ground_pelvis',
            kind='CustomJoint',
            parent=_frame('ground_offset', GROUND, np.zeros(3)),
            child=_frame('pelvis_offset', 'PelvisSacrum', np.zeros(3)),
            coordinates=pelvis_coordinates,
            axes=(
                _axis(ROTATION, Z, 'pelvis_rz'),
                _axis(ROTATION, X, 'pelvis_rx'),
                _axis(ROTATION, Y, 'pelvis_ry'),
                _axis(TRANSLATION, X, 'pelvis_tx'),
                _axis(TRANSLATION, Y, 'pelvis_ty'),
                _axis(TRANSLATION, Z, 'pelvis_tz'),
            ),
        )
    ]
    for side, mirror in (('R', np.ones(3)), ('L', MIRROR)):
        s = side.lower()
        # axial vectors under the mirror diag(1, 1, -1): x and y change sign, z stays
        ax, ay, az = -X if side == 'L' else X, -Y if side == 'L' else Y, Z
        thigh, shank, foot = f'{side}Thigh', f'{side}Shank', f'{side}Foot'

        def frame(name: str, body: str, node: str, mirror: FloatArray = mirror) -> OffsetFrame:
            return _frame(name, body, on(body, nodes[node] * mirror))

        joints += [
            _rotary(
                f'hip_{s}',
                frame(f'pelvis_hip_{s}', 'PelvisSacrum', 'Pelvis_HipJointRightNode'),
                frame(f'thigh_hip_{s}', thigh, 'Thigh_HipJointNode'),
                [
                    (az, f'hip_flexion_{s}', limits('RHip_J1')),
                    (ax, f'hip_adduction_{s}', limits('RHip_J2')),
                    (ay, f'hip_rotation_{s}', limits('RThigh')),
                ],
            ),
            _rotary(
                f'knee_{s}',
                frame(f'thigh_knee_{s}', thigh, 'Thigh_KneeJointNode'),
                frame(f'shank_knee_{s}', shank, 'Shank_KneeJointNode'),
                [(az, f'knee_angle_{s}', limits('RShank'))],
            ),
            _rotary(
                f'ankle_{s}',
                frame(f'shank_ankle_{s}', shank, 'Shank_AnkleJointNode'),
                frame(f'foot_ankle_{s}', foot, 'Foot_AnkleJointNode'),
                # ankle flexion, subtalar, then CusToM's fixed quarter turn about z: CusToM
                # turns a solid after its joint's rotation (its model files, checked on its
                # BiomechanicalModel.mat to 1e-15 m), so subtalar is about the ankle frame's x
                [
                    (az, f'ankle_angle_{s}', limits('RAnkle_J1')),
                    (ax, f'subtalar_angle_{s}', limits('RFoot')),
                    (Z, np.pi / 2, None),
                ],
            ),
        ]
    markers = _markers(folder, bodies, k, scale)
    return OsimModel(
        source=folder / 'leg_osteoarticular.csv',
        name=f'CusToM legs {height:g} m {mass:g} kg',
        gravity=GRAVITY,
        bodies=bodies,
        joints=tuple(joints),
        markers=tuple(markers),
    )
