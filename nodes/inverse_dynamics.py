"""Inverse dynamics node: kinematics and force plates in, generalized forces out.

Subscribes ``kinematics/joint_kinematics`` (kinestream_msgs/JointKinematics)
and ``mocap/force_plates``; each kinematic frame is matched by stamp to the
plate samples around it (linear interpolation). A frame waits for the plate
data that covers its time; when the plate stream is silent for
``plate_timeout`` s (3 by default) while a frame has waited as long, waiting
frames are solved without ground reactions and
flagged (logged). Publishes ``dynamics/joint_torques`` (sensor_msgs/JointState
efforts: N m, N for translations, every coordinate) and ``dynamics/residuals``
(the root joint's coordinates only: the residual loads).

Parameters: ``model`` (.osim, or ``custom`` with ``custom_tables``,
``height``, ``mass``, ``calibration``), ``loads`` (an ExternalLoads .xml: its force
identifiers name the plates, ``ground_force_v`` -> plate ``ground``) or
``plates`` (['1=calcn_l', '2=calcn_r'], or ['auto']: each loaded plate, frame by
frame, to the body of ``feet`` nearest its centre of pressure), ``plate_timeout``
(s), ``use_plates``
(false: no ground reactions at all), ``wait_for_subscribers`` and
``wait_timeout`` (hold the outputs until that many subscribers: :mod:`kinestream.nodes.gate`).
"""

from __future__ import annotations

import sys
import time
from collections import deque
from typing import TYPE_CHECKING, Any

import numpy as np
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from kinestream.core.dynamics import inverse_dynamics
from kinestream.core.errors import KinestreamError
from kinestream.core.model.external_loads import read_external_loads
from kinestream.core.model.multibody import build_multibody
from kinestream.core.plates import (
    PlateSamples,
    assign_by_proximity,
    parse_assignment,
    plate_loads,
    reference_point,
)
from kinestream.nodes.gate import SubscriberGate
from kinestream.nodes.joint_messages import joint_state, names_match, stamp_seconds
from kinestream.nodes.model_parameters import declare_model
from kinestream.nodes.spin import run_node
from kinestream_msgs.msg import ForcePlateFrame, JointKinematics

if TYPE_CHECKING:
    from kinestream.core.model.external_loads import ExternalLoads

INPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
OUTPUT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE
)
PLATE_HISTORY = 120.0  # s of plate samples kept at most ahead of the frames still to solve
NEAR = 0.05  # s: plate frames this close to a kinematic frame are merged to interpolate at it
KINEMATICS = 'kinematics/joint_kinematics'
AUTO = 'auto'  # plates: each loaded plate to the foot nearest its centre of pressure


def assignment_from_loads(loads: ExternalLoads) -> dict[str, str]:
    """Plate names (force identifier without ``force_v``) to bodies, from an ExternalLoads file."""
    return {f.force.removesuffix('force_v').rstrip('_'): f.body for f in loads.forces}


class InverseDynamicsNode(Node):
    """Computes generalized forces; see the module docstring for its interface."""

    def __init__(self, **kwargs: Any) -> None:  # noqa: ANN401 - rclpy Node options
        super().__init__('inverse_dynamics', **kwargs)
        loads = str(self.declare_parameter('loads', '').value)
        plates: list[str] = (
            self.declare_parameter('plates', Parameter.Type.STRING_ARRAY).value or []
        )
        self._timeout = float(self.declare_parameter('plate_timeout', 3.0).value)
        self._use_plates = bool(self.declare_parameter('use_plates', True).value)
        osim = declare_model(self)
        self.multibody = build_multibody(osim)
        self.assignment = assignment_from_loads(read_external_loads(loads)) if loads else {}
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
        self._pending: deque[tuple[JointKinematics, float]] = deque()  # and its arrival (wall)
        self._plates: dict[str, deque[PlateSamples]] = {}
        self._last_plate_wall = time.monotonic()
        self._plate_end = -np.inf
        self._solved_until = -np.inf  # stamp of the last frame solved: earlier plates are done
        self._unassigned: set[str] = set()
        self.frames = 0
        self.frames_without_plates = 0
        # the residual loads: the coordinates of the joint(s) between ground and the model
        root = [c.name for j in osim.joints if j.parent.body == 'ground' for c in j.coordinates]
        self._root = [self.multibody.coordinates.index(c) for c in root]
        self._torques = self.create_publisher(JointState, 'dynamics/joint_torques', OUTPUT_QOS)
        self._residuals = self.create_publisher(JointState, 'dynamics/residuals', OUTPUT_QOS)
        self._gate = SubscriberGate(
            self,
            [self._torques, self._residuals],
            wanted=int(self.declare_parameter('wait_for_subscribers', 0).value),
            timeout=float(self.declare_parameter('wait_timeout', 30.0).value),
        )
        self.create_subscription(JointKinematics, KINEMATICS, self._on_kinematics, INPUT_QOS)
        if self._use_plates:
            self.create_subscription(
                ForcePlateFrame, 'mocap/force_plates', self._on_plates, INPUT_QOS
            )
        self.create_timer(0.05, self._on_timer)

    def _on_plates(self, message: ForcePlateFrame) -> None:
        self._last_plate_wall = time.monotonic()
        start = stamp_seconds(message.header)
        if message.samples == 0:
            # a frame without samples (the plates stopped recording): nothing to wait for up to it
            self._plate_end = max(self._plate_end, start)
            self._process(stale=False)
            return
        times = start + np.arange(message.samples) / message.sample_rate
        for plate in message.plates:
            if not self.auto and plate.name not in self.assignment:
                if plate.name not in self._unassigned:
                    self._unassigned.add(plate.name)
                    self.get_logger().warning(
                        f'mocap/force_plates: plate {plate.name!r} has no body assigned; ignored'
                    )
                continue
            samples = PlateSamples(
                name=plate.name,
                times=times,
                force=np.asarray(plate.force).reshape(-1, 3),
                moment=np.asarray(plate.moment).reshape(-1, 3),
                point=reference_point(plate.type, np.asarray(plate.corners)),
                cop=np.where(
                    np.asarray(plate.cop_valid, dtype=bool)[:, None],
                    np.asarray(plate.center_of_pressure).reshape(-1, 3),
                    np.nan,
                ),
            )
            history = self._plates.setdefault(plate.name, deque())
            history.append(samples)
            # plates no frame will need again: those before the last frame solved (frames come
            # in order), and, to bound memory, those far behind the newest plate
            horizon = max(self._solved_until - NEAR, times[-1] - PLATE_HISTORY)
            while len(history) > 1 and history[0].times[-1] < horizon:
                history.popleft()
        self._plate_end = max(self._plate_end, float(times[-1]))
        self._process(stale=False)

    def _on_kinematics(self, message: JointKinematics) -> None:
        if not names_match(self, KINEMATICS, message.name, self.multibody.coordinates):
            return
        self._pending.append((message, time.monotonic()))
        self._process(stale=False)

    def _on_timer(self) -> None:
        self._process(stale=True)

    def _process(self, *, stale: bool) -> None:
        """Solve the waiting frames the plates cover, in order.

        With ``stale`` (the timer), a frame the plates do not cover is solved
        without them once both it has waited and the plate stream has been
        silent for ``plate_timeout`` (wall clock): plates that merely lag behind
        the kinematics on a loaded machine, or that start a little after them,
        are waited for.
        """
        while self._pending:
            message, arrival = self._pending[0]
            t = stamp_seconds(message.header)
            covered = not self._use_plates or t <= self._plate_end
            if not covered:
                silent = time.monotonic() - max(self._last_plate_wall, arrival)
                if not (stale and silent > self._timeout):
                    return
            self._pending.popleft()
            self._solve(message, with_plates=covered)

    def _without_plates(self, t: float, why: str) -> None:
        """Count (and say) a frame solved without ground reactions."""
        self.frames_without_plates += 1
        self.get_logger().warning(
            f't = {t:.3f} s: {why}; solved without ground reactions '
            f'({self.frames_without_plates} frames so far)',
            throttle_duration_sec=5.0,
        )

    def _solve(self, message: JointKinematics, *, with_plates: bool) -> None:
        t = stamp_seconds(message.header)
        self._solved_until = max(self._solved_until, t)
        q = np.asarray(message.position)[None, :]
        u = np.asarray(message.velocity)[None, :]
        udot = np.asarray(message.acceleration)[None, :]
        loads = []
        if with_plates and self._use_plates:
            merged = []
            for name, history in self._plates.items():
                # the plate frames around t: enough to interpolate at t, not the whole history
                parts = [p for p in history if p.times[-1] >= t - NEAR and p.times[0] <= t + NEAR]
                if parts:
                    merged.append(
                        PlateSamples(
                            name=name,
                            times=np.concatenate([p.times for p in parts]),
                            force=np.concatenate([p.force for p in parts]),
                            moment=np.concatenate([p.moment for p in parts]),
                            point=parts[-1].point,
                            cop=np.concatenate([p.cop for p in parts if p.cop is not None]),
                        )
                    )
            assignment = (
                assign_by_proximity(merged, t, self.multibody.body_origins(q[0], self.feet))
                if self.auto
                else self.assignment
            )
            loads = plate_loads(merged, assignment, np.array([t]))
            if not merged:  # the plates stopped recording before t: no ground reactions
                self._without_plates(t, 'no force-plate samples at this time')
        elif self._use_plates:
            self._without_plates(t, f'force-plate stream silent for {self._timeout} s')
        tau = inverse_dynamics(self.multibody, q, u, udot, loads)[0]
        frame_id = message.header.frame_id
        names = self.multibody.coordinates
        self._gate.publish(self._torques, joint_state(t, frame_id, names, effort=tau))
        self._gate.publish(
            self._residuals,
            joint_state(t, frame_id, [names[i] for i in self._root], effort=tau[self._root]),
        )
        self.frames += 1


def main(args: list[str] | None = None) -> int:
    """Run the inverse dynamics node until shut down; 1 on a bad model or parameter."""
    return run_node(InverseDynamicsNode, 'inverse_dynamics', args)


if __name__ == '__main__':
    sys.exit(main())
