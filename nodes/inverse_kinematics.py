"""Inverse kinematics node: marker frames in, coordinates with velocities and accelerations out.

Subscribes ``mocap/markers`` (kinestream_msgs/MarkerFrame); the frames go
through :class:`kinestream.core.gait.kinematics.StreamingInverseKinematics`, as
:func:`kinestream.core.gait.kinematics.stream_inverse_kinematics` runs a capture
offline (frame for frame the same): the first frame solved to convergence from
several starts, the next ones warm-started from the previous, occluded markers
dropped. Velocities and accelerations come from a causal Savitzky-Golay window
(``window`` frames, 9 by default): every output is for the frame at the
window's centre, a fixed lag of ``(window - 1) / 2`` frames, stamped with that
frame's capture time.

Publishes ``kinematics/joint_states`` (sensor_msgs/JointState: position, velocity)
and ``kinematics/joint_kinematics`` (kinestream_msgs/JointKinematics: with
accelerations; ``valid`` false unless every frame of the window was trusted:
its iteration converged, no coordinate lost its markers, its marker residual
not far above the trial's). Parameters: ``model`` (.osim, or ``custom`` with
``custom_tables``, ``height``, ``mass`` and optionally ``calibration``),
``ik_setup`` (an OpenSim IK setup .xml: its marker tasks, weights, apply flags
and coordinate tasks; :mod:`kinestream.core.model.ik_setup`), ``weights``
(['R.ASIS=10', ...]: these win over the setup's, and add markers to it),
``window``, ``frame_id`` (default ``ground``), ``wait_for_subscribers``,
``wait_nodes`` and ``wait_timeout`` (hold the outputs until the graph downstream
has subscribed: :mod:`kinestream.nodes.gate`). Frames published not valid are
counted and logged. Marker stamps that go back (a replay that loops or seeks
back) start the inverse kinematics afresh, logged: no window spans the jump.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from kinestream.core.capture.timeline import stamp_seconds
from kinestream.core.errors import KinestreamError
from kinestream.core.gait.kinematics import InverseKinematics, StreamingInverseKinematics
from kinestream.core.graph import INPUT, INVERSE_KINEMATICS, KINEMATICS, MARKERS, STATES
from kinestream.core.model.ik_setup import model_inverse_kinematics, read_ik_setup
from kinestream.core.model.multibody import build_multibody
from kinestream.nodes.gate import SubscriberGate
from kinestream.nodes.joint_messages import joint_kinematics, joint_state
from kinestream.nodes.model_parameters import declare_model
from kinestream.nodes.qos_profiles import qos_profile
from kinestream.nodes.spin import NodeRun, run_nodes
from kinestream_msgs.msg import JointKinematics, MarkerFrame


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
        super().__init__(INVERSE_KINEMATICS.name, **kwargs)
        weights: list[str] = (
            self.declare_parameter('weights', Parameter.Type.STRING_ARRAY).value or []
        )
        setup = str(self.declare_parameter('ik_setup', '').value)
        self._window = int(self.declare_parameter('window', 9).value)
        self._frame_id = str(self.declare_parameter('frame_id', 'ground').value)
        self._osim = declare_model(self)
        self.multibody = build_multibody(self._osim)
        self._setup = read_ik_setup(setup) if setup else None
        if self._setup is not None:
            self._setup.coordinate_targets(self._osim)  # a bad task fails here, not on a frame
        self._weights = parse_weights(weights)
        if not self._osim.markers:
            msg = f'parameter model: {self._osim.source} has no markers to track'
            raise KinestreamError(msg)
        # built now against the model's own markers, so that the model's errors and the
        # compiled kernels' loading come before the stream, not at its first frame; built
        # again against the capture's labels when they differ
        self.ik = self._inverse_kinematics(tuple(m.name for m in self._osim.markers))
        self._stream: StreamingInverseKinematics | None = None
        self._last_stamp = -np.inf  # the newest marker frame's stamp, s
        self.frames = 0
        self.invalid_frames = 0
        self._states = self.create_publisher(JointState, STATES.relative, qos_profile(STATES.qos))
        self._kinematics = self.create_publisher(
            JointKinematics, KINEMATICS.relative, qos_profile(KINEMATICS.qos)
        )
        self._gate = SubscriberGate(
            self,
            [self._kinematics, self._states],
            wanted=int(self.declare_parameter('wait_for_subscribers', 0).value),
            timeout=float(self.declare_parameter('wait_timeout', 30.0).value),
        )
        self.create_subscription(
            MarkerFrame, MARKERS.relative, self._on_markers, qos_profile(INPUT)
        )

    def _inverse_kinematics(self, labels: tuple[str, ...]) -> InverseKinematics:
        ik = model_inverse_kinematics(
            self._osim, labels, setup=self._setup, weights=self._weights, multibody=self.multibody
        )
        self._labels = labels  # once built: a failed build leaves the last one's labels
        return ik

    def _prepare(self, message: MarkerFrame) -> StreamingInverseKinematics:
        labels = tuple(message.labels)
        if self._stream is None or labels != self._labels:
            if labels != self._labels:
                self.ik = self._inverse_kinematics(labels)
            for name in self.ik.missing:
                self.get_logger().warning(f'model marker {name} is not in mocap/markers; ignored')
            for name in self.ik.unknown:
                self.get_logger().warning(
                    f'{MARKERS.relative} label {name} is not a model marker; ignored'
                )
            self._stream = StreamingInverseKinematics(self.ik, message.rate, window=self._window)
        return self._stream

    def _on_markers(self, message: MarkerFrame) -> None:
        t = stamp_seconds(message.header)
        if self._stream is not None and t <= self._last_stamp:
            # a loop or a seek back: a new pass, solved from its first frame as the first was
            # (no derivative window across the jump)
            self._stream = StreamingInverseKinematics(
                self._stream.ik, message.rate, window=self._window
            )
            self.get_logger().info(
                f'{MARKERS.relative}: stamps went back from {self._last_stamp:.3f} to {t:.3f} s '
                '(a loop or a seek back): inverse kinematics started afresh',
                throttle_duration_sec=5.0,
            )
        self._last_stamp = t
        stream = self._prepare(message)
        positions = np.asarray(message.positions, dtype=np.float64).reshape(-1, 3)
        positions[~np.asarray(message.valid, dtype=bool)] = np.nan
        estimate = stream.push(t, positions[stream.ik.columns])
        if estimate is None:
            return
        names = self.multibody.coordinates
        self._gate.publish(
            self._states,
            joint_state(
                estimate.time, self._frame_id, names, position=estimate.q, velocity=estimate.u
            ),
        )
        self._gate.publish(
            self._kinematics,
            joint_kinematics(
                estimate.time,
                self._frame_id,
                names,
                (estimate.q, estimate.u, estimate.udot),
                valid=estimate.valid,
                marker_rms=estimate.marker_rms,
            ),
        )
        self.frames += 1
        if not estimate.valid:
            self.invalid_frames += 1
            self.get_logger().warning(
                f't = {estimate.time:.3f} s: not valid (a frame of its window did not converge, '
                f'lost markers or fits them far worse than the trial; '
                f'{self.invalid_frames} frames so far)',
                throttle_duration_sec=5.0,
            )


RUN = NodeRun(InverseKinematicsNode, INVERSE_KINEMATICS.name)


def main(args: list[str] | None = None) -> int:
    """Run the inverse kinematics node until shut down; 1 on a bad model or parameter."""
    return run_nodes([RUN], args)


if __name__ == '__main__':
    sys.exit(main())
