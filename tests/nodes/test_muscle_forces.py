"""The muscle-force node on gait2392's SO trial: real messages in, the core's solution out."""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

import numpy as np
import pytest
from conftest import Spinner, wait_for
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from kinestream.core.capture.opensim_files import read_table
from kinestream.core.model.actuators import read_actuators
from kinestream.core.model.external_loads import read_external_loads
from kinestream.core.model.multibody import build_multibody
from kinestream.core.model.osim import read_osim
from kinestream.core.muscles.music.build import build_database
from kinestream.core.muscles.music.recruiter import Music
from kinestream.core.muscles.paths import MusclePaths, read_muscles
from kinestream.core.muscles.recruitment.optimization import StaticOptimization
from kinestream.core.muscles.recruitment.solution import SolverStatus
from kinestream.core.muscles.so_tool import run_static_optimization
from kinestream.nodes.joint_messages import joint_kinematics, joint_state
from kinestream.nodes.muscle_forces import MuscleForcesNode
from kinestream_msgs.msg import JointKinematics, MuscleForces

if TYPE_CHECKING:
    from pathlib import Path

TIMEOUT = 60.0
FRAMES = 30
MUSIC_DENSITY = (2, 2)
QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


@pytest.fixture(scope='module')
def trial(data: Path):
    folder = data / 'opensim' / 'gait2392_so'
    model = folder / 'subject01_simbody_adjusted_StaticOp.osim'
    actuators = folder / 'gait2392_SO_weak_Residual_Actuators.xml'
    multibody = build_multibody(read_osim(model))
    optimization = StaticOptimization(
        MusclePaths(multibody, read_muscles(model)), read_actuators(actuators)
    )
    recruit = functools.partial(
        run_static_optimization,
        table=read_table(folder / 'subject01_walk1_Kinematics.sto'),
        loads=read_external_loads(folder / 'foot_floor_loads.xml'),
        step_interval=10,
        end=0.5 + (FRAMES - 1) * 0.01,
    )
    return model, actuators, multibody, optimization, recruit


@pytest.mark.parametrize('method', ['polynomial', 'music'])
def test_muscle_forces_node_publishes_the_core_solution(
    ros_context, trial, method: str, tmp_path: Path
) -> None:
    model, actuators, multibody, optimization, recruit = trial
    parameters = [
        Parameter('model', value=str(model)),
        Parameter('actuators', value=str(actuators)),
        Parameter('method', value=method),
    ]
    if method == 'music':
        database = build_database(optimization, density=MUSIC_DENSITY, cache=tmp_path)
        recruited = recruit(Music(optimization, database))
        parameters += [
            Parameter('k1', value=MUSIC_DENSITY[0]),
            Parameter('k2', value=MUSIC_DENSITY[1]),
            Parameter('music_cache', value=str(tmp_path)),
        ]
    else:
        recruited = recruit(optimization)
    node = MuscleForcesNode(context=ros_context, parameter_overrides=parameters)
    source = Node('muscle_source', context=ros_context)
    received: list[MuscleForces] = []
    source.create_subscription(MuscleForces, 'muscles/forces', received.append, QOS)
    kinematics = source.create_publisher(JointKinematics, 'kinematics/joint_kinematics', QOS)
    torques = source.create_publisher(JointState, 'dynamics/joint_torques', QOS)
    spinner = Spinner(ros_context, [node, source])
    try:
        wait_for(
            lambda: (
                kinematics.get_subscription_count()
                and torques.get_subscription_count()
                and node.count_subscribers('muscles/forces')
            ),
            TIMEOUT,
            'discovery',
        )
        names = multibody.coordinates
        bad = len(recruited.times) // 2
        untrusted = bad + 1  # kinematics flagged not valid: never recruited as if good
        for k, t in enumerate(recruited.times):
            tau = recruited.tau[k].copy()
            if k == bad:
                tau[10] = np.nan
            # torques first for half the frames: the node pairs by stamp, in any order
            messages = [
                (
                    kinematics,
                    joint_kinematics(
                        float(t),
                        'ground',
                        names,
                        (recruited.q[k], recruited.u[k], np.zeros(len(names))),
                        valid=k != untrusted,
                    ),
                ),
                (torques, joint_state(float(t), 'ground', names, effort=tau)),
            ]
            for publisher, message in messages[:: 1 if k % 2 else -1]:
                publisher.publish(message)
        wait_for(lambda: len(received) >= len(recruited.times), TIMEOUT, 'every frame solved')
    finally:
        spinner.stop()
    assert [m.status for m in received].count(SolverStatus.INVALID) == 2
    for k in (bad, untrusted):
        assert received[k].status == SolverStatus.INVALID
        assert np.isnan(received[k].force).all()
    for k, message in enumerate(received):
        assert message.header.stamp.sec + message.header.stamp.nanosec * 1e-9 == pytest.approx(
            recruited.times[k], abs=1e-9
        )
        if k in (bad, untrusted):
            continue
        assert message.status == SolverStatus.SOLVED
        assert message.method == method
        assert list(message.name) == list(node.optimization.names)
        np.testing.assert_allclose(message.force, recruited.forces[k], atol=0.5, rtol=1e-3)
        np.testing.assert_allclose(message.actuator_force, recruited.actuator_forces[k], atol=0.05)
        assert message.solve_time > 0
    assert received[-1].dropped_frames == 0
    print(
        f'\nnode: {np.mean([m.solve_time for m in received]) * 1e3:.2f} ms per frame, '
        f'late {received[-1].late_frames} of {len(received)}'
    )


def test_muscle_forces_node_loses_no_frame_to_a_fast_source(ros_context, trial) -> None:
    """Every kinematic frame first, then every torque (a rate-0 replay ahead of the dynamics).

    The node once kept 200 unpaired frames and dropped older ones: the first
    frames of a longer trial lost their kinematics and were never solved.
    """
    model, actuators, multibody, _, recruit = trial
    recruited = recruit(StaticOptimization(
        MusclePaths(multibody, read_muscles(model)), read_actuators(actuators)
    ))  # fmt: skip
    node = MuscleForcesNode(
        context=ros_context,
        parameter_overrides=[
            Parameter('model', value=str(model)),
            Parameter('actuators', value=str(actuators)),
        ],
    )
    solved = []
    node._gate.publish = lambda _, message: solved.append(message)  # the frames as solved
    names = multibody.coordinates
    frames = 260
    states = [k % len(recruited.times) for k in range(frames)]
    for k, state in enumerate(states):
        motion = (recruited.q[state], recruited.u[state], np.zeros(len(names)))
        node._on_kinematics(joint_kinematics(0.01 * k, 'ground', names, motion))
    for k, state in enumerate(states):
        node._on_torques(joint_state(0.01 * k, 'ground', names, effort=recruited.tau[state]))
    node.destroy_node()
    assert len(solved) == frames
    assert node.dropped_frames == 0
    assert all(m.status == SolverStatus.SOLVED for m in solved)
