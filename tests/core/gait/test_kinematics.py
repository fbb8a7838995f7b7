"""IK: forward kinematics against OpenSim's marker positions, recovery, bad input, continuity."""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING

import numpy as np
import pytest
from conftest import csv_table as table

from kinestream.core.capture.c3d import read_c3d
from kinestream.core.capture.opensim_files import read_trc
from kinestream.core.errors import ModelError
from kinestream.core.gait.filtering import CausalDifferentiator
from kinestream.core.gait.kinematics import InverseKinematics
from kinestream.core.model.custom import custom_leg_model
from kinestream.core.model.multibody import build_multibody
from kinestream.core.model.osim import Marker, read_osim

if TYPE_CHECKING:
    from pathlib import Path


def model_markers(osim) -> list[Marker]:
    return list(osim.markers)


@pytest.fixture(scope='module')
def so_model(data: Path):
    osim = read_osim(data / 'opensim' / 'gait2392_so' / 'subject01_simbody_adjusted_StaticOp.osim')
    return osim, build_multibody(osim)


def test_kinematics_markers_match_opensim_positions(so_model, data: Path) -> None:
    """Our forward kinematics (Pinocchio, coupled knee) against OpenSim's getLocationInGround."""
    osim, multibody = so_model
    folder = data / 'opensim' / 'reference_geometry'
    q_header, q = table(folder / 'so_trial_coordinates.csv')
    assert q_header[1:] == list(multibody.coordinates)
    p_header, positions = table(folder / 'so_trial_marker_positions.csv')
    names = [h[:-2] for h in p_header[1::3]]
    ik = InverseKinematics(multibody, model_markers(osim), names)
    expected = positions[:, 1:].reshape(len(positions), -1, 3)
    ours = np.stack([ik.marker_positions(frame) for frame in q[:, 1:]])
    # OpenSim's values carry 8 significant digits
    np.testing.assert_allclose(ours, expected[:, ik.columns], atol=2e-7)


def test_kinematics_recovers_coordinates_exactly(so_model, data: Path) -> None:
    osim, multibody = so_model
    folder = data / 'opensim' / 'reference_geometry'
    _, q = table(folder / 'so_trial_coordinates.csv')
    q = q[::10, 1:]
    names = [m.name for m in osim.markers]
    ik = InverseKinematics(multibody, model_markers(osim), names)
    targets = np.stack([ik.markers_and_jacobian(frame)[0] for frame in q])
    result = ik.solve(targets, q[0] + 0.05)
    assert not result.flagged.any()
    # the mtp angles carry no marker: held at their start value, reported
    assert ik.unobservable == ('mtp_angle_r', 'mtp_angle_l')
    seen = ik.observable
    np.testing.assert_allclose(result.q[:, seen], q[:, seen], atol=1e-6)
    assert result.rms.max() < 1e-7


def test_kinematics_occluded_markers_are_dropped_not_propagated(so_model, data: Path) -> None:
    osim, multibody = so_model
    _, q = table(data / 'opensim' / 'reference_geometry' / 'so_trial_coordinates.csv')
    q = q[:20, 1:]
    names = [m.name for m in osim.markers]
    ik = InverseKinematics(multibody, model_markers(osim), names)
    targets = np.stack([ik.markers_and_jacobian(frame)[0] for frame in q])
    targets[5:8, names.index('R.Thigh.Front')] = np.nan
    # every marker of the right foot (calcn_r and toes_r) occluded in frames 10-12
    foot = [i for i, m in enumerate(osim.markers) if m.body in ('calcn_r', 'toes_r')]
    targets[10:13, foot] = np.nan
    result = ik.solve(targets, q[0])
    assert np.isfinite(result.q).all()
    assert not result.flagged[5:8].any()
    np.testing.assert_allclose(result.q[5:8, ik.observable], q[5:8, ik.observable], atol=1e-6)
    assert result.flagged[10:13].all()
    subtalar = multibody.coordinates.index('subtalar_angle_r')
    # the foot's own coordinate is held at its last observed value
    np.testing.assert_allclose(result.q[10:13, subtalar], result.q[9, subtalar])
    assert not result.visible[10:13, foot].any()


def test_kinematics_reports_unknown_and_missing_labels_once(so_model, caplog) -> None:
    osim, multibody = so_model
    names = [m.name for m in osim.markers if m.name != 'Sternum'] + ['R.Elbow']
    with caplog.at_level(logging.WARNING):
        ik = InverseKinematics(multibody, model_markers(osim), names)
    assert ik.missing == ('Sternum',)
    assert ik.unknown == ('R.Elbow',)
    assert sum('Sternum' in r.getMessage() for r in caplog.records) == 1
    assert sum('R.Elbow' in r.getMessage() for r in caplog.records) == 1


def test_kinematics_no_matching_label(so_model) -> None:
    osim, multibody = so_model
    with pytest.raises(ModelError, match='no capture label'):
        InverseKinematics(multibody, model_markers(osim), ['a', 'b'])


def test_kinematics_walk_trial_fits_markers(data: Path) -> None:
    """subject01 walk1 with equal weights: the fit is at least as good as OpenSim's reference IK."""
    folder = data / 'opensim' / 'gait2392_id'
    osim = read_osim(folder / 'OutputReference' / 'subject01_simbody.osim')
    multibody = build_multibody(osim)
    times, _, markers = read_trc(folder / 'subject01_walk1.trc')
    ik = InverseKinematics(multibody, model_markers(osim), markers.labels)
    result = ik.solve(markers.positions[30:60], np.array([c.default for c in osim.coordinates]))
    assert np.isfinite(result.q).all()
    assert result.rms.max() < 0.03  # m
    assert times[30] == pytest.approx(0.5)


@pytest.fixture(scope='module')
def side_step(data: Path):
    """ChgtDirection04 with CusToM's nominal legs, solved offline as the IK node does (no q0)."""
    capture = read_c3d(data / 'custom' / 'ChgtDirection04.c3d')
    model = custom_leg_model(data / 'custom', height=1.78, mass=80.0)
    ik = InverseKinematics(build_multibody(model), model_markers(model), capture.markers.labels)
    return capture, ik, ik.solve(capture.markers.positions)


def test_kinematics_side_step_first_frame_is_on_the_trajectory(side_step) -> None:
    """No jump the markers do not show: the first step is an ordinary step of the trial."""
    _, ik, result = side_step
    steps = np.abs(np.diff(result.q, axis=0))
    ratio = steps[0] / np.median(steps, axis=0)
    worst = int(np.argmax(ratio))
    print(
        f'\nfirst step / median step: largest {ik.multibody.coordinates[worst]} {ratio[worst]:.2f} '
        f'(|q1 - q0| {steps[0, worst]:.4f}); first-frame RMS {result.rms[0] * 1e3:.1f} mm, '
        f'trial median {np.median(result.rms) * 1e3:.1f} mm'
    )
    # about 1% of this trial's later steps exceed 4 median steps
    assert ratio.max() < 5
    assert result.converged.all()


def test_kinematics_side_step_first_accelerations_within_the_trial(side_step) -> None:
    """The first published accelerations (causal window of 9) are within the rest of the trial's."""
    capture, ik, result = side_step
    differentiator = CausalDifferentiator(capture.point_rate, window=9)
    estimates = (
        differentiator.push(t, q) for t, q in zip(capture.frame_times, result.q, strict=True)
    )
    udot = np.array([e[3] for e in estimates if e is not None])
    trial = np.abs(udot[10:]).max(axis=0)
    first = np.abs(udot[:3])
    worst = np.unravel_index(np.argmax(first / trial), first.shape)
    print(
        f'\nfirst published |udot| / trial largest: {(first / trial).max():.2f} '
        f'({ik.multibody.coordinates[worst[1]]}, {first[worst]:.1f} vs {trial[worst[1]]:.1f})'
    )
    assert np.all(first <= trial)


def test_kinematics_unbounded_rotation_goes_on_through_pi(data: Path) -> None:
    """A free joint's heading (range +-pi) sweeping through pi: recovered, not stuck or wrapped."""
    model = custom_leg_model(data / 'custom', height=1.78, mass=80.0)
    multibody = build_multibody(model)
    ik = InverseKinematics(multibody, model_markers(model), [m.name for m in model.markers])
    names = multibody.coordinates
    q = np.zeros((20, multibody.nq))
    q[:, names.index('pelvis_tz')] = 0.9
    q[:, names.index('pelvis_rx')] = 0.3
    q[:, names.index('pelvis_rz')] = np.linspace(2.9, 3.4, 20)  # through pi, beyond the range
    q[:, names.index('knee_angle_r')] = np.linspace(-0.2, -0.6, 20)
    targets = np.stack([ik.markers_and_jacobian(frame)[0] for frame in q])
    result = ik.solve(targets, q[0])
    np.testing.assert_allclose(result.q, q, atol=1e-6)
    assert result.rms.max() < 1e-7


def test_kinematics_first_frame_of_a_loop_is_remembered(so_model, data: Path, monkeypatch) -> None:
    """A replay that loops meets its first frame again: the same fit, without solving it."""
    osim, multibody = so_model
    _, q = table(data / 'opensim' / 'reference_geometry' / 'so_trial_coordinates.csv')
    names = [m.name for m in osim.markers]
    ik = InverseKinematics(multibody, model_markers(osim), names)
    targets = ik.markers_and_jacobian(q[0, 1:])[0]
    first = ik.first_frame(targets)
    np.testing.assert_allclose(first.q[ik.observable], q[0, 1:][ik.observable], atol=1e-6)

    def unsolvable(*_: object, **__: object) -> None:
        raise AssertionError

    monkeypatch.setattr(ik, 'solve_frame', unsolvable)
    assert ik.first_frame(targets) is first
    with pytest.raises(AssertionError):  # other targets, or the same from a given start
        ik.first_frame(targets + 0.001)
    with pytest.raises(AssertionError):
        ik.first_frame(targets, first.q)
    ik.set_locations(ik.locations())  # the model's markers moved: solved anew
    with pytest.raises(AssertionError):
        ik.first_frame(targets)
