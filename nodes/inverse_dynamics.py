"""Inverse dynamics node: kinematics and force plates in, generalized forces out.

Subscribes ``kinematics/joint_kinematics`` (kinestream_msgs/JointKinematics)
and ``mocap/force_plates``; each kinematic frame is matched by stamp to the
plate samples around it and solved once they have come, a pass of a looping
replay with the plates of the same pass, by
:class:`kinestream.core.gait.plate_buffer.PlateBuffer` (its docstring says when:
plates that stopped, a plate stream silent for ``plate_timeout`` s, 3 by
default, loops and seeks back, the memory bound); the node logs each new
pass. Publishes ``dynamics/joint_torques`` (sensor_msgs/JointState
efforts: N m, N for translations, every coordinate) and ``dynamics/residuals``
(the root joint's coordinates only: the residual loads).

Flagged, counted, and said on ``/diagnostics`` (status
``kinestream/inverse_dynamics``, WARN once any): frames solved without ground
reactions (the plates have no samples at their time, or the stream fell
silent), and frames whose kinematics are not valid (``valid`` false: their
derivatives are not to be trusted) or whose kinematics or ground reactions
are not finite, which are published with
NaN efforts rather than as if they were good.

Parameters: ``model`` (.osim, or ``custom`` with ``custom_tables``,
``height``, ``mass``, ``calibration``), ``loads`` (an ExternalLoads .xml: the
plates are its ExternalForces, by name, as a replay given the same file
streams them, each applied as OpenSim applies it: its body, the frames of its
force and point, its torque) or ``plates`` (['1=calcn_l', '2=calcn_r'], or
['auto']: each loaded plate, frame by frame, to the body of ``feet`` nearest its
centre of pressure), ``plate_timeout`` (s), ``use_plates`` (false: no ground
reactions at all), ``diagnostics_period`` (s, 1: a new flag is said at once,
then at most once a period), ``wait_for_subscribers``, ``wait_nodes`` and
``wait_timeout`` (hold the outputs until the graph downstream has subscribed:
:mod:`kinestream.nodes.gate`).
"""

from __future__ import annotations

import sys
import time
from typing import TYPE_CHECKING, Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from kinestream.core import graph
from kinestream.core.capture.timeline import stamp_seconds
from kinestream.core.errors import KinestreamError
from kinestream.core.gait.dynamics import inverse_dynamics
from kinestream.core.gait.plate_buffer import PlateBuffer, Realigned
from kinestream.core.gait.plates import (
    PlateSamples,
    parse_assignment,
    plate_forces,
    reference_point,
)
from kinestream.core.graph import INVERSE_DYNAMICS
from kinestream.core.model.external_loads import (
    applied_loads,
    column_group,
    read_external_loads,
)
from kinestream.core.model.multibody import build_multibody
from kinestream.nodes.gate import SubscriberGate
from kinestream.nodes.joint_messages import header, joint_state, names_match
from kinestream.nodes.model_parameters import declare_model
from kinestream.nodes.qos_profiles import qos_profile
from kinestream.nodes.spin import NodeRun, run_nodes
from kinestream_msgs.msg import ForcePlate, ForcePlateFrame, JointKinematics

if TYPE_CHECKING:
    from kinestream.core.gait.dynamics import BodyLoad
    from kinestream.core.gait.plate_buffer import Release
    from kinestream.core.model.external_loads import ExternalForce

KINEMATICS = graph.KINEMATICS.relative
AUTO = 'auto'  # plates: each loaded plate to the foot nearest its centre of pressure
DIAGNOSTIC_NAME = 'kinestream/inverse_dynamics'


class InverseDynamicsNode(Node):
    """Computes generalized forces; see the module docstring for its interface."""

    def __init__(self, **kwargs: Any) -> None:  # noqa: ANN401 - rclpy Node options
        super().__init__(INVERSE_DYNAMICS.name, **kwargs)
        self._timeout = float(self.declare_parameter('plate_timeout', 3.0).value)
        self._use_plates = bool(self.declare_parameter('use_plates', True).value)
        osim = declare_model(self)
        self.multibody = build_multibody(osim)
        self._data = self.multibody.model.createData()  # Pinocchio data, reused every frame
        self._assign_plates()
        # the frames to solve, held until their plates have come
        self._buffer: PlateBuffer[JointKinematics] = PlateBuffer(
            timeout=self._timeout, plates=self._use_plates, wall=time.monotonic()
        )
        self._solved = -np.inf  # stamp of the last frame solved
        self._unassigned: set[str] = set()
        self.frames = 0
        self.frames_without_plates = 0
        self.invalid_frames = 0
        self._reported = (0, 0)
        # the residual loads: the coordinates of the joint(s) between ground and the model
        root = [c.name for j in osim.joints if j.parent.body == 'ground' for c in j.coordinates]
        self._root = [self.multibody.coordinates.index(c) for c in root]
        self._torques = self.create_publisher(
            JointState, graph.TORQUES.relative, qos_profile(graph.TORQUES.qos)
        )
        self._residuals = self.create_publisher(
            JointState, graph.RESIDUALS.relative, qos_profile(graph.RESIDUALS.qos)
        )
        self._diagnostics = self.create_publisher(
            DiagnosticArray, graph.DIAGNOSTICS.relative, qos_profile(graph.DIAGNOSTICS.qos)
        )
        self._gate = SubscriberGate(
            self,
            [self._torques, self._residuals],
            wanted=int(self.declare_parameter('wait_for_subscribers', 0).value),
            timeout=float(self.declare_parameter('wait_timeout', 30.0).value),
            side=[self._diagnostics],
        )
        self._diagnostics_period = float(self.declare_parameter('diagnostics_period', 1.0).value)
        self._diagnosed = -np.inf  # when the diagnostics were last published (monotonic)
        self.create_timer(self._diagnostics_period, self._publish_diagnostics)
        self.create_subscription(
            JointKinematics, KINEMATICS, self._on_kinematics, qos_profile(graph.INPUT)
        )
        if self._use_plates:
            self.create_subscription(
                ForcePlateFrame, graph.PLATES.relative, self._on_plates, qos_profile(graph.INPUT)
            )
        self.create_timer(0.05, self._on_timer)

    def _assign_plates(self) -> None:
        """The bodies the plates push, from ``loads`` or ``plates`` (and ``feet`` for auto)."""
        loads = str(self.declare_parameter('loads', '').value)
        plates: list[str] = (
            self.declare_parameter('plates', Parameter.Type.STRING_ARRAY).value or []
        )
        self._external: dict[str, ExternalForce] = {}
        if loads:
            external = read_external_loads(loads)
            external.check(self.multibody)
            self._external = {f.name: f for f in external.forces}
        # plates of a table streamed without the loads file (an older bag): a column group that
        # holds all of a force's columns stands for it
        self._aliases = {
            group: f.name
            for f in self._external.values()
            if (group := column_group(f)) is not None and group not in self._external
        }
        self.assignment = {name: f.body for name, f in self._external.items()}
        self.auto = plates == [AUTO]
        self.assignment.update({} if self.auto else parse_assignment(plates))
        feet: list[str] = self.declare_parameter('feet', Parameter.Type.STRING_ARRAY).value or [
            b for b in self.multibody.body_frames if 'calcn' in b or b.endswith('Foot')
        ]
        self.feet = feet
        if self.auto and not feet:
            msg = 'plates auto: no foot body (parameter feet) to assign the plates to'
            raise KinestreamError(msg)
        unknown = {
            b
            for b in [*self.assignment.values(), *self.feet]
            if b not in self.multibody.body_frames
        }
        if unknown:
            known = ', '.join(self.multibody.body_frames)
            msg = f'plate assignment: no body {", ".join(sorted(unknown))} in the model ({known})'
            raise KinestreamError(msg)

    @property
    def plate_frames_held(self) -> int:
        """Plate frames held for the frames still to solve, over every pass (bounded)."""
        return self._buffer.plate_frames_held

    def _on_plates(self, message: ForcePlateFrame) -> None:
        wall = time.monotonic()
        start = stamp_seconds(message.header)
        if not message.samples:
            times = np.empty(0)
        elif len(message.sample_times):
            times = np.asarray(message.sample_times, dtype=np.float64)
        else:
            times = start + np.arange(message.samples) / message.sample_rate
        plates = [
            self._samples(plate, name, times)
            for plate in (message.plates if message.samples else [])
            if (name := self._plate_name(plate.name)) is not None
        ]
        started = self._buffer.add_plates(start, times, plates, rate=message.sample_rate, wall=wall)
        if started is not None:
            self.get_logger().info(
                f'mocap/force_plates: stamps went back from {started.previous:.3f} to '
                f'{started.stamp:.3f} s: plate pass {started.number} (a loop or a seek back)',
                throttle_duration_sec=5.0,
            )
        self._process(stale=False)

    def _plate_name(self, plate: str) -> str | None:
        """The name a plate is taken under (its ExternalForce's), None to ignore it; said once."""
        name = self._aliases.get(plate, plate)
        if name != plate and plate not in self._unassigned:
            self._unassigned.add(plate)
            self.get_logger().warning(
                f'mocap/force_plates: plate {plate!r} taken for ExternalForce {name!r}, '
                'whose columns it holds (the replay was not given the loads file)'
            )
        if not self.auto and name not in self.assignment:
            if plate not in self._unassigned:
                self._unassigned.add(plate)
                hint = (
                    f' (not an ExternalForce of loads: {", ".join(self._external)}; '
                    'give the replay the same loads file)'
                    if self._external
                    else ''
                )
                self.get_logger().warning(
                    f'mocap/force_plates: plate {plate!r} has no body assigned{hint}; ignored'
                )
            return None
        return name

    def _samples(self, plate: ForcePlate, name: str, times: np.ndarray) -> PlateSamples:
        """A plate's samples of a message, taken as ``name``."""
        return PlateSamples(
            name=name,
            times=times,
            force=np.asarray(plate.force).reshape(-1, 3),
            moment=np.asarray(plate.moment).reshape(-1, 3),
            point=reference_point(plate.type, np.asarray(plate.corners)),
            # an ExternalForce's point (its own); a plate's COP where it is loaded
            cop=np.asarray(plate.center_of_pressure).reshape(-1, 3)
            if name in self._external
            else np.where(
                np.asarray(plate.cop_valid, dtype=bool)[:, None],
                np.asarray(plate.center_of_pressure).reshape(-1, 3),
                np.nan,
            ),
            free_moment=np.asarray(plate.free_moment).reshape(-1, 3),
        )

    def _on_kinematics(self, message: JointKinematics) -> None:
        if not names_match(self, KINEMATICS, message.name, self.multibody.coordinates):
            return
        t = stamp_seconds(message.header)
        started = self._buffer.add_frame(t, message, wall=time.monotonic())
        if started is not None:
            self.get_logger().info(
                f'{KINEMATICS}: stamps went back from {started.previous:.3f} to {t:.3f} s: '
                f'pass {started.number} (a loop or a seek back), solved anew with the '
                'plates of the same pass',
                throttle_duration_sec=5.0,
            )
        self._process(stale=False)

    def _on_timer(self) -> None:
        self._process(stale=True)

    def _process(self, *, stale: bool) -> None:
        """Solve the waiting frames the plates cover, in order (:meth:`PlateBuffer.release`)."""
        while (ready := self._buffer.release(wall=time.monotonic(), stale=stale)) is not None:
            if isinstance(ready, Realigned):
                self.get_logger().warning(
                    f't = {ready.stamp:.3f} s: kinematics and plates counted a pass apart '
                    '(joined a running loop); matched again'
                )
                continue
            self._solve(ready)

    def _without_plates(self, t: float, why: str) -> None:
        """Count (and say) a frame solved without (some of) its ground reactions."""
        self.frames_without_plates += 1
        self.get_logger().warning(
            f't = {t:.3f} s: {why}; solved without ground reactions '
            f'({self.frames_without_plates} frames so far)',
            throttle_duration_sec=5.0,
        )

    def _invalid(self, t: float, why: str) -> np.ndarray:
        """Count (and say) a frame whose torques are unknown; its NaN efforts."""
        self.invalid_frames += 1
        self.get_logger().warning(
            f't = {t:.3f} s: {why}; torques published as NaN '
            f'({self.invalid_frames} invalid frames so far)',
            throttle_duration_sec=5.0,
        )
        return np.full(self.multibody.nq, np.nan)

    def _solve(self, ready: Release[JointKinematics]) -> None:
        message, t = ready.frame, ready.stamp
        self._solved = t
        q = np.asarray(message.position)[None, :]
        u = np.asarray(message.velocity)[None, :]
        udot = np.asarray(message.acceleration)[None, :]
        names = self.multibody.coordinates
        frame_id = message.header.frame_id
        self.frames += 1
        if not message.valid or not np.isfinite(np.concatenate([q, u, udot])).all():
            # derivatives not to be trusted: no torques that look good
            tau = self._invalid(t, f'{KINEMATICS} not valid')
        else:
            loads: list[BodyLoad] = []
            if ready.covered and self._use_plates:
                forces, absent = plate_forces(
                    ready.plates,
                    t,
                    assignment=self.assignment,
                    external=self._external,
                    feet=self.multibody.body_origins(q[0], self.feet, data=self._data)
                    if self.auto
                    else None,
                )
                loads, _ = applied_loads(
                    forces, np.array([t]), multibody=self.multibody, q=q, interpolation='linear'
                )
                if absent:
                    self._without_plates(
                        t, f'no force-plate samples at this time ({", ".join(absent)})'
                    )
            elif self._use_plates:
                self._without_plates(t, f'force-plate stream silent for {self._timeout} s')
            tau = inverse_dynamics(self.multibody, q, u, udot, loads, data=self._data)[0]
            if not np.isfinite(tau).all():  # non-finite ground reactions: unknown, said so
                tau = self._invalid(t, 'ground reactions not finite')
        self._gate.publish(self._torques, joint_state(t, frame_id, names, effort=tau))
        self._gate.publish(
            self._residuals,
            joint_state(t, frame_id, [names[i] for i in self._root], effort=tau[self._root]),
        )
        if (self.frames_without_plates, self.invalid_frames) != self._reported and (
            time.monotonic() - self._diagnosed >= self._diagnostics_period
        ):
            self._publish_diagnostics()  # a new flag goes out at once (at most once a period)

    def _publish_diagnostics(self) -> None:
        """WARN with the counts once a frame went without ground reactions or was invalid."""
        counts = (self.frames_without_plates, self.invalid_frames)
        if counts == self._reported and not any(counts):
            return
        self._reported = counts
        self._diagnosed = time.monotonic()
        without, invalid = counts
        level = DiagnosticStatus.WARN if any(counts) else DiagnosticStatus.OK
        message = (
            f'{without} frames without ground reactions, {invalid} invalid kinematic frames'
            if any(counts)
            else 'every frame solved with its ground reactions'
        )
        values = {
            'frames': str(self.frames),
            'frames without ground reactions': str(without),
            'invalid kinematic frames': str(invalid),
        }
        status = DiagnosticStatus(
            level=level,
            name=DIAGNOSTIC_NAME,
            message=message,
            hardware_id=self.get_name(),
            values=[KeyValue(key=k, value=v) for k, v in values.items()],
        )
        stamp = self._solved if np.isfinite(self._solved) else 0.0
        self._gate.publish(
            self._diagnostics, DiagnosticArray(header=header(stamp, ''), status=[status])
        )


RUN = NodeRun(InverseDynamicsNode, INVERSE_DYNAMICS.name)


def main(args: list[str] | None = None) -> int:
    """Run the inverse dynamics node until shut down; 1 on a bad model or parameter."""
    return run_nodes([RUN], args)


if __name__ == '__main__':
    sys.exit(main())
