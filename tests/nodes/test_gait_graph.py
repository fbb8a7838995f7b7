"""Coordinates replay -> inverse dynamics -> recorder in one process, on subject01 walk1."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pytest
from conftest import Spinner, wait_for
from rclpy.parameter import Parameter
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from kinestream.core.capture.opensim_files import read_table
from kinestream.core.gait.id_tool import run_inverse_dynamics
from kinestream.core.model.external_loads import read_external_loads
from kinestream.nodes.coordinates_replay import CoordinateReplay
from kinestream.nodes.inverse_dynamics import InverseDynamicsNode
from kinestream.nodes.recorder import Recorder

if TYPE_CHECKING:
    from pathlib import Path

TIMEOUT = 60.0
FRAMES = 211  # subject01_walk1_ik.mot: 0.5 to 4.0 s at 60 Hz; its GRF ends at 2.5 s


def stamp(message) -> float:
    return message.header.stamp.sec + message.header.stamp.nanosec * 1e-9


@pytest.fixture(scope='module')
def recorded(tmp_path_factory: pytest.TempPathFactory, data: Path):
    import rclpy  # noqa: PLC0415
    from rclpy.context import Context  # noqa: PLC0415

    folder = data / 'opensim' / 'gait2392_id'
    model = folder / 'OutputReference' / 'subject01_simbody.osim'
    bag = tmp_path_factory.mktemp('gait') / 'bag'
    context = Context()
    rclpy.init(context=context)
    recorder = Recorder(
        context=context,
        parameter_overrides=[
            Parameter('output', value=str(bag)),
            Parameter(
                'topics',
                value=[
                    '/kinematics/joint_kinematics',
                    '/mocap/force_plates',
                    '/dynamics/joint_torques',
                    '/dynamics/residuals',
                ],
            ),
        ],
    )
    dynamics = InverseDynamicsNode(
        context=context,
        parameter_overrides=[
            Parameter('model', value=str(model)),
            Parameter('loads', value=str(folder / 'subject01_walk1_grf.xml')),
        ],
    )
    spinner = Spinner(context, [recorder, dynamics])
    replay = CoordinateReplay(
        context=context,
        parameter_overrides=[
            Parameter('file', value=str(folder / 'subject01_walk1_ik.mot')),
            Parameter('model', value=str(model)),
            Parameter('grf', value=str(folder / 'subject01_walk1_grf.mot')),
            Parameter('loads', value=str(folder / 'subject01_walk1_grf.xml')),
            Parameter('rate', value=0.0),
            Parameter('wait_for_subscribers', value=2),
            Parameter('wait_topics', value=['/kinematics/joint_kinematics', '/mocap/force_plates']),
        ],
    )
    spinner.add(replay)
    wait_for(
        lambda: recorder.counts.get('/dynamics/joint_torques', 0) >= FRAMES, TIMEOUT, 'torques'
    )
    recorder.close()
    spinner.stop()
    for node in (replay, dynamics, recorder):
        node.destroy_node()
    rclpy.try_shutdown(context=context)
    messages: dict[str, list] = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_KILTED)) as reader:
        for connection, _, raw in reader.messages():
            messages.setdefault(connection.topic, []).append(
                reader.deserialize(raw, connection.msgtype)
            )
    return dynamics, messages, folder


def test_gait_graph_torques_equal_the_offline_tool(recorded) -> None:
    """Streamed frame for frame as the ID tool computes them offline, on the same settings."""
    dynamics, messages, folder = recorded
    torques = messages['/dynamics/joint_torques']
    assert len(torques) == len(messages['/kinematics/joint_kinematics']) == FRAMES
    assert {p.name for frame in messages['/mocap/force_plates'] for p in frame.plates} == {
        'ExternalForce_1',
        'ExternalForce_2',
    }
    times, expected = run_inverse_dynamics(
        dynamics.multibody,
        read_table(folder / 'subject01_walk1_ik.mot'),
        read_external_loads(folder / 'subject01_walk1_grf.xml'),
        interpolation='linear',
    )
    streamed = np.array([stamp(m) for m in torques])
    rows = np.searchsorted(times, streamed - 1e-6)
    np.testing.assert_allclose(times[rows], streamed, atol=1e-9)
    tau = np.stack([m.effort for m in torques])
    peaks = np.abs(expected[rows]).max(axis=0)
    assert (np.abs(tau - expected[rows]) <= 1e-6 * peaks).all()
    # every frame the GRF file covers has its ground reactions; the others are flagged
    grf = read_table(folder / 'subject01_walk1_grf.mot')
    assert dynamics.frames_without_plates == int((streamed > grf.times[-1]).sum()) == 90


def test_gait_graph_agrees_with_opensim(recorded, data: Path) -> None:
    """The streamed torques (linear interpolation of the GRF) within 0.01 N m of OpenSim 4.6's."""
    dynamics, messages, _ = recorded
    reference = read_table(data / 'opensim' / 'opensim_run_inverse_dynamics.sto')
    torques = messages['/dynamics/joint_torques']
    times = np.array([stamp(m) for m in torques])
    tau = np.stack([m.effort for m in torques])
    rows = [int(np.argmin(np.abs(reference.times - t))) for t in times]
    matched = np.abs(reference.times[rows] - times) < 1e-4
    assert matched.sum() >= 60
    multibody = dynamics.multibody
    for i, name in enumerate(multibody.coordinates):
        column = f'{name}_moment' if multibody.rotational[i] else f'{name}_force'
        error = tau[matched, i] - reference.column(column)[np.array(rows)[matched]]
        assert np.abs(error).max() < 0.01, name  # N m (N): its spline, our linear interpolation
    residuals = messages['/dynamics/residuals'][0]
    assert list(residuals.name) == [
        'pelvis_tilt',
        'pelvis_list',
        'pelvis_rotation',
        'pelvis_tx',
        'pelvis_ty',
        'pelvis_tz',
    ]


def walk_dynamics(context, folder: Path, *extra: Parameter):
    """An ID node on subject01 walk1 with its loads file, and a listener of its torques."""
    from rclpy.node import Node  # noqa: PLC0415
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: PLC0415
    from sensor_msgs.msg import JointState  # noqa: PLC0415

    dynamics = InverseDynamicsNode(
        context=context,
        parameter_overrides=[
            Parameter('model', value=str(folder / 'OutputReference' / 'subject01_simbody.osim')),
            Parameter('loads', value=str(folder / 'subject01_walk1_grf.xml')),
            *extra,
        ],
    )
    listener = Node('torque_listener', context=context)
    torques: list[JointState] = []
    qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
    listener.create_subscription(JointState, '/dynamics/joint_torques', torques.append, qos)
    return dynamics, listener, torques


def test_gait_graph_silent_plates_solve_without_ground_reactions(ros_context, data: Path) -> None:
    """No plate stream at all: after plate_timeout the frames are solved without GRF, none lost."""
    import time  # noqa: PLC0415

    folder = data / 'opensim' / 'gait2392_id'
    model = folder / 'OutputReference' / 'subject01_simbody.osim'
    dynamics, listener, torques = walk_dynamics(
        ros_context, folder, Parameter('plate_timeout', value=0.3)
    )
    created = time.monotonic()
    spinner = Spinner(ros_context, [dynamics, listener])
    # the node idles longer than plate_timeout first: its frames must still wait on their own
    # (it once took the idle time for plate silence and solved the first frames at once)
    wait_for(lambda: time.monotonic() - created > 0.6, TIMEOUT, 'the node idle for 0.6 s')
    replay = CoordinateReplay(
        context=ros_context,
        parameter_overrides=[
            Parameter('file', value=str(folder / 'subject01_walk1_ik.mot')),
            Parameter('model', value=str(model)),
            Parameter('rate', value=0.0),
            Parameter('last_frame', value=19),
            Parameter('wait_for_subscribers', value=1),
            Parameter('wait_topics', value=['/kinematics/joint_kinematics']),
        ],
    )
    spinner.add(replay)
    started = time.monotonic()
    try:
        wait_for(lambda: len(torques) == 20, TIMEOUT, '20 torque frames')
    finally:
        spinner.stop()
        for node in (replay, dynamics, listener):
            node.destroy_node()
    assert time.monotonic() - started >= 0.3  # they waited for the plates first
    assert dynamics.frames_without_plates == 20
    assert all(np.isfinite(m.effort).all() for m in torques)


def test_gait_graph_invalid_kinematics_give_flagged_nan_torques(ros_context, data: Path) -> None:
    """A frame whose derivatives are not to be trusted is never solved as if it were good."""
    from diagnostic_msgs.msg import DiagnosticArray  # noqa: PLC0415
    from rclpy.node import Node  # noqa: PLC0415
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: PLC0415
    from sensor_msgs.msg import JointState  # noqa: PLC0415

    from kinestream.nodes.joint_messages import joint_kinematics  # noqa: PLC0415
    from kinestream_msgs.msg import JointKinematics  # noqa: PLC0415

    folder = data / 'opensim' / 'gait2392_id'
    dynamics = InverseDynamicsNode(
        context=ros_context,
        parameter_overrides=[
            Parameter('model', value=str(folder / 'OutputReference' / 'subject01_simbody.osim')),
            Parameter('use_plates', value=False),
            Parameter('diagnostics_period', value=0.05),
        ],
    )
    qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
    client = Node('invalid_source', context=ros_context)
    torques: list[JointState] = []
    diagnostics: list[DiagnosticArray] = []
    client.create_subscription(JointState, '/dynamics/joint_torques', torques.append, qos)
    client.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, qos)
    publisher = client.create_publisher(JointKinematics, '/kinematics/joint_kinematics', qos)
    spinner = Spinner(ros_context, [dynamics, client])
    names = dynamics.multibody.coordinates
    zeros = np.zeros(len(names))
    try:
        wait_for(lambda: publisher.get_subscription_count() >= 1, TIMEOUT, 'discovery')
        for k, valid in enumerate((True, False, True)):
            message = joint_kinematics(
                0.01 * k, 'ground', names, (zeros, zeros, zeros), valid=valid
            )
            publisher.publish(message)
        wait_for(lambda: len(torques) == 3, TIMEOUT, 'three torque frames')
        wait_for(lambda: any(d.status[0].level == b'\x01' for d in diagnostics), TIMEOUT, 'a WARN')
    finally:
        spinner.stop()
        dynamics.destroy_node()
        client.destroy_node()
    assert np.isfinite(torques[0].effort).all()
    assert np.isnan(torques[1].effort).all()
    assert np.isfinite(torques[2].effort).all()
    assert dynamics.invalid_frames == 1
    warning = next(d.status[0] for d in diagnostics if d.status[0].level == b'\x01')
    assert warning.name == 'kinestream/inverse_dynamics'
    assert '1 invalid kinematic frames' in warning.message


def test_gait_graph_plates_streamed_without_the_loads_file(ros_context, data: Path) -> None:
    """A replay given only the GRF table (as older bags hold it): its column groups stand in."""
    folder = data / 'opensim' / 'gait2392_id'
    model = folder / 'OutputReference' / 'subject01_simbody.osim'
    dynamics, listener, torques = walk_dynamics(ros_context, folder)
    spinner = Spinner(ros_context, [dynamics, listener])
    replay = CoordinateReplay(
        context=ros_context,
        parameter_overrides=[
            Parameter('file', value=str(folder / 'subject01_walk1_ik.mot')),
            Parameter('model', value=str(model)),
            Parameter('grf', value=str(folder / 'subject01_walk1_grf.mot')),
            Parameter('rate', value=0.0),
            Parameter('last_frame', value=29),
            Parameter('wait_nodes', value=['/kinematics/joint_kinematics=inverse_dynamics']),
        ],
    )
    spinner.add(replay)
    try:
        wait_for(lambda: len(torques) == 30, TIMEOUT, '30 torque frames')
    finally:
        spinner.stop()
        for node in (replay, dynamics, listener):
            node.destroy_node()
    times, expected = run_inverse_dynamics(
        dynamics.multibody,
        read_table(folder / 'subject01_walk1_ik.mot'),
        read_external_loads(folder / 'subject01_walk1_grf.xml'),
        interpolation='linear',
    )
    streamed = np.array([stamp(m) for m in torques])
    rows = np.searchsorted(times, streamed - 1e-6)  # the tool's times include its padding
    np.testing.assert_allclose(times[rows], streamed, atol=1e-9)
    assert dynamics.frames_without_plates == 0
    peaks = np.abs(expected[rows]).max(axis=0)
    assert (np.abs(np.stack([m.effort for m in torques]) - expected[rows]) <= 1e-6 * peaks).all()
