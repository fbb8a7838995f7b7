"""What the graph streams equals what the offline tools compute on the same settings.

Each pipeline runs as a user runs it (launch script, node processes, a
recording); the recording is then compared frame for frame with the offline
tool of :mod:`kinestream.core` on the same files and settings, and with
OpenSim's own results where the data have them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pytest
from conftest import run_script as launch

from kinestream.core.bag.reader import read_decoded
from kinestream.core.capture.c3d import read_c3d
from kinestream.core.capture.opensim_files import read_table
from kinestream.core.gait.capture_tool import run_capture_dynamics
from kinestream.core.model.external_loads import read_external_loads
from kinestream.core.model.ik_setup import model_inverse_kinematics
from kinestream.core.model.loading import ModelSettings, load_model
from kinestream.core.muscles.recruitment.criteria import PolynomialCriterion
from kinestream.core.muscles.so_tool import load_static_optimization, run_static_optimization

if TYPE_CHECKING:
    from pathlib import Path

RELATIVE = 1e-6  # of each column's peak
#: the graph as node processes, and all of it in one process (--one-process)
PROCESSES = pytest.mark.parametrize(
    'processes', [(), ('--one-process',)], ids=['node_processes', 'one_process']
)
TIMEOUT = 300.0  # s


def stamp(message: object) -> float:
    header = message.header  # type: ignore[attr-defined]
    return float(header.stamp.sec + header.stamp.nanosec * 1e-9)


def assert_equal_columns(streamed: np.ndarray, offline: np.ndarray, what: str) -> None:
    """Every column of (F, C) ``streamed`` within RELATIVE of ``offline``'s peak."""
    peaks = np.abs(offline).max(axis=0)
    error = np.abs(streamed - offline)
    worst = int(np.argmax((error / np.maximum(peaks, 1e-12)).max(axis=0)))
    assert (error <= RELATIVE * peaks + 1e-9).all(), (
        f'{what}: column {worst} differs by {error[:, worst].max():.3g} (peak {peaks[worst]:.3g})'
    )


@PROCESSES
def test_static_optimization_streamed_equals_offline_and_opensim(
    tmp_path: Path, data: Path, processes: tuple[str, ...]
) -> None:
    """gait2392's SO trial through the graph with foot_floor_loads.xml as it is."""
    folder = data / 'opensim' / 'gait2392_so'
    model = folder / 'subject01_simbody_adjusted_StaticOp.osim'
    actuators = folder / 'gait2392_SO_weak_Residual_Actuators.xml'
    coordinates = folder / 'subject01_walk1_Kinematics.sto'
    loads = folder / 'foot_floor_loads.xml'
    bag = tmp_path / 'so'
    result = launch(
        'gait_pipeline.py',
        *('--model', str(model), '--coordinates', str(coordinates)),
        *('--grf', str(folder / 'subject01_walk1_grf.mot'), '--loads', str(loads)),
        *('--actuators', str(actuators), '--muscles', 'polynomial', '--p', '2'),
        *('--cutoff', '0', '--rate', '0', '--record', str(bag)),
        *processes,
        timeout=TIMEOUT,
    )
    assert result.returncode == 0, result.stderr
    assert 'without ground reactions' not in result.stderr
    muscles = [m for _, _, m in read_decoded(bag, topics=['/muscles/forces'])]
    torques = [m for _, _, m in read_decoded(bag, topics=['/dynamics/joint_torques'])]
    table = read_table(coordinates)
    assert len(muscles) == len(torques) == len(table.times)
    optimization = load_static_optimization(
        ModelSettings(str(model)), actuators=str(actuators), criterion=PolynomialCriterion(2.0)
    )
    offline = run_static_optimization(
        optimization,
        table,
        read_external_loads(loads),
        step_interval=10,
        interpolation='linear',
    )
    by_stamp = {round(stamp(m), 6): m for m in muscles}
    streamed = [by_stamp[round(float(t), 6)] for t in offline.times]
    torque_by_stamp = {round(stamp(m), 6): m for m in torques}
    tau = np.stack([torque_by_stamp[round(float(t), 6)].effort for t in offline.times])
    assert_equal_columns(tau, offline.tau, 'joint torques')
    assert [m.status for m in streamed] == list(offline.status)
    forces = np.stack([m.force for m in streamed])
    assert_equal_columns(forces, offline.forces, 'muscle forces')
    assert_equal_columns(
        np.stack([m.actuator_force for m in streamed]), offline.actuator_forces, 'residuals'
    )
    # against OpenSim's own static optimisation of the same files
    reference = read_table(
        folder
        / 'OutputReference'
        / 'ResultsStaticOptimization'
        / 'subject01_StaticOptimization_force.sto'
    )
    np.testing.assert_allclose(reference.times, offline.times, atol=1e-6)
    names = list(streamed[0].name)
    expected = np.stack([reference.column(n) for n in names], axis=1)
    peaks = np.abs(expected).max(axis=0)
    rms = np.sqrt(np.mean((forces - expected) ** 2, axis=0))
    within = rms <= 0.05 * peaks
    print(
        f'\n{within.sum()} of {len(names)} muscles within 5% of their peak (RMS) through the '
        f'graph; worst {names[int(np.argmax(rms / peaks))]} {np.max(rms / peaks):.1%}'
    )
    assert within.all()  # the issue asks for 90%; every one of them is


@PROCESSES
def test_side_step_streamed_equals_offline(
    tmp_path: Path, data: Path, processes: tuple[str, ...]
) -> None:
    """ChgtDirection04 through calibration, IK and ID nodes, against the same steps offline."""
    tables = data / 'custom'
    capture_file = tables / 'ChgtDirection04.c3d'
    bag = tmp_path / 'side_step'
    result = launch(
        'gait_pipeline.py',
        *('--c3d', str(capture_file), '--model', 'custom', '--tables', str(tables)),
        *('--height', '1.78', '--mass', '80', '--plates', '1=LFoot,2=RFoot'),
        *('--rate', '0', '--record', str(bag)),
        *processes,
        timeout=TIMEOUT,
    )
    assert result.returncode == 0, result.stderr
    osim = load_model(
        ModelSettings(
            'custom',
            tables=tables,
            height=1.78,
            mass=80.0,
            calibration=tmp_path / 'side_step.calibration.json',
        )
    )
    capture = read_c3d(capture_file)
    offline = run_capture_dynamics(
        model_inverse_kinematics(osim, capture.markers.labels),
        capture,
        {'1': 'LFoot', '2': 'RFoot'},
        window=9,
    )
    kinematics = [m for _, _, m in read_decoded(bag, topics=['/kinematics/joint_kinematics'])]
    torques = [m for _, _, m in read_decoded(bag, topics=['/dynamics/joint_torques'])]
    assert len(kinematics) == len(torques) == len(offline.kinematics.times) == 203 - 8
    np.testing.assert_allclose([stamp(m) for m in torques], offline.kinematics.times, atol=1e-9)
    assert [m.valid for m in kinematics] == list(offline.kinematics.valid)
    assert all(m.valid for m in kinematics)  # every frame of this trial is trusted
    for field, expected in (
        ('position', offline.kinematics.q),
        ('velocity', offline.kinematics.u),
        ('acceleration', offline.kinematics.udot),
    ):
        assert_equal_columns(np.stack([getattr(m, field) for m in kinematics]), expected, field)
    tau = np.stack([m.effort for m in torques])
    assert_equal_columns(tau, offline.tau, 'joint torques')
    # the first frames are no worse than the steady state: the start-up transient is gone
    difference = np.abs(tau - offline.tau)
    steady = difference[len(tau) // 2 :].max(axis=0)
    first = difference[:5].max(axis=0)
    names = list(torques[0].name)
    print('\nstreamed - offline, largest |difference| (N m or N): first 5 frames, steady state')
    for k, name in enumerate(names):
        print(f'  {name:<18} {first[k]:10.2e} {steady[k]:10.2e}')
    peaks = np.abs(offline.tau).max(axis=0)
    assert (first <= np.maximum(steady, RELATIVE * peaks)).all()
    # and the first published frame is on the trajectory: no start-up spike in the torques
    steps = np.abs(np.diff(tau, axis=0))
    assert (steps[0] <= 5 * np.median(steps, axis=0) + 1e-3 * peaks).all()
