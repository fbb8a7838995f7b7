"""Muscle-force node: joint torques and kinematics in, muscle forces out, frame by frame.

Subscribes ``kinematics/joint_kinematics`` (kinestream_msgs/JointKinematics)
and ``dynamics/joint_torques`` (sensor_msgs/JointState efforts); the two are
paired by stamp, and each pair is recruited by static optimisation
(:class:`kinestream.core.recruitment.StaticOptimization`). Publishes
``muscles/forces`` (kinestream_msgs/MuscleForces): forces, activations,
actuator use, overflow, solver status and solve time, with running counts
of late frames (a solution slower than the time between frames) and dropped
ones (torques whose kinematics never came); both are also logged.

Parameters: the model (``model``: .osim, or ``custom`` with ``custom_tables``,
``height``, ``mass``, ``calibration``), ``actuators`` (an OpenSim force-set
.xml of residual and reserve actuators; without one, ``root_residuals`` puts a
residual on each coordinate of the joint to ground), ``method`` (``polynomial`` with
``p``, or ``minmax``), ``physiology`` (scale the maximal isometric forces by
the rigid-tendon force-length-velocity curves; CusToM's muscles have none),
``wait_for_subscribers`` and ``wait_timeout`` (:mod:`kinestream.nodes.gate`).
"""

from __future__ import annotations

import sys
from collections import OrderedDict
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from kinestream.core.errors import KinestreamError
from kinestream.core.model.actuators import read_actuators, root_residuals
from kinestream.core.model.loading import load_muscles
from kinestream.core.model.multibody import build_multibody
from kinestream.core.muscles import MusclePaths
from kinestream.core.recruitment import MinMax, Polynomial, StaticOptimization
from kinestream.core.timeline import to_ns
from kinestream.nodes.gate import SubscriberGate
from kinestream.nodes.joint_messages import floats, header, names_match, stamp_seconds
from kinestream.nodes.model_parameters import declare_model
from kinestream.nodes.spin import run_node
from kinestream_msgs.msg import JointKinematics, MuscleForces

if TYPE_CHECKING:
    from kinestream.core.recruitment import Criterion, Solution

INPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
OUTPUT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE
)
METHODS = ('polynomial', 'minmax')
PENDING = 200  # unpaired frames kept per input; older ones are dropped (and counted)
KINEMATICS = 'kinematics/joint_kinematics'
TORQUES = 'dynamics/joint_torques'


class MuscleForcesNode(Node):
    """Recruits the muscles of a model for every torque frame (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:  # noqa: ANN401 - rclpy Node options
        super().__init__('muscle_forces', **kwargs)
        osim = declare_model(self)
        self.method = str(self.declare_parameter('method', 'polynomial').value)
        p = float(self.declare_parameter('p', 2.0).value)
        if self.method not in METHODS:
            msg = f'parameter method: {self.method!r}; one of {", ".join(METHODS)}'
            raise KinestreamError(msg)
        criterion: Criterion = Polynomial(p) if self.method == 'polynomial' else MinMax()
        actuators_file = str(self.declare_parameter('actuators', '').value)
        muscles = load_muscles(
            str(self.get_parameter('model').value),
            tables=str(self.get_parameter('custom_tables').value) or None,
            height=float(self.get_parameter('height').value),
            calibration=str(self.get_parameter('calibration').value) or None,
        )
        multibody = build_multibody(osim)
        if actuators_file:
            actuators = read_actuators(Path(actuators_file))
        elif self.declare_parameter('root_residuals', True).value:
            actuators = root_residuals(osim)
        else:
            actuators = ()
        self.optimization = StaticOptimization(
            MusclePaths(multibody, muscles),
            actuators,
            criterion=criterion,
            physiology=bool(self.declare_parameter('physiology', True).value),
        )
        self.coordinates = multibody.coordinates
        self.actuator_names = self.optimization.actuators.names
        self._kinematics: OrderedDict[int, JointKinematics] = OrderedDict()
        self._torques: OrderedDict[int, JointState] = OrderedDict()
        self._last_stamp: float | None = None
        self.frames = 0
        self.late_frames = 0
        self.dropped_frames = 0
        self._publisher = self.create_publisher(MuscleForces, 'muscles/forces', OUTPUT_QOS)
        self._gate = SubscriberGate(
            self,
            [self._publisher],
            wanted=int(self.declare_parameter('wait_for_subscribers', 0).value),
            timeout=float(self.declare_parameter('wait_timeout', 30.0).value),
        )
        self.create_subscription(JointKinematics, KINEMATICS, self._on_kinematics, INPUT_QOS)
        self.create_subscription(JointState, TORQUES, self._on_torques, INPUT_QOS)

    def _on_kinematics(self, message: JointKinematics) -> None:
        if names_match(self, KINEMATICS, message.name, self.coordinates):
            stamp = to_ns(stamp_seconds(message.header))
            self._kinematics[stamp] = message
            self._pair(stamp)

    def _on_torques(self, message: JointState) -> None:
        if not names_match(self, TORQUES, message.name, self.coordinates):
            self.dropped_frames += 1
            return
        stamp = to_ns(stamp_seconds(message.header))
        self._torques[stamp] = message
        self._pair(stamp)

    def _pair(self, stamp: int) -> None:
        """Solve the frame of ``stamp`` once both its messages are in; bound what waits."""
        if stamp in self._kinematics and stamp in self._torques:
            self._solve(self._kinematics.pop(stamp), self._torques.pop(stamp))
        while len(self._kinematics) > PENDING:
            self._kinematics.popitem(last=False)
        while len(self._torques) > PENDING:
            self._torques.popitem(last=False)
            self.dropped_frames += 1
            self.get_logger().warning(
                f'{TORQUES}: {self.dropped_frames} frames dropped so far '
                '(no kinematics of the same stamp)',
                throttle_duration_sec=5.0,
            )

    def _solve(self, kinematics: JointKinematics, torques: JointState) -> None:
        t = stamp_seconds(kinematics.header)
        solution = self.optimization.solve(
            np.asarray(kinematics.position),
            np.asarray(kinematics.velocity),
            np.asarray(torques.effort),
        )
        period = None if self._last_stamp is None else t - self._last_stamp
        self._last_stamp = t
        if period is not None and 0 < period < solution.seconds:
            self.late_frames += 1
            self.get_logger().warning(
                f'{self.late_frames} frames solved slower than real time so far '
                f'(last: {solution.seconds * 1e3:.2f} ms for a {period * 1e3:.2f} ms frame)',
                throttle_duration_sec=5.0,
            )
        if solution.status != 'solved':
            self.get_logger().warning(
                f't = {t:.3f} s: muscle recruitment {solution.status}',
                throttle_duration_sec=5.0,
            )
        self._gate.publish(self._publisher, self._message(t, kinematics.header.frame_id, solution))
        self.frames += 1

    def _message(self, t: float, frame_id: str, solution: Solution) -> MuscleForces:
        return MuscleForces(
            header=header(t, frame_id),
            method=self.method,
            name=list(self.optimization.names),
            force=floats(solution.forces),
            activation=floats(solution.activations),
            optimal_force=floats(solution.optimal_forces),
            actuator_name=list(self.actuator_names),
            actuator_force=floats(solution.actuator_forces),
            coordinate_name=list(self.coordinates),
            overflow=floats(solution.overflow),
            status=solution.status,
            iterations=solution.iterations,
            solve_time=solution.seconds,
            late_frames=self.late_frames,
            dropped_frames=self.dropped_frames,
        )


def main(args: list[str] | None = None) -> int:
    """Run the muscle-force node until shut down; 1 on a bad model or parameter."""
    return run_node(MuscleForcesNode, 'muscle_forces', args)


if __name__ == '__main__':
    sys.exit(main())
