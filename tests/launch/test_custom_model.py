"""CusToM's own model through the graph, against the offline tools and the legs-only model."""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING

import numpy as np
import pytest
from conftest import run_script as launch

from kinestream.core.bag.reader import read_decoded
from kinestream.core.capture.c3d import read_c3d
from kinestream.core.gait.capture_tool import run_capture_dynamics
from kinestream.core.gait.custom_tool import (
    custom_kinematics,
    custom_plate_loads,
    leg_coordinates,
    read_custom_settings,
)
from kinestream.core.gait.dynamics import inverse_dynamics
from kinestream.core.model.custom import custom_leg_model
from kinestream.core.model.custom_mat import read_custom_model
from kinestream.core.model.ik_setup import model_inverse_kinematics

if TYPE_CHECKING:
    from pathlib import Path

TIMEOUT = 300.0  # s
PLATES = {'1': 'LFoot', '2': 'RFoot'}


def recorded(bag: Path, topic: str) -> list:
    return [m for _, _, m in read_decoded(bag, topics=[topic])]


def side_step(data: Path, bag: Path, *model: str) -> str:
    """The side step through the graph to the muscles (p = 3), against CusToM's results."""
    result = launch(
        'gait_pipeline.py',
        *('--c3d', str(data / 'custom' / 'ChgtDirection04.c3d'), *model),
        *('--plates', '1=LFoot,2=RFoot', '--muscles', 'polynomial', '--p', '3'),
        *('--rate', '0', '--record', str(bag)),
        *('--custom-results', str(data / 'custom' / 'SideStep_Processed' / 'ChgtDirection04')),
        timeout=TIMEOUT,
    )
    assert result.returncode == 0, result.stderr
    assert "against CusToM's results" in result.stdout
    return result.stdout


@pytest.fixture(scope='module')
def customs(tmp_path_factory: pytest.TempPathFactory, data: Path):
    """The run on CusToM's model: the bag, the model, the capture."""
    folder = data / 'custom' / 'SideStep_Processed'
    bag = tmp_path_factory.mktemp('custom') / 'side_step'
    side_step(data, bag, '--model', str(folder / 'BiomechanicalModel.mat'))
    logging.disable(logging.WARNING)
    capture = read_c3d(data / 'custom' / 'ChgtDirection04.c3d')
    logging.disable(logging.NOTSET)
    return bag, read_custom_model(folder / 'BiomechanicalModel.mat'), capture


def rms_of_peak(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(C,) RMS of a - b (F, C) per column, as a fraction of b's peak."""
    return np.sqrt(np.mean((a - b) ** 2, axis=0)) / np.abs(b).max(axis=0)


def test_custom_model_streamed_equals_offline(customs, data: Path) -> None:
    """The graph equals the offline capture tool frame for frame; against CusToM's way, printed."""
    bag, model, capture = customs
    ik = model_inverse_kinematics(model.osim, capture.markers.labels)
    offline = run_capture_dynamics(ik, capture, PLATES)
    torques = recorded(bag, '/dynamics/joint_torques')
    assert len(torques) == len(offline.kinematics.times) == 203 - 8
    tau = np.stack([m.effort for m in torques])
    peaks = np.abs(offline.tau).max(axis=0)
    assert (np.abs(tau - offline.tau) <= 1e-6 * peaks + 1e-9).all()
    muscles = recorded(bag, '/muscles/forces')
    assert len(muscles) == len(torques)
    assert {m.status for m in muscles} <= {'solved', 'overflow'}
    # the causal graph against CusToM's way offline (zero-phase filters, the plates filtered)
    settings = read_custom_settings(
        data / 'custom' / 'SideStep_Processed' / 'AnalysisParameters.mat'
    )
    zero_phase = custom_kinematics(ik, capture, settings)
    reference = inverse_dynamics(
        ik.multibody,
        zero_phase.q,
        zero_phase.u,
        zero_phase.udot,
        custom_plate_loads(capture, settings),
    )
    rows = np.searchsorted(capture.frame_times, offline.kinematics.times - 1e-6)
    legs = [ik.multibody.coordinates.index(n) for n, _ in leg_coordinates(model, model.osim)]
    spread = rms_of_peak(tau[:, legs], reference[rows][:, legs])
    print("\nleg torques, causal graph against CusToM's zero-phase way (RMS / peak):")
    print(
        '  '
        + ', '.join(
            f'{model.osim.coordinates[j].name} {s:.0%}' for j, s in zip(legs, spread, strict=True)
        )
    )
    assert np.isfinite(spread).all()


def test_custom_model_legs_only_shortcut_costs(customs, data: Path, tmp_path: Path) -> None:
    """The legs-only model of the tables on the same capture, against CusToM's model, per joint."""
    bag, model, _ = customs
    legs_bag = tmp_path / 'legs'
    side_step(
        data,
        legs_bag,
        *('--model', 'custom', '--tables', str(data / 'custom'), '--height', '1.78'),
        *('--mass', '80'),
    )
    ours = {
        np.round(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, 6): m
        for m in recorded(bag, '/dynamics/joint_torques')
    }
    shortcut = recorded(legs_bag, '/dynamics/joint_torques')
    stamps = [np.round(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, 6) for m in shortcut]
    assert stamps == list(ours)
    legs_model = custom_leg_model(data / 'custom', height=1.78, mass=80.0)
    pairs = leg_coordinates(model, legs_model)
    names = list(shortcut[0].name)
    theirs_names = list(next(iter(ours.values())).name)
    short = np.stack([[sign * m.effort[names.index(n)] for n, sign in pairs] for m in shortcut])
    full = np.stack(
        [[ours[t].effort[theirs_names.index(s)] for s in model.solids[16:28]] for t in stamps]
    )
    spread = rms_of_peak(short, full)
    correlation = [float(np.corrcoef(short[:, k], full[:, k])[0, 1]) for k in range(len(pairs))]
    print("\nlegs-only model against CusToM's, leg torques (RMS / peak, correlation):")
    for solid, s, r in zip(model.solids[16:28], spread, correlation, strict=True):
        print(f'  {solid:<10} {s:6.0%} {r:6.2f}')
    # the same joints, axes, signs and plates: every leg torque follows CusToM's model's (the
    # subtalar's did not while the legs-only model turned the foot before its subtalar axis)
    assert min(correlation) > 0.7
