"""A ride session: what the replay streams, from profile parameters or a sampled trajectory.

Profile parameters come from a JSON object in SI units, every key optional
(the source's optimum fills the others)::

    {"alpha_s": 0.30, "omega_s": 1.324186, "omega_1": 2.0,
     "omega_5": 0.6569338, "omega_6": 5.0, "alpha_6": 0.785398}

alpha_s in m, alpha_6 in rad, the omegas in rad/s. A sampled trajectory is a
CSV of time, theta1, s (or s_cm), theta5, theta6
(:func:`kinestream.core.ride.profiles.read_trajectory`), or a ride recording
(a bag directory: its ``/ride/joint_states``, :mod:`kinestream.core.ride.recording`).
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from kinestream.core.errors import RideError
from kinestream.core.ride.dynamics import drive_forces
from kinestream.core.ride.global_formulation import ride_model
from kinestream.core.ride.parameters import STANDARD_GRAVITY, Profile
from kinestream.core.ride.profiles import profile_jets, read_trajectory, sampled_jets, times
from kinestream.core.ride.recording import read_ride
from kinestream.core.ride.seat import seat_motion

if TYPE_CHECKING:
    from pathlib import Path

    import numpy.typing as npt

    from kinestream.core.ride.parameters import Winx
    from kinestream.core.ride.seat import SeatMotion

    FloatArray = npt.NDArray[np.float64]


def read_profile(path: Path, default: Profile) -> Profile:
    """Profile parameters from a JSON file (SI, module docstring); ``default`` for missing keys.

    Raises:
        RideError: the file cannot be read, is not an object, has an unknown
            key or a value that is not a finite number (the key is named).

    """
    try:
        document = json.loads(path.read_text(encoding='utf-8'))
    except (OSError, ValueError) as err:
        msg = f'{path}: cannot read the ride parameters: {err}'
        raise RideError(msg) from err
    if not isinstance(document, dict):
        msg = f'{path}: ride parameters must be a JSON object of name: value'
        raise RideError(msg)
    known = {f.name for f in dataclasses.fields(Profile)}
    unknown = sorted(set(document) - known)
    if unknown:
        msg = (
            f'{path}: unknown ride parameter(s) {", ".join(unknown)} '
            f'(known: {", ".join(sorted(known))})'
        )
        raise RideError(msg)
    values: dict[str, float] = {}
    for name, value in document.items():
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or not math.isfinite(value)
        ):
            msg = f'{path}: ride parameter {name} = {value!r} is not a finite number'
            raise RideError(msg)
        values[name] = float(value)
    try:
        return dataclasses.replace(default, **values)
    except RideError as err:
        msg = f'{path}: {err}'
        raise RideError(msg) from err


@dataclass(frozen=True, slots=True)
class RideStream:
    """Everything the ride replay publishes, sample by sample (time is axis 0).

    Attributes:
        times: (N,) s.
        q: (N, 6) coordinates, rad or m (:data:`mechanism.COORDINATES`).
        v: (N, 6) their rates.
        drives: (N, 4) drive forces from inverse dynamics, N m or N (:data:`dynamics.DRIVES`).
        force: (N, 3) specific force on the passenger axes, m/s^2.
        angular_acceleration: (N, 3) the seat's, on the passenger axes, rad/s^2.
        position: (N, 3) seat point in the ground frame, m.
        orientation: (N, 4) ground-from-passenger rotation, quaternion x, y, z, w.
        motion: the seat motion they come from.

    """

    times: FloatArray
    q: FloatArray
    v: FloatArray
    drives: FloatArray
    force: FloatArray
    angular_acceleration: FloatArray
    position: FloatArray
    orientation: FloatArray
    motion: SeatMotion

    @property
    def force_g(self) -> FloatArray:
        """(N, 3) the specific force in g."""
        return self.force / STANDARD_GRAVITY


def ride_stream(
    winx: Winx,
    *,
    duration: float,
    period: float,
    profile: Profile | None = None,
    trajectory: Path | None = None,
) -> RideStream:
    """The ride sampled every ``period`` s from 0 for ``duration`` s (a trajectory: its span).

    Args:
        winx: the ride.
        duration: s (ignored beyond a trajectory's last sample).
        period: sample period, s.
        profile: profile parameters (the source's optimum without either).
        trajectory: sampled driven coordinates instead of a profile: a CSV
            file, or a ride recording's directory.

    Raises:
        RideError: bad duration or period, a bad trajectory file, or a motion
            that reaches the loop's singularity.
        BagError: a recording that cannot be read or holds no ride.

    """
    if trajectory is not None:
        if trajectory.is_dir():
            recording = read_ride(trajectory)
            samples_t, samples = recording.joint_times, recording.driven
        else:
            samples_t, samples = read_trajectory(trajectory)
        end = min(duration, samples_t[-1] - samples_t[0])
        t = samples_t[0] + times(end, period, start=0.0)
        driven = sampled_jets(samples_t, samples, t)
    else:
        t = times(duration, period, start=0.0)
        driven = profile_jets(profile or winx.optimum, t)
    motion = seat_motion(winx.geometry, driven, t, frame_orders=3)
    ride = ride_model(winx.geometry, winx.inertia)
    forces = drive_forces(ride, t, motion.q[0], motion.q[1], motion.q[2])
    rotation, curvature = motion.rotation[0], motion.rotation[2]
    # body angular acceleration: the skew part of R^T R'' (R^T R' is skew, (R'^T R') symmetric)
    skew = np.einsum('nji,njk->nik', rotation, curvature)
    angular = 0.5 * np.stack(
        [
            skew[:, 2, 1] - skew[:, 1, 2],
            skew[:, 0, 2] - skew[:, 2, 0],
            skew[:, 1, 0] - skew[:, 0, 1],
        ],
        axis=1,
    )
    return RideStream(
        times=t,
        q=motion.q[0],
        v=motion.q[1],
        drives=forces.drives,
        force=motion.specific_force(winx.inertia.gravity, unit=1.0),
        angular_acceleration=angular,
        position=motion.position[0],
        orientation=Rotation.from_matrix(rotation).as_quat(),
        motion=motion,
    )
