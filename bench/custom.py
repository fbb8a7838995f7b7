"""CusToM's side step (ChgtDirection04) on CusToM's own model, side by side with CusToM's results.

Prints, from ../shared/data/custom/SideStep_Processed (CusToM's calibrated
BiomechanicalModel.mat, its AnalysisParameters.mat and its results):

1. the model read: marker and muscle geometry at CusToM's coordinates against
   its reconstruction errors, muscle lengths and lever arms;
2. inverse kinematics CusToM's way (markers at 10 Hz, coordinates at 8 Hz):
   each leg coordinate's RMS difference, the pelvis, the marker errors;
3. the plates as CusToM reads them (and as they are, FORCE_PLATFORM:ORIGIN
   kept) against its ExternalForcesExperiments;
4. inverse dynamics of our kinematics with CusToM's predicted contact forces
   and with the measured plates, against its JointTorques, per leg joint;
5. muscle forces (p = 3, force = a f0) on CusToM's kinematics and torques,
   against its MuscleForces on the frames it solved, and what each method
   does on the others; with the time per frame.
"""

from __future__ import annotations

import logging
import os
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import scipy.io

from kinestream.core.capture.c3d import read_c3d
from kinestream.core.gait.custom_tool import (
    CustomKinematics,
    CustomSettings,
    custom_derivatives,
    custom_kinematics,
    custom_plate_loads,
    leg_torques,
    read_custom_settings,
)
from kinestream.core.gait.dynamics import BodyLoad, inverse_dynamics
from kinestream.core.model.custom_mat import (
    CustomModel,
    from_custom_rows,
    read_custom_model,
    to_custom_rows,
)
from kinestream.core.model.ik_setup import model_inverse_kinematics
from kinestream.core.model.multibody import Multibody, build_multibody
from kinestream.core.muscles.paths import MusclePaths
from kinestream.core.muscles.recruitment.criteria import PolynomialCriterion
from kinestream.core.muscles.recruitment.optimization import StaticOptimization
from kinestream.core.muscles.recruitment.solution import SolverStatus

if TYPE_CHECKING:
    from kinestream.core.capture.records import Capture

ROOT = Path(__file__).parents[1]
DATA = Path(os.environ.get('KINESTREAM_DATA', ROOT.parent / 'shared' / 'data')) / 'custom'
FOLDER = DATA / 'SideStep_Processed'
TRIAL = FOLDER / 'ChgtDirection04'
LEGS = slice(16, 28)
FEET = {'LFoot': 27, 'RFoot': 21}
RATE = 200.0  # Hz, the capture's


def load(name: str) -> object:
    return scipy.io.loadmat(TRIAL / f'{name}.mat', squeeze_me=True, struct_as_record=False)[name]


def customs_forces(results: object, which: str, solid: int) -> np.ndarray:
    return np.array([np.asarray(f.fext[solid].fext) for f in getattr(results, which)])


def geometry(model: CustomModel, multibody: Multibody, q: np.ndarray) -> None:
    from kinestream.core.gait.kinematics import InverseKinematics  # noqa: PLC0415

    experimental = load('ExperimentalData')
    ik_results = load('InverseKinematicsResults')
    muscles = load('MuscleForcesComputationResults')
    labels = [str(m.name) for m in experimental.MarkerPositions]
    solver = InverseKinematics(multibody, list(model.osim.markers), labels)
    captured = np.stack([m.position for m in experimental.MarkerPositions], axis=1)
    paths = MusclePaths(multibody, model.muscles)
    index = {c: j for j, c in enumerate(multibody.coordinates)}
    legs = [index[n] for n in model.solids[LEGS]]
    markers = lengths = arms = 0.0
    for frame in range(len(q)):
        distance = np.linalg.norm(
            solver.marker_positions(q[frame]) - captured[frame, solver.columns], axis=1
        )
        expected = ik_results.ReconstructionError[[labels.index(n) for n in solver.used], frame]
        markers = max(markers, np.abs(distance - expected).max())
        length, arm = paths.frame(q[frame])
        lengths = max(lengths, np.abs(length - muscles.MuscleLengths[:, frame]).max())
        arms = max(arms, np.abs(arm[:, legs] - muscles.MuscleLeverArm[LEGS, :, frame].T).max())
    print("1. the model read, at CusToM's coordinates, all 203 frames (largest difference):")
    print(
        f'   marker reconstruction errors {markers:.1e} m, muscle lengths {lengths:.1e} m, '
        f'lever arms {arms:.1e} m'
    )


def kinematics(
    model: CustomModel, multibody: Multibody, capture: Capture, settings: CustomSettings
) -> CustomKinematics:
    ik = model_inverse_kinematics(model.osim, capture.markers.labels, multibody=multibody)
    started = time.perf_counter()
    ours = custom_kinematics(ik, capture, settings)
    seconds = time.perf_counter() - started
    results = load('InverseKinematicsResults')
    joints, free = to_custom_rows(model, ours.q)
    rms = np.degrees(np.sqrt(np.mean((joints - results.JointCoordinates) ** 2, axis=1)))
    print(
        f"\n2. inverse kinematics CusToM's way ({len(ours.q)} frames, "
        f'{seconds / len(ours.q) * 1e3:.2f} ms/frame), RMS difference to CusToM:'
    )
    for name, value in zip(model.solids[LEGS], rms[LEGS], strict=True):
        print(f'   {name:<10} {value:6.2f} deg')
    translation = np.sqrt(np.mean((free[:3] - results.FreeJointCoordinates[:3]) ** 2, axis=1))
    print(f'   pelvis translation {np.round(translation * 1e3, 2)} mm')
    others = [k for k in range(len(model.solids[: LEGS.start])) if rms[k] > 1.0]
    print(
        '   beyond 1 deg off the legs (redundant trunk twists, equivalent shoulder angles): '
        + ', '.join(f'{model.solids[k]} {rms[k]:.1f}' for k in others)
    )
    print(
        f'   mean marker error: ours {ours.errors.mean() * 1e3:.2f} mm, '
        f'CusToM {results.ReconstructionError.mean() * 1e3:.2f} mm'
    )
    return ours


def plates(capture: Capture, settings: CustomSettings) -> dict[str, BodyLoad]:
    results = load('ExternalForcesComputationResults')
    print("\n3. the plates against CusToM's ExternalForcesExperiments (largest, % of peak):")
    loads = {}
    for as_custom, load_ in zip(
        custom_plate_loads(capture, settings, ignore_origin=True),
        custom_plate_loads(capture, settings),
        strict=True,
    ):
        theirs = customs_forces(results, 'ExternalForcesExperiments', FEET[load_.body])
        peak = np.abs(theirs).max(axis=0)
        read = np.abs(as_custom.torque - theirs[:, :, 1]).max(axis=0) / peak[:, 1]
        kept = np.abs(load_.torque - theirs[:, :, 1]).max(axis=0) / peak[:, 1]
        force = np.abs(load_.force - theirs[:, :, 0]).max(axis=0) / peak[:, 0]
        print(
            f'   {load_.body}: force {np.round(force * 100, 4)}; moments as CusToM reads '
            f'them {np.round(read * 100, 4)}, ORIGIN kept {np.round(kept * 100, 2)}'
        )
        loads[load_.body] = load_
    return loads


def dynamics(
    model: CustomModel, multibody: Multibody, settings: CustomSettings, measured: list[BodyLoad]
) -> None:
    """Our RNEA on CusToM's own coordinates (its derivatives), against its JointTorques."""
    results = load('ExternalForcesComputationResults')
    stored = load('InverseDynamicsResults').JointTorques
    kinematics = load('InverseKinematicsResults')
    q = from_custom_rows(model, kinematics.JointCoordinates, kinematics.FreeJointCoordinates)
    u, udot = custom_derivatives(multibody.coordinates, q, RATE, settings.ik_cutoff)
    predicted = []
    for name, solid in FEET.items():
        w = customs_forces(results, 'ExternalForcesPrediction', solid)
        predicted.append(BodyLoad(name, w[:, :, 0], np.zeros((len(w), 3)), w[:, :, 1]))

    def rows(loads: list[BodyLoad]) -> np.ndarray:
        return to_custom_rows(model, inverse_dynamics(multibody, q, u, udot, loads))[0]

    with_prediction, with_plates = rows(predicted), rows(measured)
    print(
        "\n4. inverse dynamics on CusToM's coordinates, RMS difference in % of the joint's peak "
        "in CusToM's JointTorques:"
    )
    print(f'   {"joint":<10} {"predicted":>10} {"plates":>10} {"plates-pred":>12} {"peak N m":>9}')
    for k, name in zip(range(LEGS.start, LEGS.stop), model.solids[LEGS], strict=True):
        peak = np.abs(stored[k]).max()

        def rms(a: np.ndarray, b: np.ndarray) -> float:
            return float(np.sqrt(np.mean((a - b) ** 2)))

        print(
            f'   {name:<10} {rms(with_prediction[k], stored[k]) / peak:10.1%} '
            f'{rms(with_plates[k], stored[k]) / peak:10.1%} '
            f'{rms(with_plates[k], with_prediction[k]) / peak:12.1%} {peak:9.1f}'
        )
    upper = np.abs(with_prediction[1:16] - stored[1:16]).max()
    print(f'   trunk and head, which no contact force reaches: up to {upper:.1f} N m off CusToM')


def muscles(model: CustomModel, multibody: Multibody) -> None:
    results = load('InverseKinematicsResults')
    torques = load('InverseDynamicsResults').JointTorques
    stored = load('MuscleForcesComputationResults')
    q = from_custom_rows(model, results.JointCoordinates, results.FreeJointCoordinates)
    tau = leg_torques(model, multibody.coordinates, torques)
    paths = MusclePaths(multibody, model.muscles)
    optimization = StaticOptimization(
        paths, criterion=PolynomialCriterion(3.0), physiology=False, coordinates=paths.crossed()
    )
    started = time.perf_counter()
    solutions = [optimization.solve(q[k], np.zeros(multibody.nq), tau[k]) for k in range(len(q))]
    seconds = (time.perf_counter() - started) / len(q)
    saturated = (stored.MuscleActivations >= 1 - 1e-9).any(axis=0)
    solved = np.flatnonzero(~saturated)
    forces = np.array([s.forces for s in solutions])
    expected = stored.MuscleForces.T
    peaks = np.abs(expected[solved]).max(axis=0)
    rms = np.sqrt(np.mean((forces[solved] - expected[solved]) ** 2, axis=0)) / np.maximum(
        peaks, 1e-9
    )
    ours_cost = (np.array([s.activations for s in solutions])[solved] ** 3).sum(axis=1)
    theirs_cost = (stored.MuscleActivations.T[solved] ** 3).sum(axis=1)
    overflowed = np.array([s.status == SolverStatus.OVERFLOW for s in solutions])
    print(
        f'\n5. muscle forces, p = 3 (ours {seconds * 1e3:.1f} ms/frame): on the {len(solved)} '
        f'frames CusToM solved, {int((rms <= 0.05).sum())} of {len(rms)} muscles within 5% of '
        f"their peak (RMS); median {np.median(rms):.1%}; our criterion / fmincon's: median "
        f'{np.median(ours_cost / theirs_cost):.6f}, largest {np.max(ours_cost / theirs_cost):.7f}'
    )
    worst = np.argsort(-rms)[:6]
    print(
        '   furthest: '
        + ', '.join(f'{model.muscles[k].name} {rms[k]:.0%} (peak {peaks[k]:.0f} N)' for k in worst)
    )
    print(
        f'   the other {int(saturated.sum())} frames: CusToM saturates activations at 1 and '
        f'leaves the equalities unmet; ours flags {int(overflowed[saturated].sum())} of them '
        f'overflow (the torque the muscles cannot produce, reported), '
        f"{int(overflowed[~saturated].sum())} overflow among CusToM's solved frames"
    )


def main() -> int:
    logging.disable(logging.WARNING)
    capture = read_c3d(DATA / 'ChgtDirection04.c3d')
    model = read_custom_model(FOLDER / 'BiomechanicalModel.mat')
    multibody = build_multibody(model.osim)
    settings = read_custom_settings(FOLDER / 'AnalysisParameters.mat')
    results = load('InverseKinematicsResults')
    q = from_custom_rows(model, results.JointCoordinates, results.FreeJointCoordinates)
    print(
        f"CusToM's side step: {model.osim.name}, {multibody.nq} coordinates, "
        f'{len(model.muscles)} muscles, {len(model.osim.markers)} markers'
    )
    geometry(model, multibody, q)
    kinematics(model, multibody, capture, settings)
    measured = plates(capture, settings)
    dynamics(model, multibody, settings, list(measured.values()))
    muscles(model, multibody)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
