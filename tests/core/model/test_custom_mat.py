"""CusToM's BiomechanicalModel.mat read as a model, against CusToM's own results on its trial."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pytest
import scipy.io

from kinestream.core.errors import ModelError
from kinestream.core.gait.kinematics import InverseKinematics
from kinestream.core.model.custom_mat import (
    FREE_JOINT,
    from_custom_rows,
    read_custom_model,
    to_custom_rows,
)
from kinestream.core.model.multibody import build_multibody
from kinestream.core.muscles.paths import MusclePaths

if TYPE_CHECKING:
    from pathlib import Path

LEGS = slice(16, 28)  # CusToM's solids RHip_J1 ... LFoot


def load(path: Path, name: str):
    return scipy.io.loadmat(path, squeeze_me=True, struct_as_record=False)[name]


@pytest.fixture(scope='module')
def side_step(data: Path):
    folder = data / 'custom' / 'SideStep_Processed'
    model = read_custom_model(folder / 'BiomechanicalModel.mat')
    trial = folder / 'ChgtDirection04'
    ik = load(trial / 'InverseKinematicsResults.mat', 'InverseKinematicsResults')
    q = from_custom_rows(model, ik.JointCoordinates, ik.FreeJointCoordinates)
    return model, build_multibody(model.osim), q, ik, trial


def test_custom_mat_names_coordinates_after_their_solids(side_step) -> None:
    model, multibody, _, _, _ = side_step
    names = multibody.coordinates
    assert len(names) == 47  # CusToM's reduced coordinates: 44 joints + 5 free, 2 dependent
    for solid in ('RHip_J1', 'RHip_J2', 'RThigh', 'RShank', 'RAnkle_J1', 'RFoot', *FREE_JOINT):
        assert solid in names
    assert 'RGlenohumeral_J3' not in names  # minus RGlenohumeral_J1, as CusToM has it
    assert len(model.muscles) == 82
    assert model.muscles[0].name == 'RGluteusMinimus1'
    assert len(model.osim.markers) == 40
    assert abs(sum(b.mass for b in model.osim.bodies.values()) - 80.0) < 0.5


def test_custom_mat_markers_land_where_custom_reconstructs_them(side_step) -> None:
    """At CusToM's IK, every marker is CusToM's ReconstructionError from the filtered markers."""
    model, multibody, q, ik, trial = side_step
    experimental = load(trial / 'ExperimentalData.mat', 'ExperimentalData')
    labels = [str(m.name) for m in experimental.MarkerPositions]
    markers = list(model.osim.markers)
    solver = InverseKinematics(multibody, markers, labels)
    captured = np.stack([m.position for m in experimental.MarkerPositions], axis=1)
    for frame in range(0, q.shape[0], 10):
        distance = np.linalg.norm(
            solver.marker_positions(q[frame]) - captured[frame, solver.columns], axis=1
        )
        expected = ik.ReconstructionError[[labels.index(n) for n in solver.used], frame]
        np.testing.assert_allclose(distance, expected, atol=1e-9)


def test_custom_mat_muscle_lengths_and_lever_arms_are_customs(side_step) -> None:
    model, multibody, q, _, trial = side_step
    results = load(trial / 'MuscleForcesComputationResults.mat', 'MuscleForcesComputationResults')
    paths = MusclePaths(multibody, model.muscles)
    index = {c: j for j, c in enumerate(multibody.coordinates)}
    legs = [index[name] for name in model.solids[LEGS]]
    worst_length = worst_arm = 0.0
    for frame in range(0, q.shape[0], 5):
        lengths, arms = paths.frame(q[frame])
        worst_length = max(worst_length, np.abs(lengths - results.MuscleLengths[:, frame]).max())
        theirs = results.MuscleLeverArm[LEGS, :, frame].T  # (muscles, leg joints)
        worst_arm = max(worst_arm, np.abs(arms[:, legs] - theirs).max())
    print(f'\nlargest difference: lengths {worst_length:.2e} m, lever arms {worst_arm:.2e} m')
    assert worst_length < 1e-9
    assert worst_arm < 1e-3  # m: the target is 1 mm RMS


def test_custom_mat_rows_round_trip(side_step) -> None:
    model, _, q, ik, _ = side_step
    joints, free = to_custom_rows(model, q)
    np.testing.assert_array_equal(free, ik.FreeJointCoordinates)
    np.testing.assert_allclose(joints, ik.JointCoordinates, atol=1e-15)


def test_custom_mat_not_a_model_is_named(tmp_path: Path) -> None:
    other = tmp_path / 'other.mat'
    scipy.io.savemat(other, {'Settings': {'Size': 1.78}})
    with pytest.raises(ModelError, match=r'other\.mat: not a CusToM model: no variable'):
        read_custom_model(other)
    broken = tmp_path / 'broken.mat'
    scipy.io.savemat(broken, {'BiomechanicalModel': {'Markers': [], 'Muscles': []}})
    with pytest.raises(ModelError, match=r'broken\.mat.*no field BiomechanicalModel\.Osteo'):
        read_custom_model(broken)
    text = tmp_path / 'text.mat'
    text.write_text('not matlab')
    with pytest.raises(ModelError, match=r'text\.mat: not a MATLAB \.mat file'):
        read_custom_model(text)
