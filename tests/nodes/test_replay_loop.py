"""A replay that loops or seeks back, through inverse kinematics, dynamics and muscle forces.

Every pass is solved as the first, with the ground reactions of its own pass,
and the plate samples held stay bounded however many passes go by.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pytest
from conftest import Spinner, wait_for
from marker_stream import marker_frames, run_ik_node
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from kinestream.core.capture.opensim_files import read_table, read_trc
from kinestream.nodes.coordinates_replay import CoordinateReplay
from kinestream.nodes.inverse_dynamics import InverseDynamicsNode
from kinestream.nodes.muscle_forces import MuscleForcesNode
from kinestream_msgs.msg import MuscleForces
from kinestream_msgs.srv import Seek

if TYPE_CHECKING:
    from collections.abc import Iterator
    from pathlib import Path

TIMEOUT = 60.0
FRAMES = 211  # subject01_walk1_ik.mot: 0.5 to 4.0 s at 60 Hz
AFTER_GRF = 90  # its frames after 2.5 s, the GRF's end: solved without ground reactions
QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


def stamp(message: JointState | MuscleForces) -> float:
    return message.header.stamp.sec + message.header.stamp.nanosec * 1e-9


class Walk:
    """The 60 Hz walk's ID node (loads file) and a listener of its torques, spun."""

    def __init__(self, context: object, folder: Path) -> None:
        self.folder = folder
        self.model = folder / 'OutputReference' / 'subject01_simbody.osim'
        self.context = context
        self.dynamics = InverseDynamicsNode(
            context=context,
            parameter_overrides=[
                Parameter('model', value=str(self.model)),
                Parameter('loads', value=str(folder / 'subject01_walk1_grf.xml')),
            ],
        )
        self.listener = Node('loop_listener', context=context)
        self.torques: list[JointState] = []
        self.listener.create_subscription(
            JointState, '/dynamics/joint_torques', self.torques.append, QOS
        )
        self.nodes: list[Node] = [self.dynamics, self.listener]
        self.spinner = Spinner(context, list(self.nodes))

    def play(self, *extra: Parameter) -> CoordinateReplay:
        """Start the coordinates replay with its GRF and loads, at rate 0, once ID listens."""
        replay = CoordinateReplay(
            context=self.context,
            parameter_overrides=[
                Parameter('file', value=str(self.folder / 'subject01_walk1_ik.mot')),
                Parameter('model', value=str(self.model)),
                Parameter('grf', value=str(self.folder / 'subject01_walk1_grf.mot')),
                Parameter('loads', value=str(self.folder / 'subject01_walk1_grf.xml')),
                Parameter('rate', value=0.0),
                Parameter('wait_nodes', value=self.waited()),
                *extra,
            ],
        )
        self.add(replay)
        return replay

    def add(self, node: Node) -> None:
        """Spin ``node`` too (destroyed with the others)."""
        self.nodes.append(node)
        self.spinner.add(node)

    @staticmethod
    def waited() -> list[str]:
        return [
            '/kinematics/joint_kinematics=inverse_dynamics',
            '/mocap/force_plates=inverse_dynamics',
        ]

    def close(self) -> None:
        self.spinner.stop()
        for node in self.nodes:
            node.destroy_node()


@pytest.fixture
def walk(ros_context: object, data: Path) -> Iterator[Walk]:
    graph = Walk(ros_context, data / 'opensim' / 'gait2392_id')
    yield graph
    graph.close()


def passes(torques: list[JointState], size: int) -> np.ndarray:
    """(passes, size, n) efforts of consecutive passes of ``size`` frames, stamps checked equal."""
    times = np.array([stamp(m) for m in torques]).reshape(-1, size)
    np.testing.assert_array_equal(times, np.broadcast_to(times[0], times.shape))
    return np.stack([m.effort for m in torques]).reshape(len(times), size, -1)


def test_inverse_dynamics_solves_every_pass_of_a_loop_with_its_ground_reactions(
    walk: Walk,
) -> None:
    walk.play(Parameter('repeat', value=2))
    wait_for(lambda: len(walk.torques) >= 2 * FRAMES, TIMEOUT, 'two passes of torques')
    efforts = passes(walk.torques, FRAMES)
    # only the frames after the GRF's end, in each pass (today the second lost 40 more)
    assert walk.dynamics.frames_without_plates == 2 * AFTER_GRF
    np.testing.assert_array_equal(efforts[1], efforts[0])
    assert walk.dynamics.plate_frames_held <= 4  # the last frames' plates only


def test_inverse_dynamics_memory_stays_bounded_over_many_passes(walk: Walk) -> None:
    """Six passes of 60 frames, all within the GRF: each solved alike, the plates let go."""
    walk.play(Parameter('repeat', value=6), Parameter('last_frame', value=59))
    held: list[int] = []

    def six_passes() -> bool:
        held.append(walk.dynamics.plate_frames_held)
        return len(walk.torques) >= 6 * 60

    wait_for(six_passes, TIMEOUT, 'six passes of torques')
    efforts = passes(walk.torques, 60)
    for k in range(1, 6):
        np.testing.assert_array_equal(efforts[k], efforts[0])
    assert walk.dynamics.frames_without_plates == 0
    # never more than about a pass of plate frames (2 plates x 60 frames), however many passes
    assert max(held) <= 2 * 61


def test_inverse_dynamics_solves_a_seek_back_with_its_ground_reactions(
    walk: Walk, ros_context: object
) -> None:
    """Frames 0-99 played, then a seek back to frame 20: its 80 frames solved with their plates."""
    replay = walk.play(Parameter('last_frame', value=99))
    wait_for(lambda: len(walk.torques) >= 100, TIMEOUT, 'the first 100 frames')
    wait_for(replay.streamer.finished.is_set, TIMEOUT, 'the replay to finish')
    client = Node('loop_seek', context=ros_context)
    walk.add(client)
    for kind, name, request in (
        (Seek, '/coordinate_replay/seek', Seek.Request(frame=20)),
        (Trigger, '/coordinate_replay/resume', Trigger.Request()),
    ):
        service = client.create_client(kind, name)
        assert service.wait_for_service(timeout_sec=TIMEOUT), name
        future = service.call_async(request)
        wait_for(future.done, TIMEOUT, f'{name} to answer')
        assert future.result().success, name
    wait_for(lambda: len(walk.torques) >= 180, TIMEOUT, 'the 80 frames after the seek')
    first = np.stack([m.effort for m in walk.torques[20:100]])
    again = np.stack([m.effort for m in walk.torques[100:180]])
    assert [stamp(m) for m in walk.torques[100:180]] == [stamp(m) for m in walk.torques[20:100]]
    np.testing.assert_array_equal(again, first)
    assert walk.dynamics.frames_without_plates == 0


def test_muscle_forces_pair_every_pass_of_a_loop(ros_context: object, data: Path) -> None:
    """The SO trial's first 30 frames twice, replay -> ID -> muscles: 60 frames recruited."""
    folder = data / 'opensim' / 'gait2392_so'
    model = folder / 'subject01_simbody_adjusted_StaticOp.osim'
    frames = 30
    dynamics = InverseDynamicsNode(
        context=ros_context,
        parameter_overrides=[
            Parameter('model', value=str(model)),
            Parameter('loads', value=str(folder / 'foot_floor_loads.xml')),
            Parameter('wait_nodes', value=['/dynamics/joint_torques=muscle_forces']),
        ],
    )
    muscles = MuscleForcesNode(
        context=ros_context,
        parameter_overrides=[
            Parameter('model', value=str(model)),
            Parameter('actuators', value=str(folder / 'gait2392_SO_weak_Residual_Actuators.xml')),
            Parameter('wait_nodes', value=['/muscles/forces=loop_listener']),
        ],
    )
    listener = Node('loop_listener', context=ros_context)
    forces: list[MuscleForces] = []
    listener.create_subscription(MuscleForces, '/muscles/forces', forces.append, QOS)
    spinner = Spinner(ros_context, [dynamics, muscles, listener])
    replay = CoordinateReplay(
        context=ros_context,
        parameter_overrides=[
            Parameter('file', value=str(folder / 'subject01_walk1_Kinematics.sto')),
            Parameter('model', value=str(model)),
            Parameter('loads', value=str(folder / 'foot_floor_loads.xml')),
            Parameter('grf', value=str(folder / 'subject01_walk1_grf.mot')),
            Parameter('rate', value=0.0),
            Parameter('repeat', value=2),
            Parameter('last_frame', value=frames - 1),
            Parameter(
                'wait_nodes',
                value=[
                    '/kinematics/joint_kinematics=inverse_dynamics,muscle_forces',
                    '/mocap/force_plates=inverse_dynamics',
                ],
            ),
        ],
    )
    spinner.add(replay)
    try:
        wait_for(lambda: len(forces) >= 2 * frames, TIMEOUT, 'two passes of muscle forces')
    finally:
        spinner.stop()
        for node in (replay, dynamics, muscles, listener):
            node.destroy_node()
    times = np.array([stamp(m) for m in forces]).reshape(2, frames)
    np.testing.assert_array_equal(times[1], times[0])
    assert times[0, 0] == pytest.approx(
        read_table(folder / 'subject01_walk1_Kinematics.sto').times[0]
    )
    assert muscles.dropped_frames == 0
    assert [m.status for m in forces] == ['solved'] * 2 * frames
    np.testing.assert_allclose(
        [m.force for m in forces[frames:]], [m.force for m in forces[:frames]], atol=1e-6
    )


def test_inverse_kinematics_starts_each_pass_afresh(ros_context: object, data: Path) -> None:
    """The walk's first 20 marker frames twice: no derivative window across the jump back, the
    second pass's 12 frames (a window of 9) as the first's."""
    folder = data / 'opensim' / 'gait2392_id'
    times, rate, markers = read_trc(folder / 'subject01_walk1.trc')
    frames, window = 20, 9
    model = folder / 'OutputReference' / 'subject01_simbody.osim'
    once = marker_frames(times[:frames], rate, markers.labels, markers.positions[:frames])
    received = run_ik_node(
        ros_context,
        [Parameter('model', value=str(model)), Parameter('window', value=window)],
        once + once,
        window=window,
        passes=2,
    )
    published = frames - window + 1
    first, second = received[:published], received[published : 2 * published]
    assert [stamp(m) for m in second] == [stamp(m) for m in first]
    for again, message in zip(second, first, strict=True):
        np.testing.assert_array_equal(again.position, message.position)
        np.testing.assert_array_equal(again.acceleration, message.acceleration)
        assert again.valid == message.valid
