"""OpenSim ExternalLoads: a data table's forces on the bodies of a model, as OpenSim applies them.

An ExternalLoads file lists ExternalForces. Each names the body it acts on
(``applied_to_body``), the frame its force and torque are expressed in
(``force_expressed_in_body``, ground by default), the frame its point is
expressed in (``point_expressed_in_body``), and the identifiers of its force,
point and torque: each stands for the three columns of the data file whose
labels start with it, in file order (OpenSim's ``Storage::getDataForIdentifier``;
exactly three must match). The data file is the ExternalLoads' ``datafile``,
which overrides each force's ``data_source_name``, as in OpenSim; a file
without one needs its data table given.

At an instant (``ExternalForce::computeForce``) the force and the torque are
re-expressed from their frame in ground, the point from its frame; without a
point identifier the force acts at the origin of the applied body. Samples are
interpolated in time by a natural cubic spline through them (OpenSim's
GCVSpline of degree 3 with no smoothing; piecewise linear for two or three
samples), or linearly, which a stream can do as soon as the sample after an
instant has come. Outside the samples' time span there is no load.

Unlike OpenSim, which warns and assumes ground, a frame or body the model does
not have is refused by name.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np
import pinocchio as pin
from scipy.interpolate import CubicSpline

from kinestream.core.capture.opensim_files import read_table
from kinestream.core.capture.records import ForcePlate, ForcePlates, windowed_sampling
from kinestream.core.errors import ModelError
from kinestream.core.gait.dynamics import BodyLoad
from kinestream.core.model.osim import GROUND, parse_xml

if TYPE_CHECKING:
    import xml.etree.ElementTree as ET
    from collections.abc import Sequence

    import numpy.typing as npt

    from kinestream.core.capture.opensim_files import Table
    from kinestream.core.model.multibody import Multibody

    FloatArray = npt.NDArray[np.float64]
    BoolArray = npt.NDArray[np.bool_]

Interpolation = Literal['spline', 'linear']
INTERPOLATIONS: tuple[Interpolation, ...] = ('spline', 'linear')
SPLINE_SAMPLES = 4  # fewer samples: OpenSim's ExternalForce interpolates linearly
UNASSIGNED = 'Unassigned'  # OpenSim's data_source_name before a data source is set


@dataclass(frozen=True, slots=True)
class ExternalForce:
    """One ExternalForce of an ExternalLoads file.

    Attributes:
        name: its name.
        body: the body it is applied to.
        force_frame: the frame its force and torque are expressed in.
        point_frame: the frame its point is expressed in.
        force: the force identifier ('' for none: a pure torque).
        point: the point identifier ('' for none: the body's origin).
        torque: the torque identifier ('' for none).
        data_source: its ``data_source_name`` ('' when the file gives none).

    """

    name: str
    body: str
    force_frame: str
    point_frame: str
    force: str
    point: str
    torque: str
    data_source: str = ''


@dataclass(frozen=True, slots=True)
class ExternalLoads:
    """The forces of an ExternalLoads file and its data file (None when it names none)."""

    source: Path
    forces: tuple[ExternalForce, ...]
    datafile: Path | None

    def check(self, multibody: Multibody) -> None:
        """Refuse a body or frame the model does not have, naming the force.

        Raises:
            ModelError: an applied-to body, force or point frame the model lacks.

        """
        known = multibody.body_frames
        for force in self.forces:
            frames = [
                ('applied_to_body', force.body),
                ('force_expressed_in_body', force.force_frame),
            ]
            if force.point:  # without a point, OpenSim ignores its frame
                frames.append(('point_expressed_in_body', force.point_frame))
            for tag, frame in frames:
                if frame not in known:
                    msg = (
                        f'{self.source}: ExternalForce "{force.name}": {tag} {frame!r} is not '
                        f'a body of the model ({", ".join(known)})'
                    )
                    raise ModelError(msg)


@dataclass(frozen=True, slots=True)
class LoadSamples:
    """The data of one ExternalForce over S samples, in the frames it names.

    Attributes:
        external: the ExternalForce.
        times: (S,) sample times, s, increasing.
        force: (S, 3) force, N (zero when the force names none).
        point: (S, 3) point of application, m; None when it names none.
        torque: (S, 3) torque, N m (zero when it names none).

    """

    external: ExternalForce
    times: FloatArray
    force: FloatArray
    point: FloatArray | None
    torque: FloatArray


def _text(element: ET.Element, tag: str) -> str:
    found = element.find(tag)
    return '' if found is None or found.text is None else found.text.strip()


def read_external_loads(path: Path | str) -> ExternalLoads:
    """Read an ExternalLoads XML file (old and new formats); disabled forces are left out.

    Raises:
        ModelError: missing or malformed file, a force without a body, without
            a force or torque identifier, or with a point but no force.

    """
    path = Path(path)
    loads = parse_xml(path).find('ExternalLoads')
    if loads is None:
        msg = f'{path}: no <ExternalLoads>'
        raise ModelError(msg)
    forces = []
    for element in loads.findall('objects/ExternalForce'):
        name = element.get('name', '')
        # switched off: isDisabled (OpenSim 3), appliesForce false (OpenSim 4)
        if (
            _text(element, 'isDisabled').lower() == 'true'
            or _text(element, 'appliesForce').lower() == 'false'
        ):
            continue
        external = ExternalForce(
            name=name,
            body=_text(element, 'applied_to_body'),
            force_frame=_text(element, 'force_expressed_in_body') or GROUND,
            point_frame=_text(element, 'point_expressed_in_body') or GROUND,
            force=_text(element, 'force_identifier'),
            point=_text(element, 'point_identifier'),
            torque=_text(element, 'torque_identifier'),
            data_source=_text(element, 'data_source_name'),
        )
        problem = (
            'no applied_to_body'
            if not external.body
            else 'no force_identifier nor torque_identifier'
            if not (external.force or external.torque)
            else 'a point_identifier but no force_identifier'
            if external.point and not external.force
            else ''
        )
        if problem:
            msg = f'{path}: ExternalForce "{name}": {problem}'
            raise ModelError(msg)
        forces.append(external)
    datafile = _text(loads, 'datafile')
    return ExternalLoads(
        source=path, forces=tuple(forces), datafile=path.parent / datafile if datafile else None
    )


def identifier_columns(
    table: Table, identifier: str, *, loads: ExternalLoads, force: ExternalForce
) -> FloatArray:
    """(N, 3) the three columns of ``table`` whose labels start with ``identifier``, in file order.

    Raises:
        ModelError: not exactly three such columns; the message names both files.

    """
    found = [c for c in table.columns[1:] if c.startswith(identifier)]
    if len(found) != 3:  # noqa: PLR2004 - a vector
        msg = (
            f'{loads.source}: ExternalForce "{force.name}": identifier {identifier!r} matches '
            f'{len(found)} columns of {table.source} ({", ".join(found) or "none"}); expected 3'
        )
        raise ModelError(msg)
    return np.stack([table.column(c) for c in found], axis=1)


def load_samples(loads: ExternalLoads, table: Table | None = None) -> list[LoadSamples]:
    """The samples of every force of ``loads``, from ``table`` or the file's own datafile.

    Raises:
        ModelError: no data (no datafile and no table: the message names each
            force's data_source_name), or an identifier that does not match
            three columns.

    """
    if table is None:
        if loads.datafile is None:
            sources = sorted({f.data_source or UNASSIGNED for f in loads.forces})
            msg = (
                f'{loads.source}: no <datafile>, and no data table given '
                f'(data_source_name {", ".join(sources)} is not loaded by name)'
            )
            raise ModelError(msg)
        table = read_table(loads.datafile)
    zeros = np.zeros((len(table.times), 3))
    return [
        LoadSamples(
            external=f,
            times=table.times,
            force=identifier_columns(table, f.force, loads=loads, force=f) if f.force else zeros,
            point=identifier_columns(table, f.point, loads=loads, force=f) if f.point else None,
            torque=identifier_columns(table, f.torque, loads=loads, force=f) if f.torque else zeros,
        )
        for f in loads.forces
    ]


def interpolate(
    sample_times: FloatArray, values: FloatArray, times: FloatArray, method: Interpolation
) -> tuple[FloatArray, BoolArray]:
    """(F, K) ``values`` (S, K) at ``times`` (F,), and (F,) which times the samples cover.

    ``spline``: the natural cubic spline through the samples (piecewise linear
    below four samples); ``linear``: between the two samples around each time.
    Uncovered times get zeros.
    """
    covered = np.asarray(
        (times >= sample_times[0]) & (times <= sample_times[-1])
        if sample_times.size
        else np.zeros(times.shape, dtype=bool)
    )
    out = np.zeros((len(times), values.shape[1]))
    if not covered.any():
        return out, covered
    if method == 'spline' and len(sample_times) >= SPLINE_SAMPLES:
        out[covered] = CubicSpline(sample_times, values, axis=0, bc_type='natural')(times[covered])
    else:
        for k in range(values.shape[1]):
            out[covered, k] = np.interp(times[covered], sample_times, values[:, k])
    return out, covered


def _placements(
    multibody: Multibody, q: FloatArray, frames: Sequence[str]
) -> dict[str, tuple[FloatArray, FloatArray]]:
    """Each frame's (F, 3, 3) rotation and (F, 3) origin in ground at coordinates q (F, n)."""
    model = multibody.model
    data = model.createData()
    q_pin, _, _ = multibody.terms(q)
    rotations = {f: np.empty((len(q_pin), 3, 3)) for f in frames}
    origins = {f: np.empty((len(q_pin), 3)) for f in frames}
    for i, configuration in enumerate(q_pin):
        pin.framesForwardKinematics(model, data, configuration)
        for frame in frames:
            # oMf: the body frame in ground
            oMf = data.oMf[multibody.body_frames[frame]]
            rotations[frame][i] = oMf.rotation
            origins[frame][i] = oMf.translation
    return {f: (rotations[f], origins[f]) for f in frames}


def applied_loads(
    samples: Sequence[LoadSamples],
    times: FloatArray,
    *,
    multibody: Multibody | None = None,
    q: FloatArray | None = None,
    interpolation: Interpolation = 'spline',
) -> tuple[list[BodyLoad], BoolArray]:
    """The loads of ``samples`` at ``times`` (F,) s, in ground.

    ``multibody`` and the coordinates ``q`` (F, n) place the frames that are
    not ground, and the bodies of forces without a point.

    Returns the loads and (F,) which times every force's samples cover (no
    load is applied at the others).

    Raises:
        ModelError: a force needs the model's kinematics and none are given.

    """
    frames = sorted(
        {s.external.force_frame for s in samples}
        | {s.external.point_frame for s in samples if s.point is not None}
        | {s.external.body for s in samples if s.point is None}
    )
    moving = [f for f in frames if f != GROUND]
    if moving and (multibody is None or q is None):
        names = ', '.join(s.external.name for s in samples)
        msg = (
            f'external forces {names}: expressed in or applied at {", ".join(moving)}, '
            'which the model coordinates place; none given'
        )
        raise ModelError(msg)
    placements = (
        _placements(multibody, q, moving)
        if multibody is not None and q is not None and moving
        else {}
    )
    identity = (np.broadcast_to(np.eye(3), (len(times), 3, 3)), np.zeros((len(times), 3)))
    placements[GROUND] = identity
    loads = []
    covered = np.ones(len(times), dtype=bool)
    for sample in samples:
        external = sample.external
        # force, torque and point (when given) through one spline: (F, 6) or (F, 9)
        columns = [sample.force, sample.torque, *([] if sample.point is None else [sample.point])]
        values, inside = interpolate(sample.times, np.hstack(columns), times, interpolation)
        force, torque, local = values[:, :3], values[:, 3:6], values[:, 6:]
        rotation, _ = placements[external.force_frame]
        if sample.point is None:
            point = placements[external.body][1].copy()
        else:
            point_rotation, point_origin = placements[external.point_frame]
            point = np.einsum('fij,fj->fi', point_rotation, local) + point_origin
        loads.append(
            BodyLoad(
                body=external.body,
                force=np.einsum('fij,fj->fi', rotation, force),
                point=point,
                torque=np.einsum('fij,fj->fi', rotation, torque),
            )
        )
        covered &= inside
    return loads, covered


def body_loads(
    loads: ExternalLoads,
    multibody: Multibody,
    q: FloatArray,
    times: FloatArray,
    *,
    table: Table | None = None,
    interpolation: Interpolation = 'spline',
) -> list[BodyLoad]:
    """The loads of an ExternalLoads file at ``times`` (F,) s, coordinates q (F, n), in ground.

    The data come from ``table`` or the file's own datafile (see
    :func:`load_samples`); outside their time span there is no load.

    Raises:
        ModelError: no data, a missing column, or a body the model lacks.

    """
    loads.check(multibody)
    return applied_loads(
        load_samples(loads, table), times, multibody=multibody, q=q, interpolation=interpolation
    )[0]


def column_group(force: ExternalForce) -> str | None:
    """The plate a GRF table's column group makes of this force's columns, if it is one group.

    A table streamed without its ExternalLoads file has a plate per
    ``<prefix>force_v*``, ``<prefix>force_p*``, ``<prefix>torque_*`` group,
    named ``<prefix>`` without its trailing ``_`` (``ground`` for an empty one,
    :func:`~kinestream.core.capture.opensim_files.grf_force_plates`): it carries this
    force exactly when all three identifiers are that group's. None otherwise
    (foot_floor_loads.xml's right foot takes another group's torque).
    """
    prefix = force.force.removesuffix('force_v')
    if not force.force.endswith('force_v') or force.force_frame != GROUND:
        return None
    if force.point not in ('', f'{prefix}force_p') or force.point_frame != GROUND:
        return None
    if force.torque not in ('', f'{prefix}torque_'):
        return None
    return prefix.rstrip('_') or 'ground'


def external_force_plates(
    samples: Sequence[LoadSamples], frame_times: FloatArray, *, source: Path | str
) -> ForcePlates:
    """The forces' samples as plates without geometry (type 0), one per force, for streaming.

    Each plate is named after its force and carries its force, point (as the
    centre of pressure; NaN when the force names none) and torque (as the free
    moment), in the frames the ExternalForce names, with the samples each
    point frame needs (:func:`~kinestream.core.capture.records.windowed_sampling`).
    ``moment`` is the moment about the ground origin, p x F + T, when the force
    has a point and both are expressed in ground, else NaN. ``source``: the
    ExternalLoads file, for the errors.

    Raises:
        ModelError: no force, or fewer than two samples; naming ``source``.

    """
    if not samples:
        msg = f'{source}: no ExternalForce to stream (none, or every one switched off)'
        raise ModelError(msg)
    try:
        sampling, kept = windowed_sampling(frame_times, samples[0].times)
    except ValueError as err:
        msg = f'{source}: its data: {err}'
        raise ModelError(msg) from err
    plates = []
    for sample in samples:
        external = sample.external
        force, torque = sample.force[kept], sample.torque[kept]
        point = np.full_like(force, np.nan) if sample.point is None else sample.point[kept]
        in_ground = external.force_frame == GROUND and external.point_frame == GROUND
        moment = np.cross(point, force) + torque if in_ground else np.full_like(force, np.nan)
        plates.append(
            ForcePlate(
                name=external.name,
                type=0,
                corners=np.zeros((0, 3)),
                force=force,
                moment=moment,
                center_of_pressure=point,
                free_moment=torque,
                cop_valid=np.asarray(np.isfinite(point).all(axis=1)),
            )
        )
    return ForcePlates(sampling=sampling, plates=tuple(plates))
