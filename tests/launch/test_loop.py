"""``kinestream gait --loop`` as a user runs it: a live graph, every pass solved as the first."""

from __future__ import annotations

import signal
import subprocess
import sys
from typing import TYPE_CHECKING

import numpy as np
import pytest
from conftest import Spinner, wait_for
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from kinestream.core.capture.opensim_files import read_table, read_trc
from kinestream.core.gait.id_tool import run_inverse_dynamics
from kinestream.core.model.external_loads import read_external_loads
from kinestream.core.model.multibody import build_multibody
from kinestream.core.model.osim import read_osim

if TYPE_CHECKING:
    from pathlib import Path

TIMEOUT = 120.0  # s
QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
WINDOW = 9  # the IK node's derivative window (gait_pipeline's default)


def stamp(message: JointState) -> float:
    return message.header.stamp.sec + message.header.stamp.nanosec * 1e-9


def complete_passes(messages: list[JointState]) -> list[list[JointState]]:
    """The passes seen from their first frame to their last: those between two jumps back."""
    runs: list[list[JointState]] = [[]]
    for message in messages:
        if runs[-1] and stamp(message) <= stamp(runs[-1][-1]):
            runs.append([])
        runs[-1].append(message)
    return runs[1:-1]


@pytest.mark.parametrize('source', ['coordinates', 'trc'])
def test_cli_gait_loop_solves_every_pass_until_ctrl_c(
    ros_context: object, data: Path, tmp_path: Path, source: str
) -> None:
    folder = data / 'opensim' / 'gait2392_id'
    model = folder / 'OutputReference' / 'subject01_simbody.osim'
    inputs = (
        ['--coordinates', str(folder / 'subject01_walk1_ik.mot'), '--rate', '2']
        if source == 'coordinates'
        else ['--trc', str(folder / 'subject01_walk1.trc'), '--rate', '1']
    )
    listener = Node('loop_viewer', context=ros_context)
    torques: list[JointState] = []
    listener.create_subscription(JointState, '/dynamics/joint_torques', torques.append, QOS)
    spinner = Spinner(ros_context, [listener])
    log = tmp_path / 'gait.log'
    with log.open('w') as output:
        graph = subprocess.Popen(
            [sys.executable, '-m', 'kinestream.launch.cli', 'gait', '--model', str(model),
             *inputs, '--grf', str(folder / 'subject01_walk1_grf.mot'),
             '--loads', str(folder / 'subject01_walk1_grf.xml'), '--loop'],
            stdout=output, stderr=subprocess.STDOUT,
        )  # fmt: skip
        try:
            wait_for(
                lambda: graph.poll() is not None or len(complete_passes(torques)) >= 2,
                TIMEOUT,
                'two whole passes',
            )
            assert graph.poll() is None, log.read_text()  # (the loop was once refused)
            graph.send_signal(signal.SIGINT)  # Ctrl-C: the only way a loop ends
            assert graph.wait(30) == 130
        finally:
            spinner.stop()
            listener.destroy_node()
            if graph.poll() is None:
                graph.kill()
    text = log.read_text()
    assert 'Traceback' not in text
    assert 'stamps went back' in text  # the nodes said each new pass
    first, second = complete_passes(torques)[:2]
    if source == 'trc':
        times = read_trc(folder / 'subject01_walk1.trc')[0]
        lag = (WINDOW - 1) // 2
        np.testing.assert_allclose([stamp(m) for m in first], times[lag:-lag], atol=1e-9)
    else:
        multibody = build_multibody(read_osim(model))
        times, expected = run_inverse_dynamics(
            multibody,
            read_table(folder / 'subject01_walk1_ik.mot'),
            read_external_loads(folder / 'subject01_walk1_grf.xml'),
            interpolation='linear',
        )
        streamed = np.array([stamp(m) for m in first])
        rows = np.searchsorted(times, streamed - 1e-6)  # the tool's rows of the file's frames
        np.testing.assert_allclose(times[rows], streamed, atol=1e-9)
        assert len(rows) == len(read_table(folder / 'subject01_walk1_ik.mot').times)
        # with their ground reactions, as the offline tool computes them (on the second too)
        peaks = np.abs(expected[rows]).max(axis=0)
        tau = np.stack([m.effort for m in second])
        assert (np.abs(tau - expected[rows]) <= 1e-6 * peaks).all()
    assert [stamp(m) for m in second] == [stamp(m) for m in first]
    np.testing.assert_array_equal([m.effort for m in second], [m.effort for m in first])


def test_cli_gait_loop_refuses_what_needs_a_recording(data: Path) -> None:
    folder = data / 'opensim' / 'gait2392_id'
    result = subprocess.run(
        [sys.executable, '-m', 'kinestream.launch.cli', 'gait',
         '--model', str(folder / 'OutputReference' / 'subject01_simbody.osim'),
         '--coordinates', str(folder / 'subject01_walk1_ik.mot'),
         '--grf', str(folder / 'subject01_walk1_grf.mot'),
         '--loads', str(folder / 'subject01_walk1_grf.xml'), '--loop',
         '--compare', str(data / 'opensim' / 'opensim_run_inverse_dynamics.sto')],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert result.returncode == 2
    assert '--compare needs --record (a loop records nothing)' in result.stderr
