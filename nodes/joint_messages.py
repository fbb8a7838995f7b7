"""sensor_msgs/JointState and kinestream_msgs/JointKinematics from arrays (one frame)."""

from __future__ import annotations

from array import array
from typing import TYPE_CHECKING

from builtin_interfaces.msg import Time
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from kinestream.core.timeline import sec_nanosec
from kinestream_msgs.msg import JointKinematics

if TYPE_CHECKING:
    from collections.abc import Sequence

    import numpy as np
    import numpy.typing as npt

    FloatArray = npt.NDArray[np.float64]


def header(seconds: float, frame_id: str) -> Header:
    """A header stamped at ``seconds`` of the capture timeline."""
    sec, nanosec = sec_nanosec(seconds)
    return Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=frame_id)


def stamp_seconds(message_header: Header) -> float:
    """Seconds of a header's stamp."""
    return float(message_header.stamp.sec + message_header.stamp.nanosec * 1e-9)


def _floats(values: FloatArray | Sequence[float]) -> array[float]:
    return array('d', [float(v) for v in values])


def joint_state(
    seconds: float,
    frame_id: str,
    names: Sequence[str],
    *,
    position: FloatArray | None = None,
    velocity: FloatArray | None = None,
    effort: FloatArray | None = None,
) -> JointState:
    """A JointState (rad, rad/s, N m; m, m/s, N for translations)."""
    return JointState(
        header=header(seconds, frame_id),
        name=list(names),
        position=_floats(() if position is None else position),
        velocity=_floats(() if velocity is None else velocity),
        effort=_floats(() if effort is None else effort),
    )


def joint_kinematics(
    seconds: float,
    frame_id: str,
    names: Sequence[str],
    motion: tuple[FloatArray, FloatArray, FloatArray],
    *,
    valid: bool = True,
    marker_rms: float = float('nan'),
) -> JointKinematics:
    """A JointKinematics message of one frame; ``motion`` is (q, u, udot)."""
    q, u, udot = motion
    return JointKinematics(
        header=header(seconds, frame_id),
        name=list(names),
        position=_floats(q),
        velocity=_floats(u),
        acceleration=_floats(udot),
        valid=valid,
        marker_rms=marker_rms,
    )
