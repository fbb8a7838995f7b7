"""Skeleton node: the model's segments in 3-D, from the joint angles, for Foxglove and RViz.

Subscribes ``kinematics/joint_states`` (sensor_msgs/JointState, the model's
coordinates) and publishes ``kinematics/skeleton``
(visualization_msgs/MarkerArray: a line from each body's origin to its parent
body's, and a sphere at each; :mod:`kinestream.core.model.skeleton`) at most
``viz_rate`` times a second of the capture's timeline.

Parameters: the model (``model``: .osim, or ``custom`` with ``custom_tables``,
``height``, ``mass``, ``calibration``), ``frame_id`` (``lab``: the capture's
frame, which the model's ground is in this pipeline), ``viz_rate`` (Hz, 30),
``wait_for_subscribers`` and ``wait_timeout`` (:mod:`kinestream.nodes.gate`).
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from kinestream.core.capture.messages import skeleton_view
from kinestream.core.capture.timeline import stamp_seconds
from kinestream.core.graph import INPUT, SKELETON, SKELETON_VIEW, STATES
from kinestream.core.model.multibody import build_multibody
from kinestream.core.model.skeleton import skeleton_lines, skeleton_pairs
from kinestream.nodes.gate import SubscriberGate
from kinestream.nodes.joint_messages import names_match
from kinestream.nodes.model_parameters import declare_model
from kinestream.nodes.qos_profiles import qos_profile
from kinestream.nodes.spin import NodeRun, run_nodes

EPSILON = 1e-6  # s: stamps of a nominal rate are not exact


class SkeletonNode(Node):
    """Publishes the skeleton; see the module docstring."""

    def __init__(self, **kwargs: Any) -> None:  # noqa: ANN401 - rclpy Node options
        super().__init__(SKELETON_VIEW.name, **kwargs)
        self.multibody = build_multibody(declare_model(self))
        self._data = self.multibody.model.createData()  # Pinocchio data, reused every frame
        self.frame_id = str(self.declare_parameter('frame_id', 'lab').value)
        rate = float(self.declare_parameter('viz_rate', 30.0).value)
        self._interval = 1.0 / rate if rate > 0 else 0.0
        self._last = -np.inf
        self.pairs = skeleton_pairs(self.multibody)
        self._publisher = self.create_publisher(
            MarkerArray, SKELETON.relative, qos_profile(SKELETON.qos)
        )
        self._gate = SubscriberGate(
            self,
            [self._publisher],
            wanted=int(self.declare_parameter('wait_for_subscribers', 0).value),
            timeout=float(self.declare_parameter('wait_timeout', 30.0).value),
        )
        self.create_subscription(JointState, STATES.relative, self._on_states, qos_profile(INPUT))

    def _on_states(self, message: JointState) -> None:
        t = stamp_seconds(message.header)
        if self._last <= t < self._last + self._interval - EPSILON:
            return  # at most viz_rate a second; a replay starting again is shown at once
        if not names_match(self, STATES.relative, message.name, self.multibody.coordinates):
            return
        self._last = t
        lines = skeleton_lines(
            self.multibody, np.asarray(message.position), self.pairs, data=self._data
        )
        self._gate.publish(self._publisher, skeleton_view(t, self.frame_id, lines))


RUN = NodeRun(SkeletonNode, SKELETON_VIEW.name)


def main(args: list[str] | None = None) -> int:
    """Run the skeleton node until shut down; 1 on a bad model."""
    return run_nodes([RUN], args)


if __name__ == '__main__':
    sys.exit(main())
