"""A capture through CusToM's own workflow, offline: its filters, derivatives and plate reading.

As CusToM (github.com/anmuller/CusToM) runs a trial, read in its MATLAB
source and checked against its results for SideStep_Processed (time is axis 0):

- the filter (``filt_data``): each column less its first sample, extended by
  its mirror images before and after, through a fourth-order Butterworth
  low-pass forward and backward (MATLAB's filtfilt, odd padding of 12
  samples), the middle kept and the first sample added back;
- markers filtered at ``General.FilterCutOff`` (10 Hz here);
- inverse kinematics frame by frame on the filtered markers, then every
  coordinate filtered at ``IK.FilterCutOff`` (8 Hz);
- velocities and accelerations by second-order central differences (one-sided
  at the ends), each filtered again at the IK cut-off; the free joint's are
  not filtered;
- the plates resampled to the frame rate (MATLAB's ``resample``: polyphase,
  Kaiser window 5), filtered at ``ExternalForces.FilterCutOff`` (5 Hz), as
  wrenches on the solids ``ExternalForces.Options`` names (plate 1, 2, ...),
  ground frame, moments about the ground origin. CusToM takes the
  transducers' moments as about the plates' surface centres (it ignores
  FORCE_PLATFORM:ORIGIN); :func:`custom_plate_loads` does the same when asked,
  to reproduce its numbers, and otherwise uses the moments about the surface
  centres.

Our inverse kinematics is our own (:class:`~kinestream.core.gait.kinematics.InverseKinematics`:
Levenberg-Marquardt within the joint limits, the first frame from several
starts); CusToM's fits the first frame with fmincon from zero and the next
with lsqnonlin, its limits soft.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.signal import butter, filtfilt, resample_poly

from kinestream.core.errors import ModelError
from kinestream.core.gait.dynamics import BodyLoad
from kinestream.core.gait.plates import reference_point
from kinestream.core.model.custom import SOLID_COORDINATES
from kinestream.core.model.custom_mat import FREE_JOINT, load_mat

if TYPE_CHECKING:
    from collections.abc import Sequence

    import numpy.typing as npt

    from kinestream.core.capture.records import Capture
    from kinestream.core.gait.kinematics import InverseKinematics
    from kinestream.core.model.custom_mat import CustomModel
    from kinestream.core.model.osim import OsimModel

    FloatArray = npt.NDArray[np.float64]

ORDER = 4  # CusToM's butter(4, ...)
PAD = 12  # MATLAB filtfilt's padding for it: 3 (order)
NO_CONTACT = 'NoContact'
RESAMPLE_WINDOW = ('kaiser', 5.0)  # MATLAB resample's default


@dataclass(frozen=True, slots=True)
class CustomSettings:
    """The settings of a CusToM run (AnalysisParameters.mat), Hz and m/s^2.

    Attributes:
        marker_cutoff: low-pass of the markers (None: not filtered).
        ik_cutoff: low-pass of the coordinates and their derivatives (None: none).
        force_cutoff: low-pass of the plates' wrenches (None: none).
        plates: plate name ("1", "2", ...) to the solid it pushes.
        exponent: the polynomial criterion's exponent of the muscle forces.

    """

    marker_cutoff: float | None
    ik_cutoff: float | None
    force_cutoff: float | None
    plates: dict[str, str]
    exponent: float


@dataclass(frozen=True, slots=True)
class CustomKinematics:
    """F frames of a capture through CusToM's kinematics.

    Attributes:
        times: (F,) s.
        markers: (F, M, 3) the filtered marker positions the IK fits, m.
        raw: (F, n) the coordinates of the frame-by-frame fit, rad or m.
        q, u, udot: (F, n) filtered coordinates and their derivatives.
        errors: (F, M) each marker's distance to the model at q, m.

    """

    times: FloatArray
    markers: FloatArray
    raw: FloatArray
    q: FloatArray
    u: FloatArray
    udot: FloatArray
    errors: FloatArray


def custom_lowpass(values: FloatArray, cutoff: float, rate: float) -> FloatArray:
    """CusToM's ``filt_data`` of (F, ...) samples at ``rate`` Hz (module docstring)."""
    values = np.asarray(values, dtype=np.float64)
    b, a = butter(ORDER, cutoff / (rate / 2.0))
    first = values[:1]
    shifted = values - first
    mirrored = shifted[::-1]
    extended = np.concatenate([mirrored, shifted, mirrored])
    filtered = filtfilt(b, a, extended, axis=0, padtype='odd', padlen=PAD)
    count = len(values)
    return np.asarray(filtered[count : 2 * count] + first)


def central_difference(values: FloatArray, step: float) -> FloatArray:
    """Second-order central differences of (F, ...) samples ``step`` s apart (one-sided at ends)."""
    return np.asarray(np.gradient(np.asarray(values, dtype=np.float64), step, axis=0, edge_order=2))


def _settings_field(path: Path, record: Any, name: str, where: str) -> Any:  # noqa: ANN401
    if name not in getattr(record, '_fieldnames', ()):
        msg = f'{path}: no field {where}.{name}'
        raise ModelError(msg)
    return getattr(record, name)


def read_custom_settings(path: Path | str) -> CustomSettings:
    """CusToM's AnalysisParameters.mat: the cut-offs, the plates' solids, the criterion.

    Raises:
        ModelError: not a .mat file or a field missing; the message names both.

    """
    path = Path(path)
    settings = load_mat(path, 'AnalysisParameters', 'CusToM analysis settings')

    def cutoff(group: str) -> float | None:
        record = _settings_field(path, settings, group, 'AnalysisParameters')
        where = f'AnalysisParameters.{group}'
        if not int(_settings_field(path, record, 'FilterActive', where)):
            return None
        return float(_settings_field(path, record, 'FilterCutOff', where))

    forces = _settings_field(path, settings, 'ExternalForces', 'AnalysisParameters')
    options = np.atleast_1d(
        _settings_field(path, forces, 'Options', 'AnalysisParameters.ExternalForces')
    )
    muscles = _settings_field(path, settings, 'Muscles', 'AnalysisParameters')
    exponent = _settings_field(path, muscles, 'CostfunctionOptions', 'AnalysisParameters.Muscles')
    return CustomSettings(
        marker_cutoff=cutoff('General'),
        ik_cutoff=cutoff('IK'),
        force_cutoff=cutoff('ExternalForces'),
        plates={
            str(k + 1): str(solid) for k, solid in enumerate(options) if str(solid) != NO_CONTACT
        },
        exponent=float(exponent),
    )


def custom_markers(capture: Capture, cutoff: float | None) -> FloatArray:
    """(F, M, 3) the capture's markers filtered as CusToM filters them, m.

    A marker missing in some frame is left out (NaN throughout), as CusToM
    drops it.
    """
    positions = capture.markers.positions
    complete = np.isfinite(positions).all(axis=(0, 2))
    out = np.full_like(positions, np.nan)
    if cutoff is None:
        out[:, complete] = positions[:, complete]
        return out
    out[:, complete] = custom_lowpass(positions[:, complete], cutoff, capture.point_rate)
    return out


def custom_derivatives(
    coordinates: Sequence[str], q: FloatArray, rate: float, cutoff: float | None
) -> tuple[FloatArray, FloatArray]:
    """(F, n) velocities and accelerations of (F, n) filtered coordinates at ``rate`` Hz.

    Central differences, each filtered at ``cutoff`` (none when None), but for
    the free joint's coordinates (:data:`~kinestream.core.model.custom_mat.FREE_JOINT`),
    as CusToM's inverse dynamics does.
    """
    step = 1.0 / rate
    u = central_difference(q, step)
    if cutoff is None:
        return u, central_difference(u, step)
    free = np.isin(coordinates, FREE_JOINT)
    u_joints = custom_lowpass(u, cutoff, rate)
    udot_joints = custom_lowpass(central_difference(u_joints, step), cutoff, rate)
    return np.where(free, u, u_joints), np.where(free, central_difference(u, step), udot_joints)


def custom_kinematics(
    ik: InverseKinematics, capture: Capture, settings: CustomSettings
) -> CustomKinematics:
    """The capture's coordinates and derivatives as CusToM computes them (module docstring)."""
    markers = custom_markers(capture, settings.marker_cutoff)
    fit = ik.solve(markers)
    rate = capture.point_rate
    q = fit.q if settings.ik_cutoff is None else custom_lowpass(fit.q, settings.ik_cutoff, rate)
    u, udot = custom_derivatives(ik.multibody.coordinates, q, rate, settings.ik_cutoff)
    targets = markers[:, ik.columns]
    errors = np.stack(
        [np.linalg.norm(ik.marker_positions(q[k]) - targets[k], axis=1) for k in range(len(q))]
    )
    return CustomKinematics(
        times=capture.frame_times,
        markers=markers,
        raw=fit.q,
        q=q,
        u=u,
        udot=udot,
        errors=errors,
    )


def custom_plate_loads(
    capture: Capture,
    settings: CustomSettings,
    *,
    ignore_origin: bool = False,
) -> list[BodyLoad]:
    """The plates as loads on their solids at the capture's frames, as CusToM reads them.

    Forces and moments are resampled to the frame rate and filtered (module
    docstring); each load is its force at the ground origin and the moment
    about it, ground frame. ``ignore_origin``: the moments taken about the
    transducers' origins, as if about the surface centres (CusToM's reading).

    Raises:
        ModelError: the capture has no plates, or not the ones the settings name.

    """
    plates = capture.force_plates
    if plates is None:
        msg = f'{capture.source}: no force plates'
        raise ModelError(msg)
    by_name = {p.name: p for p in plates.plates}
    absent = sorted(set(settings.plates) - set(by_name))
    if absent:
        msg = f'{capture.source}: no force plate {", ".join(absent)} (the settings name them)'
        raise ModelError(msg)
    ratio = Fraction(capture.point_rate / plates.sampling.rate).limit_denominator(1000)
    loads = []
    for name, solid in settings.plates.items():
        plate = by_name[name]
        centre = reference_point(plate.type, plate.corners)
        moment = plate.moment
        if ignore_origin:
            if plate.origin is None:
                msg = f'{capture.source}: plate {name} has no FORCE_PLATFORM:ORIGIN'
                raise ModelError(msg)
            moment = moment - np.cross(plate.origin, plate.force)
        wrench = np.hstack([plate.force, moment + np.cross(centre, plate.force)])
        wrench = resample_poly(
            wrench, ratio.numerator, ratio.denominator, axis=0, window=RESAMPLE_WINDOW
        )[: capture.n_frames]
        if settings.force_cutoff is not None:
            wrench = custom_lowpass(wrench, settings.force_cutoff, capture.point_rate)
        force = wrench[:, :3]
        loads.append(BodyLoad(solid, force, np.zeros_like(force), wrench[:, 3:]))
    return loads


@dataclass(frozen=True, slots=True)
class CustomMuscleResults:
    """CusToM's muscle forces of a trial (MuscleForcesComputationResults.mat), F frames of M.

    Attributes:
        times: (F,) s on the capture's timeline (C3D frame ``FirstFrame`` and on).
        names: the muscles, in the model's order.
        forces: (F, M) N.
        activations: (F, M).

    """

    times: FloatArray
    names: tuple[str, ...]
    forces: FloatArray
    activations: FloatArray


def read_custom_muscle_results(
    trial: Path | str, names: Sequence[str], *, rate: float
) -> CustomMuscleResults:
    """CusToM's muscle forces in ``trial`` (its results folder) for the model's muscles ``names``.

    ``rate``: the capture's frame rate, Hz (CusToM's times start at 0).

    Raises:
        ModelError: a file or field missing, or not the model's number of muscles.

    """
    trial = Path(trial)
    experimental = load_mat(trial / 'ExperimentalData.mat', 'ExperimentalData')
    muscles = load_mat(
        trial / 'MuscleForcesComputationResults.mat', 'MuscleForcesComputationResults'
    )
    where = trial / 'MuscleForcesComputationResults.mat'
    forces = np.asarray(_settings_field(where, muscles, 'MuscleForces', 'Results'), np.float64)
    if forces.shape[0] != len(names):
        msg = f'{where}: {forces.shape[0]} muscles, the model has {len(names)}'
        raise ModelError(msg)
    first = int(_settings_field(trial / 'ExperimentalData.mat', experimental, 'FirstFrame', 'Data'))
    times = np.asarray(experimental.Time, dtype=np.float64) + (first - 1) / rate
    activations = np.asarray(muscles.MuscleActivations, dtype=np.float64)
    return CustomMuscleResults(
        times=times, names=tuple(names), forces=forces.T, activations=activations.T
    )


@dataclass(frozen=True, slots=True)
class CustomComparison:
    """Results of a trial against CusToM's own on the frames both have.

    Attributes:
        joints: the leg joints compared (CusToM's solids RHip_J1 ... LFoot).
        torques: (J,) RMS difference of each joint's torque, fraction of CusToM's peak.
        muscles: the muscles compared.
        forces: (M,) RMS difference of each muscle's force, fraction of CusToM's
            peak, on the frames CusToM solved (no activation at 1).
        frames: frames compared, and of those CusToM solved.

    """

    joints: tuple[str, ...]
    torques: FloatArray
    muscles: tuple[str, ...]
    forces: FloatArray
    frames: tuple[int, int]


LEG_SOLIDS = slice(16, 28)  # CusToM's full-body model: RHip_J1 ... LFoot
SIDE_SUFFIX = re.compile(r'(?P<name>.+)_(?P<side>[rl])$')


def custom_name(muscle: str) -> str:
    """A muscle's CusToM name: ``GluteusMinimus1_r`` (the legs-only model's) is RGluteusMinimus1."""
    found = SIDE_SUFFIX.fullmatch(muscle)
    return f'{found["side"].upper()}{found["name"]}' if found else muscle


def leg_coordinates(custom: CustomModel, model: OsimModel) -> list[tuple[str, float]]:
    """For each of CusToM's leg solids, the coordinate of ``model`` that carries it, and its sign.

    CusToM's own models name it after the solid; the legs-only model of the
    tables by its joint (:data:`~kinestream.core.model.custom.SOLID_COORDINATES`),
    whose axis may be the opposite of CusToM's (the mirrored left side):
    the sign is that of the two axes' dot product.

    Raises:
        ModelError: a leg solid has no coordinate in ``model``.

    """

    def axis(osim: OsimModel, coordinate: str) -> FloatArray | None:
        for joint in osim.joints:
            for transform in joint.axes:
                if transform.coordinate == coordinate:
                    return transform.axis
        return None

    pairs = []
    for solid in custom.solids[LEG_SOLIDS]:
        name = solid if axis(model, solid) is not None else SOLID_COORDINATES.get(solid, solid)
        ours, theirs = axis(model, name), axis(custom.osim, solid)
        if ours is None or theirs is None:
            msg = f"{model.source}: no coordinate for CusToM's {solid}"
            raise ModelError(msg)
        pairs.append((name, float(np.sign(ours @ theirs))))
    return pairs


def compare_to_custom(
    trial: Path | str,
    custom: CustomModel,
    *,
    model: OsimModel,
    times: FloatArray,
    coordinates: Sequence[str],
    tau: FloatArray,
    muscles: Sequence[str] = (),
    forces: FloatArray | None = None,
    rate: float,
) -> CustomComparison:
    """Joint torques (F, n) and muscle forces (F, M) at ``times`` against CusToM's ``trial``.

    ``model``: the model they are of, CusToM's (``custom``) or the legs-only
    one (:func:`leg_coordinates`, :func:`custom_name`); ``coordinates`` and
    ``muscles`` name the columns. Frames are matched by time to within half a
    frame.
    """
    trial = Path(trial)
    stored = load_mat(trial / 'InverseDynamicsResults.mat', 'InverseDynamicsResults')
    results = read_custom_muscle_results(trial, [m.name for m in custom.muscles], rate=rate)
    rows = np.rint((np.asarray(times) - results.times[0]) * rate).astype(int)
    inside = (rows >= 0) & (rows < len(results.times))
    rows, tau = rows[inside], np.asarray(tau)[inside]
    columns = list(coordinates)
    pairs = leg_coordinates(custom, model)
    legs = np.stack([sign * tau[:, columns.index(name)] for name, sign in pairs])
    theirs = np.asarray(stored.JointTorques, dtype=np.float64)[LEG_SOLIDS][:, rows]
    peak = np.abs(theirs).max(axis=1)
    torques = np.sqrt(np.nanmean((legs - theirs) ** 2, axis=1)) / peak
    solved = (results.activations[rows] < 1 - 1e-9).all(axis=1)
    spread = np.full(len(results.names), np.nan)
    if forces is not None and solved.any():
        order = [custom_name(m) for m in muscles]
        ours = np.asarray(forces)[inside][solved][:, [order.index(n) for n in results.names]]
        expected = results.forces[rows][solved]
        spread = np.sqrt(np.nanmean((ours - expected) ** 2, axis=0)) / np.maximum(
            np.abs(expected).max(axis=0), 1e-9
        )
    return CustomComparison(
        joints=tuple(custom.solids[LEG_SOLIDS]),
        torques=torques,
        muscles=results.names,
        forces=spread,
        frames=(int(inside.sum()), int(solved.sum())),
    )


def leg_torques(
    model: CustomModel, coordinates: Sequence[str], joint_torques: FloatArray
) -> FloatArray:
    """(F, n) generalized forces on ``coordinates``: CusToM's (J, F) JointTorques on the legs.

    The rows of CusToM's leg solids (RHip_J1 ... LFoot) go to the coordinates
    named after them; every other coordinate gets zero.
    """
    tau = np.zeros((np.shape(joint_torques)[1], len(coordinates)))
    for solid in model.solids[LEG_SOLIDS]:
        tau[:, list(coordinates).index(solid)] = joint_torques[model.solids.index(solid)]
    return tau
