"""Geometric calibration of a model's markers, as CusToM does it before inverse kinematics.

From a set of frames, alternately (1) solve inverse kinematics with the current
marker placements and (2) move each marker, on its own segment and only along
the local axes it may move on, to the placement that best fits its measured
positions given the segment poses, with a regularisation toward the nominal
placement and a bound on the displacement (CusToM: 0.05 m per axis). Step (2)
has a closed form: for a marker with nominal placement p0 and free axes E,
d = E^T sum_f R_f^T (x_f - t_f - R_f p0) / (F + lambda F), then clipped.
With segment length factors searched around it (:func:`calibrate_scaled`),
it calibrates CusToM's legs on a capture (:func:`calibrate_custom_legs`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from kinestream.core.gait.kinematics import InverseKinematics
from kinestream.core.model.custom import SEGMENTS, calibration_axes, custom_leg_model
from kinestream.core.model.multibody import build_multibody

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence
    from pathlib import Path

    import numpy.typing as npt

    from kinestream.core.capture.records import Markers

    FloatArray = npt.NDArray[np.float64]
    BoolArray = npt.NDArray[np.bool_]

BOUND = 0.05  # m per axis, CusToM's
REGULARIZATION = 0.05  # weight of the nominal placement, per frame
ROUNDS = 8


@dataclass(frozen=True, slots=True)
class Calibration:
    """What a calibration did.

    Attributes:
        locations: (M, 3) calibrated marker placements in their segments, m.
        nominal: (M, 3) placements before calibration, m.
        rms_before: RMS marker residual over the calibration frames before, m.
        rms_after: the same after, m.
        history: RMS residual after each round, m.
        q: (F, n) coordinates of the calibration frames at the end.

    """

    locations: FloatArray
    nominal: FloatArray
    rms_before: float
    rms_after: float
    history: tuple[float, ...]
    q: FloatArray


def _body_poses(ik: InverseKinematics, q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Rotation (F, M, 3, 3) and origin (F, M, 3) of each matched marker's segment, ground frame."""
    model, data = ik.model, ik.data
    bodies = [model.frames[f].parentFrame for f in ik.frames]
    q_pin, _, _ = ik.multibody.expand(q)
    rotations = np.empty((len(q), len(bodies), 3, 3))
    origins = np.empty((len(q), len(bodies), 3))
    for i, frame_q in enumerate(q_pin):
        pin.framesForwardKinematics(model, data, frame_q)
        for j, body in enumerate(bodies):
            rotations[i, j] = data.oMf[body].rotation
            origins[i, j] = data.oMf[body].translation
    return rotations, origins


def _rms(ik: InverseKinematics, q: FloatArray, targets: FloatArray) -> float:
    rms, _ = ik.residuals(q, targets)
    return float(np.sqrt(np.nanmean(rms**2)))


def calibrate_markers(
    ik: InverseKinematics,
    positions: FloatArray,
    q0: FloatArray,
    *,
    free_axes: BoolArray | None = None,
    bound: float = BOUND,
    regularization: float = REGULARIZATION,
    rounds: int = ROUNDS,
) -> Calibration:
    """Calibrate the matched markers of ``ik`` on (F, M_data, 3) capture positions (m, ground).

    Args:
        ik: the inverse kinematics (its marker placements are updated in place).
        positions: capture frames to calibrate on.
        q0: starting coordinates for the first frame.
        free_axes: (M, 3) local axes each matched marker may move along (default all).
        bound: largest displacement per axis from the nominal placement, m.
        regularization: weight of the nominal placement, relative to one frame.
        rounds: IK / placement alternations.

    """
    targets = np.asarray(positions, dtype=np.float64)[:, ik.columns]
    nominal = ik.locations()
    free = (
        np.ones_like(nominal, dtype=bool)
        if free_axes is None
        else np.asarray(free_axes, dtype=bool)
    )
    q = ik.solve(positions, q0).q
    before = _rms(ik, q, targets)
    history = []
    for _ in range(rounds):
        rotations, origins = _body_poses(ik, q)
        # local residual of the nominal placement: R^T (x - t) - p0, (F, M, 3); NaN frames drop out
        local = np.einsum('fmji,fmj->fmi', rotations, targets - origins) - nominal[None]
        seen = np.isfinite(local).all(axis=2)
        total = np.where(seen[..., None], local, 0.0).sum(axis=0)
        count = seen.sum(axis=0)[:, None]
        step = total / (count + regularization * np.maximum(count, 1))
        step = np.clip(np.where(free, step, 0.0), -bound, bound)
        ik.set_locations(nominal + step)
        q = ik.solve(positions, q[0]).q
        history.append(_rms(ik, q, targets))
    return Calibration(
        locations=ik.locations(),
        nominal=nominal,
        rms_before=before,
        rms_after=history[-1] if history else before,
        history=tuple(history),
        q=q,
    )


SCALE_RANGE = (0.8, 1.2)  # CusToM's bounds on a segment's length factor
GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0


@dataclass(frozen=True, slots=True)
class ScaledCalibration:
    """Segment length factors, and the marker calibration made with them."""

    scales: dict[str, float]
    markers: Calibration
    rms_nominal: float


def calibrate_scaled(
    build: Callable[[dict[str, float]], InverseKinematics],
    segments: Sequence[str],
    positions: FloatArray,
    q0: FloatArray,
    *,
    free_axes: BoolArray | None = None,
    sweeps: int = 2,
    evaluations: int = 6,
    rounds: int = 3,
) -> ScaledCalibration:
    """Length factors of ``segments`` and marker placements that minimise the IK residual.

    Coordinate descent over the segments, a golden-section search of each
    factor in ``SCALE_RANGE`` (``evaluations`` per search), each candidate
    scored by the marker calibration (``rounds``) it allows; ``build`` makes
    the inverse kinematics of the model with given factors.
    """
    scales = dict.fromkeys(segments, 1.0)
    cache: dict[tuple[float, ...], float] = {}

    def score(candidate: dict[str, float]) -> float:
        key = tuple(round(candidate[s], 6) for s in segments)
        if key not in cache:
            ik = build(candidate)
            cache[key] = calibrate_markers(
                ik, positions, q0, free_axes=free_axes, rounds=rounds
            ).rms_after
        return cache[key]

    nominal = build(scales)
    rms_nominal = _rms(
        nominal, nominal.solve(positions, q0).q, np.asarray(positions)[:, nominal.columns]
    )
    for _ in range(sweeps):
        for segment in segments:
            low, high = SCALE_RANGE
            for _ in range(evaluations):
                a = high - GOLDEN * (high - low)
                b = low + GOLDEN * (high - low)
                if score(scales | {segment: a}) <= score(scales | {segment: b}):
                    high = b
                else:
                    low = a
            scales[segment] = (low + high) / 2.0
    ik = build(scales)
    final = calibrate_markers(ik, positions, q0, free_axes=free_axes)
    return ScaledCalibration(scales=scales, markers=final, rms_nominal=rms_nominal)


@dataclass(frozen=True, slots=True)
class LegCalibration:
    """CusToM's legs calibrated on a capture (:func:`calibrate_custom_legs`).

    Attributes:
        frames: capture frames calibrated on.
        scaled: the segment length factors and marker calibration.
        markers: each calibrated marker's body and (3,) placement in it, m.

    """

    frames: int
    scaled: ScaledCalibration
    markers: dict[str, tuple[str, FloatArray]]


def calibrate_custom_legs(
    tables: Path | str, markers: Markers, *, height: float, mass: float, step: int
) -> LegCalibration:
    """CusToM's legs of the ``tables`` folder for a subject of ``height`` m and ``mass`` kg.

    Calibrated (:func:`calibrate_scaled`, the markers along their axes of
    leg_markers.csv) on every ``step``-th frame of a capture's ``markers``.
    """

    def build(scales: dict[str, float]) -> InverseKinematics:
        model = custom_leg_model(tables, height=height, mass=mass, scales=scales)
        model_markers = list(model.markers)
        return InverseKinematics(build_multibody(model), model_markers, markers.labels)

    nominal = build({})
    axes = calibration_axes(tables)
    free = np.stack([axes[name] for name in nominal.used])
    frames = markers.positions[::step]
    q0 = nominal.initial_guess(frames[0][nominal.columns])
    result = calibrate_scaled(build, SEGMENTS, frames, q0, free_axes=free)
    calibrated = build(result.scales)
    bodies = {m.name: m.body for m in custom_leg_model(tables, height=height, mass=mass).markers}
    locations = dict(zip(calibrated.used, result.markers.locations, strict=True))
    return LegCalibration(
        frames=len(frames),
        scaled=result,
        markers={name: (bodies[name], location) for name, location in locations.items()},
    )
