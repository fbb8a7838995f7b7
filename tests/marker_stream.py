"""Marker frames streamed into a live inverse-kinematics node, as the replay node streams them."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from conftest import Spinner, wait_for
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from kinestream.nodes.inverse_kinematics import InverseKinematicsNode
from kinestream.nodes.joint_messages import floats, header
from kinestream_msgs.msg import JointKinematics, MarkerFrame

if TYPE_CHECKING:
    from rclpy.parameter import Parameter

TIMEOUT = 60.0  # s
QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


def marker_frames(
    times: np.ndarray, rate: float, labels: tuple[str, ...], positions: np.ndarray
) -> list[MarkerFrame]:
    """MarkerFrames as the replay node publishes them: NaN and valid false where occluded."""
    return [
        MarkerFrame(
            header=header(float(t), 'lab'),
            frame_index=k,
            rate=rate,
            labels=list(labels),
            positions=floats(frame.reshape(-1)),
            valid=np.isfinite(frame).all(axis=1).tolist(),
            residuals=floats(np.full(len(labels), np.nan)),
        )
        for k, (t, frame) in enumerate(zip(times, positions, strict=True))
    ]


def run_ik_node(
    context: object,
    parameters: list[Parameter],
    frames: list[MarkerFrame],
    *,
    window: int,
    passes: int = 1,
) -> list[JointKinematics]:
    """Publish ``frames`` to a live IK node of derivative ``window``: what it publishes.

    ``frames`` may hold ``passes`` passes over a capture (stamps going back between
    them); each pass publishes ``window - 1`` frames fewer than it has.
    """
    node = InverseKinematicsNode(context=context, parameter_overrides=parameters)
    source = Node('ik_test_source', context=context)
    received: list[JointKinematics] = []
    source.create_subscription(JointKinematics, 'kinematics/joint_kinematics', received.append, QOS)
    publisher = source.create_publisher(MarkerFrame, 'mocap/markers', QOS)
    spinner = Spinner(context, [node, source])
    try:
        wait_for(
            lambda: (
                publisher.get_subscription_count()
                and node.count_subscribers('kinematics/joint_kinematics')
            ),
            TIMEOUT,
            'discovery',
        )
        for frame in frames:
            publisher.publish(frame)
        wait_for(
            lambda: len(received) >= len(frames) - passes * (window - 1),
            TIMEOUT,
            'every frame published',
        )
    finally:
        spinner.stop()
        node.destroy_node()
        source.destroy_node()
    return received
