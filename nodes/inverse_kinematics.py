"""Inverse kinematics node: marker frames in, coordinates with velocities and accelerations out.

Subscribes ``mocap/markers`` (kinestream_msgs/MarkerFrame); each frame is
solved by :class:`kinestream.core.kinematics.InverseKinematics`, warm-started
from the previous one, occluded markers dropped. Velocities and accelerations
come from a causal Savitzky-Golay window (``window`` frames, 9 by default):
every output is for the frame at the window's centre, a fixed lag of
``(window - 1) / 2`` frames, stamped with that frame's capture time.

Publishes ``kinematics/joint_states`` (sensor_msgs/JointState: position, velocity)
and ``kinematics/joint_kinematics`` (kinestream_msgs/JointKinematics: with
accelerations; ``valid`` false when a frame of the window had a coordinate
without markers). Parameters: ``model`` (.osim, or ``custom`` with
``custom_tables``, ``height``, ``mass`` and optionally ``calibration``),
``weights`` (['R.ASIS=10', ...]),
``window``, ``frame_id`` (default ``ground``), ``wait_for_subscribers`` and
``wait_timeout`` (hold the outputs until that many subscribers: :mod:`kinestream.nodes.gate`).
"""

from __future__ import annotations

import sys
from collections import deque
from typing import Any

import numpy as np
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from kinestream.core.errors import KinestreamError
from kinestream.core.filtering import CausalDifferentiator
from kinestream.core.kinematics import InverseKinematics, ModelMarker
from kinestream.core.model.multibody import build_multibody
from kinestream.nodes.gate import SubscriberGate
from kinestream.nodes.joint_messages import joint_kinematics, joint_state, stamp_seconds
from kinestream.nodes.model_parameters import declare_model
from kinestream.nodes.spin import run_node
from kinestream_msgs.msg import JointKinematics, MarkerFrame

INPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
OUTPUT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE
)


def parse_weights(entries: list[str]) -> dict[str, float]:
    """``['R.ASIS=10', ...]`` as {marker: weight}."""
    weights = {}
    for entry in entries:
        name, sep, value = entry.rpartition('=')
        try:
            weights[name] = float(value)
        except ValueError:
            sep = ''
        if not sep or not name:
            msg = f'parameter weights: {entry!r}, expected marker=weight'
            raise KinestreamError(msg)
    return weights


class InverseKinematicsNode(Node):
    """Solves inverse kinematics; see the module docstring for its interface."""

    def __init__(self, **kwargs: Any) -> None:  # noqa: ANN401 - rclpy Node options
        super().__init__('inverse_kinematics', **kwargs)
        weights: list[str] = (
            self.declare_parameter('weights', Parameter.Type.STRING_ARRAY).value or []
        )
        self._window = int(self.declare_parameter('window', 9).value)
        self._frame_id = str(self.declare_parameter('frame_id', 'ground').value)
        osim = declare_model(self)
        self.multibody = build_multibody(osim)
        self._markers = [ModelMarker(m.name, m.body, m.location) for m in osim.markers]
        self._weights = parse_weights(weights)
        self._default = np.array([c.default for c in osim.coordinates])
        self.ik: InverseKinematics | None = None
        self._labels: tuple[str, ...] = ()
        self._q: np.ndarray | None = None
        self._differentiator: CausalDifferentiator | None = None
        self._quality: deque[tuple[bool, float]] = deque(maxlen=self._window)
        self.frames = 0
        self._states = self.create_publisher(JointState, 'kinematics/joint_states', OUTPUT_QOS)
        self._kinematics = self.create_publisher(
            JointKinematics, 'kinematics/joint_kinematics', OUTPUT_QOS
        )
        self._gate = SubscriberGate(
            self,
            [self._kinematics, self._states],
            wanted=int(self.declare_parameter('wait_for_subscribers', 0).value),
            timeout=float(self.declare_parameter('wait_timeout', 30.0).value),
        )
        self.create_subscription(MarkerFrame, 'mocap/markers', self._on_markers, INPUT_QOS)

    def _prepare(self, message: MarkerFrame) -> InverseKinematics:
        labels = tuple(message.labels)
        if self.ik is None or labels != self._labels:
            self.ik = InverseKinematics(
                self.multibody, self._markers, labels, weights=self._weights
            )
            self._labels = labels
            for name in self.ik.missing:
                self.get_logger().warning(f'model marker {name} is not in mocap/markers; ignored')
            for name in self.ik.unknown:
                self.get_logger().warning(
                    f'mocap/markers label {name} is not a model marker; ignored'
                )
            self._q = None
            self._differentiator = CausalDifferentiator(message.rate, window=self._window)
            self._quality.clear()
        return self.ik

    def _on_markers(self, message: MarkerFrame) -> None:
        ik = self._prepare(message)
        positions = np.asarray(message.positions, dtype=np.float64).reshape(-1, 3)
        positions[~np.asarray(message.valid, dtype=bool)] = np.nan
        targets = positions[ik.columns]
        start = ik.initial_guess(targets, self._default) if self._q is None else self._q
        self._q, _, flagged = ik.solve_frame(targets, start)
        rms, _ = ik.residuals(self._q[None, :], targets[None, :, :])
        self._quality.append((bool(not flagged and np.isfinite(targets).any()), float(rms[0])))
        assert self._differentiator is not None
        estimate = self._differentiator.push(stamp_seconds(message.header), self._q)
        if estimate is None:
            return
        t, q, u, udot = estimate
        valid = all(ok for ok, _ in self._quality)
        centre_rms = self._quality[len(self._quality) // 2][1]
        names = self.multibody.coordinates
        self._gate.publish(
            self._states, joint_state(t, self._frame_id, names, position=q, velocity=u)
        )
        self._gate.publish(
            self._kinematics,
            joint_kinematics(
                t, self._frame_id, names, (q, u, udot), valid=valid, marker_rms=centre_rms
            ),
        )
        self.frames += 1


def main(args: list[str] | None = None) -> int:
    """Run the inverse kinematics node until shut down; 1 on a bad model or parameter."""
    return run_node(InverseKinematicsNode, 'inverse_kinematics', args)


if __name__ == '__main__':
    sys.exit(main())
