"""A recorded ride read back: joint states, seat accelerations and the monitor's verdicts.

From the rosbag2 recording of a ride graph (``launch_scripts/ride.py
--record``), with the project's bag reader and CDR types, so the offline
report can be computed from what was streamed: the driven coordinates
sampled on ``/ride/joint_states`` give the seat's motion again
(:func:`kinestream.core.ride.profiles.sampled_jets`), and the last verdict
on ``/ride/safety`` is what the monitor said at the end of the ride.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from kinestream.core.bag.cdr import deserialize
from kinestream.core.bag.reader import read_messages
from kinestream.core.capture.timeline import stamp_seconds
from kinestream.core.errors import BagError
from kinestream.core.graph import RIDE_STATES, SAFETY, SEAT_ACCEL
from kinestream.core.ride.mechanism import COORDINATES, DRIVEN_INDEX

if TYPE_CHECKING:
    from pathlib import Path

    import numpy.typing as npt

    FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class RideRecording:
    """What a ride recording holds (time is axis 0).

    Attributes:
        joint_times: (N,) stamps of the joint states, s.
        q: (N, 6) coordinates (:data:`mechanism.COORDINATES`).
        accel_times: (K,) stamps of the seat accelerations, s.
        force: (K, 3) specific force on the passenger axes, m/s^2.
        verdicts: the monitor's messages (rosbags records), in order.

    """

    joint_times: FloatArray
    q: FloatArray
    accel_times: FloatArray
    force: FloatArray
    verdicts: tuple[Any, ...]

    @property
    def driven(self) -> FloatArray:
        """(N, 4) theta1, s, theta5, theta6."""
        return self.q[:, list(DRIVEN_INDEX)]


def read_ride(bag: Path) -> RideRecording:
    """The ride recorded in ``bag``.

    Raises:
        BagError: an unreadable recording (naming its file), no joint states
            or accelerations, or joint names that are not the ride's.

    """
    joints = [
        deserialize(raw.data, RIDE_STATES.type)
        for raw in read_messages(bag, topics=[RIDE_STATES.name])
    ]
    accels = [
        deserialize(raw.data, SEAT_ACCEL.type)
        for raw in read_messages(bag, topics=[SEAT_ACCEL.name])
    ]
    verdicts = tuple(
        deserialize(raw.data, SAFETY.type) for raw in read_messages(bag, topics=[SAFETY.name])
    )
    if not joints or not accels:
        msg = f'{bag}: no message on {RIDE_STATES.name} or {SEAT_ACCEL.name}: not a ride recording'
        raise BagError(msg)
    for message in joints:
        if tuple(message.name) != COORDINATES:
            msg = f'{bag}: {RIDE_STATES.name}: joints {tuple(message.name)}, expected {COORDINATES}'
            raise BagError(msg)
    return RideRecording(
        joint_times=np.array([stamp_seconds(m.header) for m in joints]),
        q=np.array([m.position for m in joints], dtype=np.float64).reshape(-1, len(COORDINATES)),
        accel_times=np.array([stamp_seconds(m.header) for m in accels]),
        force=np.array(
            [[m.accel.linear.x, m.accel.linear.y, m.accel.linear.z] for m in accels],
            dtype=np.float64,
        ).reshape(-1, 3),
        verdicts=verdicts,
    )
