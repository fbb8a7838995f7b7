"""CusToM's leg model from its tables, and CusToM-style calibration on the side-step trial."""

from __future__ import annotations

import csv
import logging
import shutil
from typing import TYPE_CHECKING

import numpy as np
import pytest

from kinestream.core.capture.c3d import read_c3d
from kinestream.core.errors import ModelError
from kinestream.core.gait.kinematics import InverseKinematics
from kinestream.core.model.calibration import calibrate_scaled
from kinestream.core.model.custom import SEGMENTS, calibration_axes, custom_leg_model
from kinestream.core.model.multibody import build_multibody

if TYPE_CHECKING:
    from pathlib import Path

    from kinestream.core.model.osim import Marker

HEIGHT, MASS = 1.78, 80.0  # the side-step subject


def markers_of(model) -> list[Marker]:
    return list(model.markers)


def test_custom_model_masses_and_markers(data: Path) -> None:
    folder = data / 'custom'
    model = custom_leg_model(folder, height=HEIGHT, mass=MASS)
    multibody = build_multibody(model)
    with (folder / 'leg_osteoarticular.csv').open() as stream:
        rows = {r['solid']: float(r['mass_fraction_of_body_mass']) for r in csv.DictReader(stream)}
    expected = MASS * (rows['PelvisSacrum'] + 2 * (rows['RThigh'] + rows['RShank'] + rows['RFoot']))
    assert sum(i.mass for i in multibody.model.inertias) == pytest.approx(expected, rel=1e-12)
    assert multibody.nq == 18
    assert len(model.markers) == 20


def test_custom_model_left_is_the_mirror_of_right(data: Path) -> None:
    model = custom_leg_model(data / 'custom', height=HEIGHT, mass=MASS)
    multibody = build_multibody(model)
    names = [m.name for m in model.markers]
    ik = InverseKinematics(multibody, markers_of(model), names)
    q = np.zeros(multibody.nq)
    for joint in (
        'hip_flexion',
        'hip_adduction',
        'hip_rotation',
        'knee_angle',
        'ankle_angle',
        'subtalar_angle',
    ):
        value = np.random.default_rng(len(joint)).uniform(-0.3, 0.3)
        q[multibody.coordinates.index(f'{joint}_r')] = value
        q[multibody.coordinates.index(f'{joint}_l')] = value
    positions, _ = ik.markers_and_jacobian(q)
    for name in names:
        if name.startswith('R'):
            mirrored = positions[names.index('L' + name[1:])] * np.array([1, 1, -1])
            np.testing.assert_allclose(positions[names.index(name)], mirrored, atol=1e-12)


def test_custom_model_bad_table_is_named(data: Path, tmp_path: Path) -> None:
    for name in ('leg_osteoarticular.csv', 'leg_joint_nodes.csv', 'leg_markers.csv'):
        shutil.copy(data / 'custom' / name, tmp_path / name)
    table = tmp_path / 'leg_osteoarticular.csv'
    table.write_text(table.read_text().replace('29 15 30 7 2i 7i', '29 15 x 7 2i 7i'))
    with pytest.raises(ModelError, match=r'leg_osteoarticular\.csv.*RThigh.*\'x\''):
        custom_leg_model(tmp_path, height=HEIGHT, mass=MASS)
    shutil.copy(data / 'custom' / 'leg_osteoarticular.csv', table)
    (tmp_path / 'leg_markers.csv').unlink()
    with pytest.raises(ModelError, match=r'leg_markers\.csv: no such file'):
        custom_leg_model(tmp_path, height=HEIGHT, mass=MASS)


def test_calibration_brings_side_step_residual_under_15_mm(data: Path) -> None:
    logging.disable(logging.WARNING)
    folder = data / 'custom'
    capture = read_c3d(folder / 'ChgtDirection04.c3d')
    axes = calibration_axes(folder)

    def build(scales: dict[str, float]) -> InverseKinematics:
        model = custom_leg_model(folder, height=HEIGHT, mass=MASS, scales=scales)
        return InverseKinematics(build_multibody(model), markers_of(model), capture.markers.labels)

    nominal = build({})
    free = np.stack([axes[name] for name in nominal.used])
    pelvis = [capture.markers.labels.index(n) for n in ('RFWT', 'LFWT', 'RBWT', 'LBWT')]
    q0 = np.zeros(nominal.multibody.nq)
    q0[:3] = np.nanmean(capture.markers.positions[0][pelvis], axis=0)
    result = calibrate_scaled(build, SEGMENTS, capture.markers.positions[::20], q0, free_axes=free)
    logging.disable(logging.NOTSET)
    calibrated = build(result.scales)
    calibrated.set_locations(result.markers.locations)
    whole = calibrated.solve(capture.markers.positions, result.markers.q[0])
    rms_after = float(np.sqrt(np.mean(whole.rms**2)))
    before = nominal.solve(capture.markers.positions, q0)
    rms_before = float(np.sqrt(np.mean(before.rms**2)))
    print(
        f'side-step RMS marker residual: nominal {rms_before * 1e3:.1f} mm, '
        f'calibrated {rms_after * 1e3:.1f} mm'
    )
    assert rms_before > 0.015
    assert rms_after < 0.015
    moved = result.markers.locations - result.markers.nominal
    assert np.all(np.abs(moved) <= 0.05 + 1e-12)
    assert np.all(moved[~free] == 0)
    assert all(0.8 <= s <= 1.2 for s in result.scales.values())
