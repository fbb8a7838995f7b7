"""Inverse dynamics node: kinematics and force plates in, generalized forces out.

Subscribes ``kinematics/joint_kinematics`` (kinestream_msgs/JointKinematics)
and ``mocap/force_plates``; each kinematic frame is matched by stamp to the
plate samples around it (linear interpolation: the frame is solved as soon as
the sample after it has come). A frame waits for the plate data that covers
its time, unless the plates have stopped: a plate frame without samples more
than 1.5 sample periods after the last sample says so (a gap that long in the
data counts as their end, where the offline tools interpolate across it).
When the plate stream is silent for ``plate_timeout`` s (3 by
default) while a frame has waited as long, waiting frames are solved without
ground reactions.

A replay that loops or seeks back starts a new pass: stamps that go back (on
either topic; a repeated one too) start the next pass of that topic, logged,
and each pass of the kinematics is solved with the plates of the same pass, as
the first was. Plate samples are kept only for the passes and times frames
still need (:data:`PLATE_HISTORY` s at most), so memory stays bounded however
long a loop runs. Publishes ``dynamics/joint_torques`` (sensor_msgs/JointState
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
from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from kinestream.core import graph
from kinestream.core.errors import KinestreamError
from kinestream.core.gait.dynamics import inverse_dynamics
from kinestream.core.gait.plates import (
    PlateSamples,
    assign_by_proximity,
    external_force,
    parse_assignment,
    plate_force,
    reference_point,
)
from kinestream.core.model.external_loads import (
    applied_loads,
    column_group,
    read_external_loads,
)
from kinestream.core.model.multibody import build_multibody
from kinestream.nodes.gate import SubscriberGate
from kinestream.nodes.joint_messages import header, joint_state, names_match, stamp_seconds
from kinestream.nodes.model_parameters import declare_model
from kinestream.nodes.qos_profiles import qos_profile
from kinestream.nodes.spin import run_node
from kinestream_msgs.msg import ForcePlateFrame, JointKinematics

if TYPE_CHECKING:
    from kinestream.core.gait.dynamics import BodyLoad
    from kinestream.core.model.external_loads import ExternalForce, LoadSamples

PLATE_HISTORY = 120.0  # s of plate samples kept at most (all passes) ahead of the frames to solve
NEAR = 0.05  # s: plate frames this close to a kinematic frame are merged to interpolate at it
KINEMATICS = graph.KINEMATICS.relative
AUTO = 'auto'  # plates: each loaded plate to the foot nearest its centre of pressure
DIAGNOSTIC_NAME = 'kinestream/inverse_dynamics'
STOPPED_PERIODS = 1.5  # sample periods without a sample after which the plates stopped


@dataclass(slots=True)
class PlatePass:
    """The plate frames of one pass over the replay's timeline (a loop or seek back: the next).

    Attributes:
        first: stamp of the pass's first plate frame, s.
        plates: each plate's frames of samples, oldest first, as far back as frames need them.
        last_stamp: stamp of its newest plate frame, s.
        last_sample: time of its newest sample, s.
        end: every sample of the pass up to this time has come, s (infinite once the
            next pass began: nothing more of this one will come).

    """

    first: float
    plates: dict[str, deque[PlateSamples]] = field(default_factory=dict)
    last_stamp: float = -np.inf
    last_sample: float = -np.inf
    end: float = -np.inf

    @property
    def frames(self) -> int:
        """Plate frames held (one per plate and message)."""
        return sum(len(history) for history in self.plates.values())

    @property
    def span(self) -> float:
        """Time from the oldest sample held to the newest, s (0 with none)."""
        held = [h for h in self.plates.values() if h]
        if not held:
            return 0.0
        return float(max(h[-1].times[-1] for h in held) - min(h[0].times[0] for h in held))

    def forget_before(self, t: float) -> None:
        """Let go of the plate frames that end before ``t`` s (the newest of each plate kept)."""
        for history in self.plates.values():
            while len(history) > 1 and history[0].times[-1] < t:
                history.popleft()


class InverseDynamicsNode(Node):
    """Computes generalized forces; see the module docstring for its interface."""

    def __init__(self, **kwargs: Any) -> None:  # noqa: ANN401 - rclpy Node options
        super().__init__('inverse_dynamics', **kwargs)
        self._timeout = float(self.declare_parameter('plate_timeout', 3.0).value)
        self._use_plates = bool(self.declare_parameter('use_plates', True).value)
        osim = declare_model(self)
        self.multibody = build_multibody(osim)
        self._assign_plates()
        # frames to solve, each with its arrival (wall clock) and the pass of the kinematics
        self._pending: deque[tuple[JointKinematics, float, int]] = deque()
        self._last_kinematics = -np.inf  # the newest kinematic stamp: one not after it, a new pass
        self._kinematic_pass = 0
        self._passes: dict[int, PlatePass] = {}  # the plate passes held, by number
        self._plate_pass = -1  # the number of the plate stream's pass (-1: no plates yet)
        self._offset = 0  # kinematic pass k takes the plates of pass k + offset
        self._last_plate_wall = time.monotonic()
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
        self._gate = SubscriberGate(
            self,
            [self._torques, self._residuals],
            wanted=int(self.declare_parameter('wait_for_subscribers', 0).value),
            timeout=float(self.declare_parameter('wait_timeout', 30.0).value),
        )
        self._diagnostics = self.create_publisher(
            DiagnosticArray, graph.DIAGNOSTICS.relative, qos_profile(graph.DIAGNOSTICS.qos)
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
        return sum(p.frames for p in self._passes.values())

    def _on_plates(self, message: ForcePlateFrame) -> None:
        self._last_plate_wall = time.monotonic()
        start = stamp_seconds(message.header)
        times = (
            np.asarray(message.sample_times, dtype=np.float64)
            if len(message.sample_times)
            else start + np.arange(message.samples) / message.sample_rate
        )
        current = self._passes.get(self._plate_pass)
        # within a pass each sample comes once, in order, and each frame's stamp is later than
        # the last: a sample or a frame stamp not after those starts the next pass
        if current is None or (
            times[0] <= current.last_sample if message.samples else start <= current.last_stamp
        ):
            current = self._new_plate_pass(start, current)
        current.last_stamp = start
        if message.samples == 0:
            # a frame without samples: between two samples of plates slower than the frames, or,
            # more than a sample period after the last one, the plates stopped recording: then
            # nothing is to come up to it
            if start - current.last_sample > STOPPED_PERIODS / message.sample_rate:
                current.end = max(current.end, start)
            self._process(stale=False)
            return
        for plate in message.plates:
            name = self._aliases.get(plate.name, plate.name)
            if name != plate.name and plate.name not in self._unassigned:
                self._unassigned.add(plate.name)
                self.get_logger().warning(
                    f'mocap/force_plates: plate {plate.name!r} taken for ExternalForce {name!r}, '
                    'whose columns it holds (the replay was not given the loads file)'
                )
            if not self.auto and name not in self.assignment:
                if plate.name not in self._unassigned:
                    self._unassigned.add(plate.name)
                    hint = (
                        f' (not an ExternalForce of loads: {", ".join(self._external)}; '
                        'give the replay the same loads file)'
                        if self._external
                        else ''
                    )
                    self.get_logger().warning(
                        f'mocap/force_plates: plate {plate.name!r} has no body assigned{hint}; '
                        'ignored'
                    )
                continue
            samples = PlateSamples(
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
            current.plates.setdefault(name, deque()).append(samples)
        current.last_sample = max(current.last_sample, float(times[-1]))
        current.end = max(current.end, current.last_sample)
        self._bound_plates(current)
        self._process(stale=False)

    def _new_plate_pass(self, start: float, previous: PlatePass | None) -> PlatePass:
        """Start the plate stream's next pass at the frame stamped ``start`` s."""
        if previous is not None:
            previous.end = np.inf  # nothing more of it will come
            self.get_logger().info(
                f'mocap/force_plates: stamps went back from {previous.last_stamp:.3f} to '
                f'{start:.3f} s: plate pass {self._plate_pass + 2} (a loop or a seek back)',
                throttle_duration_sec=5.0,
            )
        self._plate_pass += 1
        current = PlatePass(first=start)
        self._passes[self._plate_pass] = current
        return current

    def _bound_plates(self, current: PlatePass) -> None:
        """At most PLATE_HISTORY s of samples: the oldest of the newest pass, then older passes.

        Frames that needed what went are solved without it, flagged.
        """
        newest = current.last_sample
        current.forget_before(newest - PLATE_HISTORY)
        while len(self._passes) > 1 and sum(p.span for p in self._passes.values()) > PLATE_HISTORY:
            del self._passes[min(self._passes)]

    def _on_kinematics(self, message: JointKinematics) -> None:
        if not names_match(self, KINEMATICS, message.name, self.multibody.coordinates):
            return
        t = stamp_seconds(message.header)
        if t <= self._last_kinematics:
            self._kinematic_pass += 1
            self.get_logger().info(
                f'{KINEMATICS}: stamps went back from {self._last_kinematics:.3f} to {t:.3f} s: '
                f'pass {self._kinematic_pass + 1} (a loop or a seek back), solved anew with the '
                'plates of the same pass',
                throttle_duration_sec=5.0,
            )
        self._last_kinematics = t
        self._pending.append((message, time.monotonic(), self._kinematic_pass))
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
            message, arrival, kinematic_pass = self._pending[0]
            t = stamp_seconds(message.header)
            number = self._plate_pass_of(kinematic_pass, t)
            plates = self._passes.get(number)
            # a pass the plate stream has left is complete (or was let go: no samples)
            covered = (
                not self._use_plates
                or number < self._plate_pass
                or (number == self._plate_pass and plates is not None and t <= plates.end)
            )
            if not covered:
                silent = time.monotonic() - max(self._last_plate_wall, arrival)
                if not (stale and silent > self._timeout):
                    return
            self._pending.popleft()
            for older in [n for n in self._passes if n < min(number, self._plate_pass)]:
                del self._passes[older]  # no frame to come needs them
            self._solve(message, plates if covered else None, with_plates=covered)

    def _plate_pass_of(self, kinematic_pass: int, t: float) -> int:
        """The plate pass of a frame at ``t`` s of ``kinematic_pass``.

        The passes of the two streams are counted alike, each from its first
        message. A node that joined a running loop between the plates' last frame
        of a pass and the kinematics' first of the next counts one more plate pass:
        it shows as a frame earlier than the whole of its plate pass while the next
        one began before it, and the count is set right.
        """
        number = kinematic_pass + self._offset
        while (
            (plates := self._passes.get(number)) is not None
            and t < plates.first
            and (following := self._passes.get(number + 1)) is not None
            and following.first <= t
        ):
            self._offset += 1
            number += 1
            self.get_logger().warning(
                f't = {t:.3f} s: kinematics and plates counted a pass apart (joined a running '
                'loop); matched again'
            )
        return number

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

    def _forces(
        self, t: float, q: np.ndarray, plates: PlatePass | None
    ) -> tuple[list[LoadSamples], list[str]]:
        """The forces of the plates around ``t`` s, and the plates without samples on both sides.

        Expected are the ExternalForces of ``loads``, or the assigned plates; with
        automatic assignment, any plate (an unloaded one is assigned to no body).
        """
        merged = []
        for name, history in (plates.plates if plates is not None else {}).items():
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
                        free_moment=np.concatenate(
                            [p.free_moment for p in parts if p.free_moment is not None]
                        ),
                    )
                )
        assignment = (
            assign_by_proximity(merged, t, self.multibody.body_origins(q, self.feet))
            if self.auto
            else self.assignment
        )
        forces = [
            external_force(p, self._external[p.name])
            if p.name in self._external
            else plate_force(p, assignment[p.name])
            for p in merged
            if p.name in assignment
        ]
        # plates whose samples reach both sides of t (the others contribute no load at t)
        present = {p.name for p in merged if p.times[0] <= t <= p.times[-1]}
        expected = self._external or ({} if self.auto else self.assignment)
        absent = [name for name in expected if name not in present]
        return forces, absent if present else ['every plate']

    def _solve(
        self, message: JointKinematics, plates: PlatePass | None, *, with_plates: bool
    ) -> None:
        t = stamp_seconds(message.header)
        self._solved = t
        if plates is not None:
            plates.forget_before(t - NEAR)  # frames come in order within a pass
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
            if with_plates and self._use_plates:
                forces, absent = self._forces(t, q[0], plates)
                loads, _ = applied_loads(
                    forces, np.array([t]), multibody=self.multibody, q=q, interpolation='linear'
                )
                if absent:
                    self._without_plates(
                        t, f'no force-plate samples at this time ({", ".join(absent)})'
                    )
            elif self._use_plates:
                self._without_plates(t, f'force-plate stream silent for {self._timeout} s')
            tau = inverse_dynamics(self.multibody, q, u, udot, loads)[0]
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
        self._diagnostics.publish(DiagnosticArray(header=header(stamp, ''), status=[status]))


def main(args: list[str] | None = None) -> int:
    """Run the inverse dynamics node until shut down; 1 on a bad model or parameter."""
    return run_node(InverseDynamicsNode, 'inverse_dynamics', args)


if __name__ == '__main__':
    sys.exit(main())
