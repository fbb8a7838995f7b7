"""CusToM's workflow on ChgtDirection04 with its own model, against CusToM's own results."""

from __future__ import annotations

import logging
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
import pytest
import scipy.io
from scipy.spatial.transform import Rotation

from kinestream.core.capture.c3d import read_c3d
from kinestream.core.errors import ModelError
from kinestream.core.gait.custom_tool import (
    custom_kinematics,
    custom_markers,
    custom_plate_loads,
    leg_torques,
    read_custom_settings,
)
from kinestream.core.gait.dynamics import BodyLoad, inverse_dynamics
from kinestream.core.model.custom_mat import from_custom_rows, read_custom_model, to_custom_rows
from kinestream.core.model.ik_setup import model_inverse_kinematics
from kinestream.core.model.multibody import build_multibody
from kinestream.core.muscles.paths import MusclePaths
from kinestream.core.muscles.recruitment.criteria import PolynomialCriterion
from kinestream.core.muscles.recruitment.optimization import StaticOptimization
from kinestream.core.muscles.recruitment.solution import SolverStatus

if TYPE_CHECKING:
    from pathlib import Path

LEGS = slice(16, 28)  # CusToM's solids RHip_J1 ... LFoot
FEET = {'LFoot': 27, 'RFoot': 21}
GRAVITY = np.array([0.0, 0.0, -9.81])


def load(path: Path, name: str):
    return scipy.io.loadmat(path, squeeze_me=True, struct_as_record=False)[name]


@pytest.fixture(scope='module')
def trial(data: Path):
    folder = data / 'custom' / 'SideStep_Processed'
    logging.disable(logging.WARNING)
    capture = read_c3d(data / 'custom' / 'ChgtDirection04.c3d')
    logging.disable(logging.NOTSET)
    model = read_custom_model(folder / 'BiomechanicalModel.mat')
    return (
        capture,
        model,
        build_multibody(model.osim),
        read_custom_settings(folder / 'AnalysisParameters.mat'),
        folder / 'ChgtDirection04',
    )


def test_custom_tool_settings_are_the_runs(trial) -> None:
    *_, settings, _ = trial
    assert (settings.marker_cutoff, settings.ik_cutoff, settings.force_cutoff) == (10, 8, 5)
    assert settings.plates == {'1': 'LFoot', '2': 'RFoot'}
    assert settings.exponent == 3


def test_custom_tool_filters_the_markers_as_custom(trial) -> None:
    capture, _, _, settings, folder = trial
    markers = custom_markers(capture, settings.marker_cutoff)
    labels = list(capture.markers.labels)
    for marker in load(folder / 'ExperimentalData.mat', 'ExperimentalData').MarkerPositions:
        np.testing.assert_allclose(
            markers[:, labels.index(str(marker.name))], marker.position, atol=1e-9
        )


def external(folder: Path, which: str, solid: int) -> np.ndarray:
    """(F, 3, 2) CusToM's force and moment on a solid, ground frame, about the origin."""
    frames = load(
        folder / 'ExternalForcesComputationResults.mat', 'ExternalForcesComputationResults'
    )
    return np.array([np.asarray(frame.fext[solid].fext) for frame in getattr(frames, which)])


def test_custom_tool_plate_loads_are_customs(trial) -> None:
    """Read as CusToM reads them (ORIGIN ignored), the plates' wrenches are its to 1e-6 of peak."""
    capture, _, _, settings, folder = trial
    reading = custom_plate_loads(capture, settings, ignore_origin=True)
    physical = custom_plate_loads(capture, settings)
    for load_as_custom, load in zip(reading, physical, strict=True):
        theirs = external(folder, 'ExternalForcesExperiments', FEET[load.body])
        peak = np.abs(theirs).max(axis=0)
        assert (np.abs(load_as_custom.force - theirs[:, :, 0]) <= 1e-6 * peak[:, 0]).all()
        assert (np.abs(load_as_custom.torque - theirs[:, :, 1]) <= 1e-6 * peak[:, 1]).all()
        # the moments about the surface centres: CusToM's are off by ORIGIN x F
        np.testing.assert_array_equal(load.force, load_as_custom.force)
        shift = np.abs(load.torque - load_as_custom.torque).max(axis=0) / peak[:, 1]
        print(f'\n{load.body}: ORIGIN ignored moves the moments by {np.round(shift, 3)} of peak')
        assert shift.max() > 0.01


def test_custom_tool_plates_named_in_the_settings_must_exist(trial) -> None:
    capture, _, _, settings, _ = trial
    with pytest.raises(ModelError, match=r'ChgtDirection04\.c3d: no force plate 7'):
        custom_plate_loads(capture, replace(settings, plates={'7': 'LFoot'}))


@pytest.fixture(scope='module')
def kinematics(trial):
    capture, model, multibody, settings, _ = trial
    ik = model_inverse_kinematics(model.osim, capture.markers.labels, multibody=multibody)
    return ik, custom_kinematics(ik, capture, settings)


def test_custom_tool_inverse_kinematics_against_customs(trial, kinematics) -> None:
    """Legs within 2 degrees RMS, the pelvis within 5 mm and 1 degree; a closer marker fit.

    The issue's 1 degree on every leg coordinate is not met (RShank 1.7, RAnkle_J1 1.4,
    LAnkle_J1 1.3, LShank 1.1, RHip_J1 1.04 degrees RMS): CusToM's fit stops short of the
    minimum of its own criterion, which ours reaches (README: CusToM's side step).
    """
    _, model, multibody, _, folder = trial
    ik, ours = kinematics
    results = load(folder / 'InverseKinematicsResults.mat', 'InverseKinematicsResults')
    joints, free = to_custom_rows(model, ours.q)
    legs = np.degrees(
        np.sqrt(np.mean((joints[LEGS] - results.JointCoordinates[LEGS]) ** 2, axis=1))
    )
    print('\nleg coordinates, RMS difference to CusToM (degrees):')
    for name, value in zip(model.solids[LEGS], legs, strict=True):
        print(f'  {name:<10} {value:5.2f}')
    assert legs.max() < 2.0
    assert np.sqrt(np.mean((free[:3] - results.FreeJointCoordinates[:3]) ** 2, axis=1)).max() < 5e-3
    theirs = from_custom_rows(model, results.JointCoordinates, results.FreeJointCoordinates)
    names = list(multibody.coordinates)
    angles = [names.index(n) for n in ('6dofRx', '6dofRy', 'PelvisSacrum')]
    turn = (
        Rotation.from_euler('XYZ', ours.q[:, angles]).inv()
        * Rotation.from_euler('XYZ', theirs[:, angles])
    ).magnitude()
    assert np.degrees(np.sqrt(np.mean(turn**2))) < 1.0
    # our fit of the same filtered markers is closer, on average and on all but a few frames
    mean_ours, mean_theirs = ours.errors.mean(axis=1), results.ReconstructionError.mean(axis=0)
    ours_mm, theirs_mm = mean_ours.mean() * 1e3, mean_theirs.mean() * 1e3
    print(f'mean marker error: ours {ours_mm:.2f} mm, CusToM {theirs_mm:.2f} mm')
    assert mean_ours.mean() < mean_theirs.mean()
    assert (mean_ours <= mean_theirs + 1.1e-3).all()
    raw = np.array(
        [
            np.sum((ik.marker_positions(q) - x) ** 2)
            for q, x in zip(ours.raw, ours.markers[:, ik.columns], strict=True)
        ]
    )
    at_theirs = np.array(
        [
            np.sum((ik.marker_positions(q) - x) ** 2)
            for q, x in zip(theirs, ours.markers[:, ik.columns], strict=True)
        ]
    )
    assert (raw < at_theirs).all()


def skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def forward_pass(model, solids, rows, pelvis):
    """Each solid's pose, motion (at the ground origin) and joint axis, CusToM's way."""
    q_rows, qd_rows, qdd_rows = rows
    count = len(solids)
    pose: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    motion: dict[int, tuple[np.ndarray, ...]] = {}
    axes: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    root = model.solids.index('PelvisSacrum')
    p_pel, r_pel, *moving = pelvis
    pose[root], motion[root] = (p_pel, r_pel), tuple(moving)
    order, stack = [root], [root]
    while stack:
        i = stack.pop()
        p_i, r_i = pose[i]
        v0_i, w_i, dv0_i, dw_i = motion[i]
        child = int(solids[i].child) - 1
        while 0 <= child < count:
            s = solids[child]
            axis = np.asarray(s.a, dtype=float)
            fixed = np.eye(3)
            if np.size(s.u) and np.size(s.theta):
                fixed = Rotation.from_rotvec(np.asarray(s.u, float) * float(s.theta)).as_matrix()
            turn = Rotation.from_rotvec(axis * q_rows[child]).as_matrix()
            position = p_i + r_i @ np.asarray(s.b, dtype=float)
            pose[child] = (position, r_i @ turn @ fixed)
            sw = r_i @ axis
            sv = np.cross(position, sw)
            axes[child] = (sv, sw)
            qd, qdd = qd_rows[child], qdd_rows[child]
            motion[child] = (
                v0_i + sv * qd,
                w_i + sw * qd,
                dv0_i + (np.cross(w_i, sv) + np.cross(v0_i, sw)) * qd + sv * qdd,
                dw_i + np.cross(w_i, sw) * qd + sw * qdd,
            )
            order.append(child)
            stack.append(child)
            child = int(s.sister) - 1
    return order, pose, motion, axes


def custom_recursion(model, rows, pelvis, loads):
    """CusToM's inverse dynamics of one frame, written from its MATLAB (InverseDynamicsSolid.m).

    Spatial quantities at the ground origin: the free joint's solids removed,
    the pelvis' motion given (p, R, v0, w, dv0, dw); ``rows``: CusToM's rows of
    q, qd and qdd. Returns the torque about each solid's axis (CusToM's
    JointTorques rows) and the free joint's force.
    """
    solids = load_solids(model)
    order, pose, motion, axes = forward_pass(model, solids, rows, pelvis)
    f, t = {}, {}
    for j in order:
        s = solids[j]
        p, r = pose[j]
        v0, w, dv0, dw = motion[j]
        mass = float(s.m) if np.size(s.m) else 0.0
        c = r @ np.asarray(s.c, float) + p
        inertia = r @ np.asarray(s.I, float) @ r.T + mass * skew(c) @ skew(c).T
        momentum = mass * (v0 + np.cross(w, c))
        angular = mass * np.cross(c, v0) + inertia @ w
        force, moment = loads.get(model.solids[j], (np.zeros(3), np.zeros(3)))
        weight = mass * GRAVITY
        f[j] = mass * (dv0 + np.cross(dw, c)) + np.cross(w, momentum) - force - weight
        t[j] = (
            mass * np.cross(c, dv0)
            + inertia @ dw
            + np.cross(v0, momentum)
            + np.cross(w, angular)
            - moment
            - np.cross(c, weight)
        )
    for j in reversed(order[1:]):
        parent = int(solids[j].mother) - 1
        f[parent] = f[parent] + f[j]
        t[parent] = t[parent] + t[j]
    torques = np.zeros(len(solids))
    for j in order[1:]:
        sv, sw = axes[j]
        torques[j] = sv @ f[j] + sw @ t[j]
    return torques, f[order[0]]


def load_solids(model):
    return load(model.osim.source, 'BiomechanicalModel').OsteoArticularModel


def pelvis_motion(q: np.ndarray, u: np.ndarray, udot: np.ndarray, names: list[str]):
    """The pelvis' pose and spatial motion at the ground origin, from the free joint's q."""
    t = [names.index(n) for n in ('6dofTx', '6dofTy', '6dofTz')]
    a = [names.index(n) for n in ('6dofRx', '6dofRy', 'PelvisSacrum')]
    x, y, z = np.eye(3)
    rx = Rotation.from_rotvec(x * q[a[0]]).as_matrix()
    ry = Rotation.from_rotvec(y * q[a[1]]).as_matrix()
    rz = Rotation.from_rotvec(z * q[a[2]]).as_matrix()
    axis_y, axis_z = rx @ y, rx @ ry @ z
    w_x = x * u[a[0]]
    w_y = axis_y * u[a[1]]
    w = w_x + w_y + axis_z * u[a[2]]
    dw = (
        x * udot[a[0]]
        + axis_y * udot[a[1]]
        + axis_z * udot[a[2]]
        + np.cross(w_x, axis_y) * u[a[1]]
        + np.cross(w_x + w_y, axis_z) * u[a[2]]
    )
    position, velocity, acceleration = q[t], u[t], udot[t]
    v0 = velocity + np.cross(position, w)
    dv0 = acceleration + np.cross(velocity, w) + np.cross(position, dw)
    return position, rx @ ry @ rz, v0, w, dv0, dw


def test_custom_tool_inverse_dynamics_is_customs_recursion(trial, kinematics) -> None:
    """Our RNEA on CusToM's model equals CusToM's own recursion, with its predicted forces."""
    _, model, multibody, _, folder = trial
    _, ours = kinematics
    names = list(multibody.coordinates)
    forces = {
        name: external(folder, 'ExternalForcesPrediction', solid) for name, solid in FEET.items()
    }
    frames = range(0, len(ours.q), 25)
    loads = [
        BodyLoad(name, w[list(frames), :, 0], np.zeros((len(frames), 3)), w[list(frames), :, 1])
        for name, w in forces.items()
    ]
    index = list(frames)
    tau = inverse_dynamics(multibody, ours.q[index], ours.u[index], ours.udot[index], loads)
    rows, free = to_custom_rows(model, tau)
    q_rows, _ = to_custom_rows(model, ours.q[index])
    qd_rows, _ = to_custom_rows(model, ours.u[index])
    qdd_rows, _ = to_custom_rows(model, ours.udot[index])
    for k, frame in enumerate(index):
        pelvis = pelvis_motion(ours.q[frame], ours.u[frame], ours.udot[frame], names)
        frame_loads = {name: (w[frame, :, 0], w[frame, :, 1]) for name, w in forces.items()}
        rows_k = (q_rows[:, k], qd_rows[:, k], qdd_rows[:, k])
        torques, residual = custom_recursion(model, rows_k, pelvis, frame_loads)
        legs = slice(16, 28)
        np.testing.assert_allclose(rows[legs, k], torques[legs], atol=1e-6)
        np.testing.assert_allclose(free[:3, k], residual, atol=1e-6)


def test_custom_tool_muscle_forces_against_customs(trial) -> None:
    """p = 3, force = a f0, on CusToM's kinematics and joint torques: its 80 solved frames."""
    _, model, multibody, _, folder = trial
    results = load(folder / 'InverseKinematicsResults.mat', 'InverseKinematicsResults')
    torques = load(folder / 'InverseDynamicsResults.mat', 'InverseDynamicsResults').JointTorques
    muscles = load(folder / 'MuscleForcesComputationResults.mat', 'MuscleForcesComputationResults')
    q = from_custom_rows(model, results.JointCoordinates, results.FreeJointCoordinates)
    tau = leg_torques(model, multibody.coordinates, torques)
    paths = MusclePaths(multibody, model.muscles)
    optimization = StaticOptimization(
        paths, criterion=PolynomialCriterion(3.0), physiology=False, coordinates=paths.crossed()
    )
    solutions = [optimization.solve(q[k], np.zeros(multibody.nq), tau[k]) for k in range(len(q))]
    assert SolverStatus.FAILED not in {s.status for s in solutions}
    solved = np.flatnonzero((muscles.MuscleActivations < 1 - 1e-9).all(axis=0))
    assert len(solved) == 80
    ours = np.array([s.activations for s in solutions])[solved]
    theirs = muscles.MuscleActivations.T[solved]
    # never a worse criterion than fmincon's (TolFun 1e-4): ours is the lower
    assert ((ours**3).sum(axis=1) <= (theirs**3).sum(axis=1) * (1 + 1e-9)).all()
    forces = np.array([s.forces for s in solutions])[solved]
    expected = muscles.MuscleForces.T[solved]
    peaks = np.abs(expected).max(axis=0)
    within = np.sqrt(np.mean((forces - expected) ** 2, axis=0)) <= 0.05 * peaks
    print(f'\n{within.sum()} of {len(within)} muscles within 5% of their peak (RMS), solved frames')
    assert within.sum() >= 60
