"""Muscle-force node: joint torques and kinematics in, muscle forces out, frame by frame.

Subscribes ``kinematics/joint_kinematics`` (kinestream_msgs/JointKinematics)
and ``dynamics/joint_torques`` (sensor_msgs/JointState efforts); the two are
paired by stamp, in the order they come (a replay that loops or seeks back
repeats stamps: each pass pairs with its own;
:class:`kinestream.core.muscles.pairing.StampPairing`), and each pair is recruited by
static optimisation
(:class:`kinestream.core.muscles.recruitment.optimization.StaticOptimization`). Publishes
``muscles/forces`` (kinestream_msgs/MuscleForces): forces, activations,
actuator use, overflow, solver status and solve time, with running counts
of late frames (a solution slower than the time between frames) and dropped
ones (torques whose kinematics never came); both are also logged. A frame
whose kinematics are not ``valid`` (derivatives not to be trusted) or whose
torques are not finite is published with status ``invalid`` and NaN forces.

Parameters: the model (``model``: .osim, or ``custom`` with ``custom_tables``,
``height``, ``mass``, ``calibration``), ``actuators`` (an OpenSim force-set
.xml of residual and reserve actuators; without one, ``root_residuals`` puts a
residual on each coordinate of the joint to ground), ``method`` (``polynomial`` with
``p``, or ``minmax``), ``physiology`` (scale the maximal isometric forces by
the rigid-tendon force-length-velocity curves; CusToM's muscles have none),
``wait_for_subscribers``, ``wait_nodes`` and ``wait_timeout`` (:mod:`kinestream.nodes.gate`).
``method`` ``music`` recruits by MusIC (:mod:`kinestream.core.muscles.music`) with
``k1``, ``k2`` (database density) standing in for the polynomial criterion
of ``p``; its database is built at start-up on ``music_workers`` processes
(0: every core) unless ``music_cache`` (default: the user's cache directory)
holds it already.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState

from kinestream.core import graph
from kinestream.core.capture.timeline import stamp_seconds
from kinestream.core.errors import KinestreamError
from kinestream.core.graph import MUSCLE_FORCES
from kinestream.core.muscles.music.build import DEFAULT_DENSITY, build_database
from kinestream.core.muscles.music.recruiter import Music
from kinestream.core.muscles.pairing import StampPairing
from kinestream.core.muscles.recruitment.criteria import MinMax, PolynomialCriterion
from kinestream.core.muscles.recruitment.solution import SolverStatus
from kinestream.core.muscles.so_tool import load_static_optimization
from kinestream.nodes.gate import SubscriberGate
from kinestream.nodes.joint_messages import floats, header, names_match
from kinestream.nodes.model_parameters import model_settings
from kinestream.nodes.qos_profiles import qos_profile
from kinestream.nodes.spin import NodeRun, run_nodes
from kinestream_msgs.msg import JointKinematics, MuscleForces

if TYPE_CHECKING:
    from kinestream.core.muscles.recruitment.optimization import StaticOptimization
    from kinestream.core.muscles.recruitment.solution import Solution

METHODS = ('polynomial', 'minmax', 'music')
KINEMATICS = graph.KINEMATICS.relative
TORQUES = graph.TORQUES.relative


class MuscleForcesNode(Node):
    """Recruits the muscles of a model for every torque frame (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:  # noqa: ANN401 - rclpy Node options
        super().__init__(MUSCLE_FORCES.name, **kwargs)
        settings = model_settings(self)
        self.method = str(self.declare_parameter('method', 'polynomial').value)
        p = float(self.declare_parameter('p', 2.0).value)
        if self.method not in METHODS:
            msg = f'parameter method: {self.method!r}; one of {", ".join(METHODS)}'
            raise KinestreamError(msg)
        self.optimization = load_static_optimization(
            settings,
            actuators=str(self.declare_parameter('actuators', '').value),
            residuals=bool(self.declare_parameter('root_residuals', True).value),
            criterion=MinMax() if self.method == 'minmax' else PolynomialCriterion(p),
            physiology=bool(self.declare_parameter('physiology', True).value),
        )
        multibody = self.optimization.paths.multibody
        self.recruiter: StaticOptimization | Music = self.optimization
        if self.method == 'music':
            self.recruiter = self._music()
        self.coordinates = multibody.coordinates
        self.actuator_names = self.optimization.actuators.names
        self._pairing: StampPairing[JointKinematics, JointState] = StampPairing()
        self._last_stamp: float | None = None
        self.frames = 0
        self.late_frames = 0
        self._publisher = self.create_publisher(
            MuscleForces, graph.MUSCLES.relative, qos_profile(graph.MUSCLES.qos)
        )
        self._gate = SubscriberGate(
            self,
            [self._publisher],
            wanted=int(self.declare_parameter('wait_for_subscribers', 0).value),
            timeout=float(self.declare_parameter('wait_timeout', 30.0).value),
        )
        self.create_subscription(
            JointKinematics, KINEMATICS, self._on_kinematics, qos_profile(graph.INPUT)
        )
        self.create_subscription(JointState, TORQUES, self._on_torques, qos_profile(graph.INPUT))

    def _music(self) -> Music:
        """MusIC over this node's optimisation, its database built or read from the cache."""
        density = (
            int(self.declare_parameter('k1', DEFAULT_DENSITY[0]).value),
            int(self.declare_parameter('k2', DEFAULT_DENSITY[1]).value),
        )
        cache = str(self.declare_parameter('music_cache', '').value)
        workers = int(self.declare_parameter('music_workers', 0).value)
        self.get_logger().info(f'MusIC database {density}: building or reading it')
        database = build_database(
            self.optimization,
            density=density,
            cache=Path(cache) if cache else None,
            workers=workers or None,
        )
        self.get_logger().info(
            f'MusIC database {density}: {database.nodes} nodes'
            + (
                ', from the cache'
                if database.from_cache
                else f', built in {database.seconds:.1f} s'
            )
        )
        return Music(self.optimization, database)

    @property
    def dropped_frames(self) -> int:
        """Torque frames dropped so far: their kinematics never came, or not of the model."""
        return self._pairing.dropped

    def _on_kinematics(self, message: JointKinematics) -> None:
        if not names_match(self, KINEMATICS, message.name, self.coordinates):
            return
        dropped = self.dropped_frames
        pair = self._pairing.add_kinematics(stamp_seconds(message.header), message)
        self._said_dropped(dropped)
        if pair is not None:
            self._solve(*pair)

    def _on_torques(self, message: JointState) -> None:
        if not names_match(self, TORQUES, message.name, self.coordinates):
            self._pairing.refuse()
            return
        dropped = self.dropped_frames
        pair = self._pairing.add_torques(stamp_seconds(message.header), message)
        self._said_dropped(dropped)
        if pair is not None:
            self._solve(*pair)

    def _said_dropped(self, before: int) -> None:
        """Say each torque frame dropped since there were ``before``: no kinematics came."""
        for dropped in range(before + 1, self.dropped_frames + 1):
            self.get_logger().warning(
                f'{TORQUES}: {dropped} frames dropped so far (no kinematics of the same stamp)',
                throttle_duration_sec=5.0,
            )

    def _solve(self, kinematics: JointKinematics, torques: JointState) -> None:
        t = stamp_seconds(kinematics.header)
        tau = np.asarray(torques.effort, dtype=np.float64)
        if not kinematics.valid:  # not to be trusted: recruited as unknown, flagged invalid
            tau = np.full_like(tau, np.nan)
        solution = self.recruiter.solve(
            np.asarray(kinematics.position), np.asarray(kinematics.velocity), tau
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
        if solution.status != SolverStatus.SOLVED:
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
            status=str(solution.status),
            iterations=solution.iterations,
            solve_time=solution.seconds,
            late_frames=self.late_frames,
            dropped_frames=self.dropped_frames,
        )


RUN = NodeRun(MuscleForcesNode, MUSCLE_FORCES.name)


def main(args: list[str] | None = None) -> int:
    """Run the muscle-force node until shut down; 1 on a bad model or parameter."""
    return run_nodes([RUN], args)


if __name__ == '__main__':
    sys.exit(main())
