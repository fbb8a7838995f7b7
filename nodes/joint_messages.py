"""sensor_msgs/JointState and kinestream_msgs/JointKinematics from arrays (one frame)."""

from __future__ import annotations

from array import array
from typing import TYPE_CHECKING

import numpy as np
from builtin_interfaces.msg import Time
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from kinestream.core.capture.timeline import sec_nanosec
from kinestream_msgs.msg import JointKinematics

if TYPE_CHECKING:
    from collections.abc import Sequence

    import numpy.typing as npt
    from rclpy.node import Node

    FloatArray = npt.NDArray[np.float64]


def header(seconds: float, frame_id: str) -> Header:
    """A header stamped at ``seconds`` of the capture timeline."""
    sec, nanosec = sec_nanosec(seconds)
    return Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=frame_id)


def floats(values: FloatArray | Sequence[float]) -> array[float]:
    """A float64[] message field from an array (rclpy takes array('d') fastest)."""
    return array('d', np.asarray(values, dtype=np.float64).tolist())


def names_match(node: Node, topic: str, names: Sequence[str], expected: Sequence[str]) -> bool:
    """Whether a message's coordinate names are the model's; logs the dropped frame if not."""
    if list(names) == list(expected):
        return True
    node.get_logger().error(
        f"{topic}: coordinate names differ from the model's; frame dropped",
        throttle_duration_sec=5.0,
    )
    return False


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
        position=floats(() if position is None else position),
        velocity=floats(() if velocity is None else velocity),
        effort=floats(() if effort is None else effort),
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
        position=floats(q),
        velocity=floats(u),
        acceleration=floats(udot),
        valid=valid,
        marker_rms=marker_rms,
    )
