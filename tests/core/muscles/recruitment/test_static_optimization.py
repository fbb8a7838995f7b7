"""Static optimisation against OpenSim's on gait2392's SO trial, and the criteria's properties."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
import pytest
from scipy.optimize import linprog, minimize

from kinestream.core.capture.opensim_files import read_table
from kinestream.core.errors import ModelError
from kinestream.core.model.actuators import read_actuators
from kinestream.core.model.external_loads import read_external_loads
from kinestream.core.model.multibody import build_multibody
from kinestream.core.model.osim import read_osim
from kinestream.core.muscles.paths import MusclePaths, read_muscles
from kinestream.core.muscles.recruitment.criteria import MinMax, PolynomialCriterion
from kinestream.core.muscles.recruitment.optimization import StaticOptimization
from kinestream.core.muscles.recruitment.solution import SolverStatus
from kinestream.core.muscles.so_tool import run_static_optimization

if TYPE_CHECKING:
    from pathlib import Path

RESIDUALS = ('FX', 'FY', 'FZ', 'MX', 'MY', 'MZ')


@pytest.fixture(scope='module')
def so(data: Path):
    folder = data / 'opensim' / 'gait2392_so'
    model = folder / 'subject01_simbody_adjusted_StaticOp.osim'
    multibody = build_multibody(read_osim(model))
    paths = MusclePaths(multibody, read_muscles(model))
    actuators = read_actuators(folder / 'gait2392_SO_weak_Residual_Actuators.xml')
    optimization = StaticOptimization(paths, actuators)
    trial = run_static_optimization(
        optimization,
        read_table(folder / 'subject01_walk1_Kinematics.sto'),
        read_external_loads(folder / 'foot_floor_loads.xml'),
        step_interval=10,
    )
    reference = read_table(
        folder
        / 'OutputReference'
        / 'ResultsStaticOptimization'
        / 'subject01_StaticOptimization_force.sto'
    )
    return paths, actuators, trial, reference


def test_recruitment_matches_opensim_static_optimization(so) -> None:
    paths, _, trial, reference = so
    np.testing.assert_allclose(trial.times, reference.times, atol=1e-9)
    assert set(trial.status) == {SolverStatus.SOLVED}
    expected = np.stack([reference.column(n) for n in paths.names], axis=1)
    rms = np.sqrt(np.mean((trial.forces - expected) ** 2, axis=0))
    peak = np.abs(expected).max(axis=0)
    share = rms / peak
    print('\nmuscle            RMS (N)   peak (N)   RMS/peak')
    for k in np.argsort(share)[::-1]:
        print(f'{paths.names[k]:16s} {rms[k]:8.2f} {peak[k]:10.1f} {share[k]:9.2%}')
    assert np.mean(share <= 0.05) >= 0.9
    summed = np.corrcoef(trial.forces.sum(axis=1), expected.sum(axis=1))[0, 1]
    print(f'summed-force correlation {summed:.6f}')
    assert summed >= 0.99
    residuals = np.stack([reference.column(n) for n in RESIDUALS], axis=1)
    difference = np.abs(trial.actuator_forces - residuals)
    print(
        'residuals: median |ours - OpenSim|',
        dict(zip(RESIDUALS, np.median(difference, 0).round(2), strict=True)),
    )
    # the pelvis residuals are determined by the pelvis torques alone
    assert np.median(difference) < 2.0


def test_recruitment_warm_started_solutions_equal_cold_ones(so) -> None:
    """Frames solved from the previous frame's active set equal the same frames from none."""
    paths, actuators, trial, _ = so
    streaming = StaticOptimization(paths, actuators)
    warm = cold = 0
    for k in range(0, len(trial.times), 5):
        frame = trial.q[k], trial.u[k], trial.tau[k]
        solution = streaming.solve(*frame)
        fresh = StaticOptimization(paths, actuators).solve(*frame)
        warm, cold = warm + solution.iterations, cold + fresh.iterations
        np.testing.assert_allclose(solution.activations, fresh.activations, atol=1e-7)
        np.testing.assert_allclose(solution.actuator_forces, fresh.actuator_forces, atol=1e-5)
    assert warm < cold / 2


def _frames(so, count: int = 6):
    paths, actuators, trial, _ = so
    pick = np.linspace(0, len(trial.times) - 1, count).astype(int)
    return paths, actuators, trial, pick


def test_recruitment_min_max_has_the_least_largest_activation(so) -> None:
    paths, actuators, trial, pick = _frames(so)
    optimization = StaticOptimization(paths, actuators, criterion=MinMax())
    bounds = [(m.min_control, m.max_control) for m in paths.muscles]
    for k in pick:
        solution = optimization.solve(trial.q[k], trial.u[k], trial.tau[k])
        assert solution.status == SolverStatus.SOLVED
        coefficients, _ = optimization.coefficients(trial.q[k], trial.u[k])
        muscles, others = (
            coefficients[:, : len(paths.muscles)],
            coefficients[:, len(paths.muscles) :],
        )
        produced = muscles @ solution.activations + others @ solution.controls
        np.testing.assert_allclose(produced, trial.tau[k], atol=1e-3)
        # independent LP over [a, t] with the actuators where ours put them: min t, a_i <= t
        rest = trial.tau[k] - others @ solution.controls
        m = len(paths.muscles)
        result = linprog(
            c=np.r_[np.zeros(m), 1.0],
            A_ub=np.c_[np.eye(m), -np.ones(m)],
            b_ub=np.zeros(m),
            A_eq=np.c_[muscles, np.zeros(len(rest))],
            b_eq=rest,
            bounds=[*bounds, (0, None)],
            method='highs',
        )
        assert result.status == 0
        assert solution.activations.max() <= result.fun + 1e-5


def test_recruitment_large_exponent_approaches_min_max(so) -> None:
    paths, actuators, trial, pick = _frames(so, count=3)
    least = StaticOptimization(paths, actuators, criterion=MinMax())
    exponents = (2.0, 4.0, 8.0, 16.0, 32.0)
    polynomial = [
        StaticOptimization(paths, actuators, criterion=PolynomialCriterion(p)) for p in exponents
    ]
    for k in pick:
        frame = trial.q[k], trial.u[k], trial.tau[k]
        target = least.solve(*frame).activations.max()
        largest = [o.solve(*frame).activations.max() for o in polynomial]
        gaps = np.array(largest) - target
        print(f'frame {k}: min/max {target:.4f}, p = {exponents}: {np.round(largest, 4)}')
        assert np.all(gaps >= -1e-5)
        assert np.all(np.diff(gaps) <= 1e-5)  # closer as p grows
        # the gap of a p-norm to the largest element shrinks as 1/p
        assert gaps[-1] <= 0.1 * gaps[0] + 1e-4


@pytest.mark.parametrize('p', [1.0, 1.5, 3.0])
def test_recruitment_polynomial_agrees_with_a_general_solver(so, p: float) -> None:
    """One leg's block at one frame, against scipy's SLSQP on the same problem."""
    paths, actuators, trial, pick = _frames(so, count=2)
    k = pick[1]
    optimization = StaticOptimization(paths, actuators, criterion=PolynomialCriterion(p))
    solution = optimization.solve(trial.q[k], trial.u[k], trial.tau[k])
    assert solution.status == SolverStatus.SOLVED
    muscles = optimization.coefficients(trial.q[k], trial.u[k])[0][:, : len(paths.muscles)]
    leg = [j for j, c in enumerate(paths.multibody.coordinates) if c.endswith('_r')]
    chosen = np.flatnonzero(np.abs(muscles[leg]).sum(axis=0) > 0)
    matrix, target = muscles[np.ix_(leg, chosen)], trial.tau[k][leg]
    bounds = [(paths.muscles[i].min_control, paths.muscles[i].max_control) for i in chosen]

    def cost(a: np.ndarray) -> float:
        return float(np.sum(np.abs(a) ** p))

    reference = minimize(
        cost,
        solution.activations[chosen] * 0 + 0.1,
        method='SLSQP',
        bounds=bounds,
        constraints=[{'type': 'eq', 'fun': lambda a: matrix @ a - target}],
        options={'maxiter': 1000, 'ftol': 1e-12},
    )
    assert reference.success
    ours = cost(solution.activations[chosen])
    np.testing.assert_allclose(matrix @ solution.activations[chosen], target, atol=1e-3)
    assert ours <= reference.fun * (1 + 1e-4) + 1e-9


def test_recruitment_overflow_beyond_capacity_is_flagged(so) -> None:
    paths, actuators, trial, pick = _frames(so, count=1)
    k = pick[0]
    optimization = StaticOptimization(paths, actuators)
    tau = trial.tau[k].copy()
    knee = paths.multibody.coordinates.index('knee_angle_r')
    tau[knee] = 5000.0  # far beyond the knee muscles
    solution = optimization.solve(trial.q[k], trial.u[k], tau)
    assert solution.status == SolverStatus.OVERFLOW
    assert solution.overflow[knee] > 1000.0
    others = np.delete(np.arange(paths.multibody.nq), knee)
    assert np.abs(solution.overflow[others]).max() < 1e-3
    # and the next, ordinary frame is solved as usual
    assert optimization.solve(trial.q[k], trial.u[k], trial.tau[k]).status == SolverStatus.SOLVED


def test_recruitment_coordinates_without_muscles_go_to_the_overflow(so) -> None:
    """Without the residual actuators nothing acts on the pelvis: its torques overflow, exactly."""
    paths, _, trial, pick = _frames(so, count=1)
    k = pick[0]
    solution = StaticOptimization(paths).solve(trial.q[k], trial.u[k], trial.tau[k])
    assert solution.status == SolverStatus.OVERFLOW
    np.testing.assert_allclose(solution.overflow[:6], trial.tau[k][:6], atol=1e-6)
    np.testing.assert_allclose(solution.overflow[6:], 0.0, atol=1e-6)


def test_recruitment_nan_torque_is_flagged_and_keeps_the_warm_start(so) -> None:
    paths, actuators, trial, pick = _frames(so, count=3)
    steady, interrupted = (StaticOptimization(paths, actuators) for _ in range(2))
    for k in pick[:2]:
        steady.solve(trial.q[k], trial.u[k], trial.tau[k])
        interrupted.solve(trial.q[k], trial.u[k], trial.tau[k])
    bad = trial.tau[pick[2]].copy()
    bad[10] = np.nan
    flagged = interrupted.solve(trial.q[pick[2]], trial.u[pick[2]], bad)
    assert flagged.status == SolverStatus.INVALID
    assert np.isnan(flagged.forces).all()
    k = pick[2]
    np.testing.assert_allclose(
        interrupted.solve(trial.q[k], trial.u[k], trial.tau[k]).forces,
        steady.solve(trial.q[k], trial.u[k], trial.tau[k]).forces,
        atol=1e-3,
    )


@pytest.mark.timeout(60)
def test_recruitment_min_max_degenerate_programme_ends(so) -> None:
    """A symmetric posture (left and right trunk muscles alike) made HiGHS's QP cycle forever."""
    paths, *_ = so
    unbounded = [replace(m, max_control=np.inf) for m in paths.muscles]
    optimization = StaticOptimization(
        MusclePaths(paths.multibody, unbounded),
        criterion=MinMax(),
        coordinates=['lumbar_extension'],
    )
    n = paths.multibody.nq
    tau = np.zeros(n)
    tau[paths.multibody.coordinates.index('lumbar_extension')] = 100.0
    solution = optimization.solve(np.zeros(n), np.zeros(n), tau)
    assert solution.status == SolverStatus.SOLVED
    coefficients, _ = optimization.coefficients(np.zeros(n), np.zeros(n))
    row = coefficients[paths.multibody.coordinates.index('lumbar_extension')]
    assert row @ solution.activations == pytest.approx(100.0, abs=1e-6)


def test_recruitment_rejects_bad_settings(so) -> None:
    paths, _, _, _ = so
    with pytest.raises(ModelError, match='exponent'):
        StaticOptimization(paths, criterion=PolynomialCriterion(0.5))
    plain = tuple(replace(m, curves=None) for m in paths.muscles)
    with pytest.raises(ModelError, match='no force-length-velocity curves'):
        StaticOptimization(MusclePaths(paths.multibody, plain))
    StaticOptimization(MusclePaths(paths.multibody, plain), physiology=False)
