"""Inverse dynamics of a whole capture offline, exactly as the streaming graph computes it.

Markers go through the inverse kinematics frame by frame as the IK node runs
it (:func:`~kinestream.core.gait.kinematics.stream_inverse_kinematics`: the same
first-frame solve, warm starts and causal derivatives, so the published
frames lag the markers by (window - 1) / 2 frames); the plates, assigned to
bodies, are interpolated linearly at each frame as the inverse dynamics node
does. Frames whose kinematics are not valid get NaN torques, as the node
publishes them. Times are on the capture's timeline, s; torques in N m (N for
translations), on the model's coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from kinestream.core.gait.dynamics import inverse_dynamics
from kinestream.core.gait.kinematics import stream_inverse_kinematics
from kinestream.core.gait.plates import capture_plates, plate_loads

if TYPE_CHECKING:
    from collections.abc import Mapping

    import numpy.typing as npt

    from kinestream.core.capture.records import Capture
    from kinestream.core.gait.kinematics import InverseKinematics, StreamedKinematics

    FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class CaptureDynamics:
    """P published frames: their kinematics (times, q, u, udot, valid) and torques (P, n)."""

    kinematics: StreamedKinematics
    tau: FloatArray


def run_capture_dynamics(
    ik: InverseKinematics,
    capture: Capture,
    assignment: Mapping[str, str],
    *,
    window: int = 9,
) -> CaptureDynamics:
    """The capture's kinematics and joint torques, frame for frame as the graph streams them.

    ``assignment``: plate name to body (``{'1': 'LFoot', '2': 'RFoot'}``).
    """
    kinematics = stream_inverse_kinematics(
        ik, capture.frame_times, capture.markers.positions, rate=capture.point_rate, window=window
    )
    plates = capture_plates(capture.force_plates) if capture.force_plates is not None else []
    loads = plate_loads(plates, assignment, kinematics.times)
    tau = inverse_dynamics(ik.multibody, kinematics.q, kinematics.u, kinematics.udot, loads)
    tau[~kinematics.valid] = np.nan
    return CaptureDynamics(kinematics=kinematics, tau=tau)
