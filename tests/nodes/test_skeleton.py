"""The skeleton node: its published segments are the core's at the same joint angles."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from conftest import Spinner, wait_for
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from kinestream.core.capture.opensim_files import read_table
from kinestream.core.model.skeleton import skeleton_lines
from kinestream.nodes.joint_messages import joint_state
from kinestream.nodes.skeleton import SkeletonNode

if TYPE_CHECKING:
    from pathlib import Path

QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


def test_skeleton_node_publishes_the_core_segments(ros_context, data: Path) -> None:
    folder = data / 'opensim' / 'gait2392_id'
    skeleton = SkeletonNode(
        context=ros_context,
        parameter_overrides=[
            Parameter('model', value=str(folder / 'OutputReference' / 'subject01_simbody.osim')),
            Parameter('viz_rate', value=20.0),
        ],
    )
    source = Node('angles_source', context=ros_context)
    views: list[MarkerArray] = []
    source.create_subscription(MarkerArray, 'kinematics/skeleton', views.append, QOS)
    publisher = source.create_publisher(JointState, 'kinematics/joint_states', QOS)
    spinner = Spinner(ros_context, [skeleton, source])
    table = read_table(folder / 'subject01_walk1_ik.mot')
    names = skeleton.multibody.coordinates
    angles = np.stack([table.column(n) for n in names], axis=1)
    rotational = skeleton.multibody.rotational
    angles[:, rotational] = np.radians(angles[:, rotational])
    frames = angles[:60]  # 1 s at 60 Hz
    try:
        wait_for(lambda: publisher.get_subscription_count() > 0, 30, 'discovery')
        wait_for(lambda: skeleton.count_subscribers('kinematics/skeleton') > 0, 30, 'discovery')
        for t, q in zip(table.times[:60], frames, strict=True):
            publisher.publish(joint_state(float(t), 'ground', names, position=q))
        wait_for(lambda: len(views) >= 20, 30, '20 views (1 s at 20 Hz)')
    finally:
        spinner.stop()
        skeleton.destroy_node()
        source.destroy_node()
    assert len(views) == 20
    for view in views:
        t = view.markers[0].header.stamp.sec + view.markers[0].header.stamp.nanosec * 1e-9
        k = int(np.argmin(np.abs(table.times[:60] - t)))
        lines = skeleton_lines(skeleton.multibody, frames[k], skeleton.pairs)
        points = np.array([[p.x, p.y, p.z] for p in view.markers[0].points]).reshape(-1, 2, 3)
        np.testing.assert_allclose(points, lines, atol=1e-12)
        assert view.markers[0].header.frame_id == 'lab'
        assert len(lines) == 11  # gait2392: two legs of five segments, and the torso
