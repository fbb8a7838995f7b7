"""Static optimisation per frame on gait2392's SO trial and CusToM's side step, beside OpenSim's.

1. Ours on gait2392's SO trial (151 frames): every frame solved from its
   coordinates, speeds and torques, moment arms and muscle capacities
   included (the inverse dynamics before is not counted: OpenSim's figure
   includes its own), for p = 2 (DAQP), p = 3 (SQP) and min/max (HiGHS).
   OpenSim 4.6's AnalyzeTool + StaticOptimization runs in the optional bench
   venv (.venv-opensim, made by `make bench`; skipped when absent) on the
   same files. Targets: p = 2 <= 0.4 ms and >= 250x OpenSim, min/max <= 2 ms;
   the lengths and moment arms of the 92 muscles alone <= 0.1 ms.
2. The same on CusToM's side step (its own model, 200 Hz, 195 frames, p = 2,
   many frames beyond the muscles' capacity): target <= 1 ms on the frames
   that overflow.
3. The quadratic programmes of p = 2 alone (each block of each frame, in
   order, as the node meets them) by each candidate solver, warm-started by
   its own means: DAQP (ours), proxsuite (dense, from its previous result),
   HiGHS (cold: the reference) and the hand-written active set of the earlier
   releases (block principal pivoting from the last frame's bounds, within
   capacity only: it has no overflow); ms per frame and the largest
   difference to HiGHS.
"""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import proxsuite
from inverse_dynamics import DATA, opensim_run

from kinestream.core.capture.c3d import read_c3d
from kinestream.core.capture.opensim_files import read_table
from kinestream.core.gait.capture_tool import run_capture_dynamics
from kinestream.core.model.actuators import read_actuators
from kinestream.core.model.external_loads import read_external_loads
from kinestream.core.model.ik_setup import model_inverse_kinematics
from kinestream.core.model.loading import ModelSettings, load_model
from kinestream.core.model.multibody import build_multibody
from kinestream.core.model.osim import read_osim
from kinestream.core.muscles.paths import MusclePaths, read_muscles
from kinestream.core.muscles.recruitment.active_set import pivot
from kinestream.core.muscles.recruitment.criteria import MinMax, PolynomialCriterion
from kinestream.core.muscles.recruitment.highs import highs_qp, new_highs
from kinestream.core.muscles.recruitment.optimization import StaticOptimization
from kinestream.core.muscles.recruitment.programme import Programme
from kinestream.core.muscles.recruitment.solution import SolverStatus
from kinestream.core.muscles.so_tool import load_static_optimization, run_static_optimization

if TYPE_CHECKING:
    from kinestream.core.capture.opensim_files import Table
    from kinestream.core.model.actuators import Actuator
    from kinestream.core.model.external_loads import ExternalLoads

FOLDER = DATA / 'gait2392_so'
CUSTOM = DATA.parent / 'custom'
PASSES = 3  # the trial solved this many times in a row; the fastest pass counts
TARGET_P2, TARGET_OPENSIM, TARGET_MIN_MAX, TARGET_OVERFLOW = 0.4e-3, 250.0, 2e-3, 1e-3  # s, x
TARGET_ARMS = 0.1e-3  # s: the lengths and moment arms of the 92 muscles


class Problem(NamedTuple):
    """One block's p = 2 programme at one frame: coefficients (E, V), target (E,), bounds (V, 2)."""

    block: int
    coefficients: np.ndarray
    target: np.ndarray
    bounds: np.ndarray


Solver = Callable[[Problem], np.ndarray | None]  # a problem's x (V,), or None: unsolved


class SoTrial(NamedTuple):
    """gait2392's static-optimisation trial: the muscles on the model, residuals, data."""

    paths: MusclePaths
    actuators: tuple[Actuator, ...]
    kinematics: Table
    loads: ExternalLoads


def so_trial() -> SoTrial:
    """Read the trial's model, actuators, coordinates and external loads."""
    model = FOLDER / 'subject01_simbody_adjusted_StaticOp.osim'
    return SoTrial(
        paths=MusclePaths(build_multibody(read_osim(model)), read_muscles(model)),
        actuators=read_actuators(FOLDER / 'gait2392_SO_weak_Residual_Actuators.xml'),
        kinematics=read_table(FOLDER / 'subject01_walk1_Kinematics.sto'),
        loads=read_external_loads(FOLDER / 'foot_floor_loads.xml'),
    )


def verdict(met: bool) -> str:
    return 'met' if met else 'NOT met'


def problems(
    optimization: StaticOptimization, q: np.ndarray, u: np.ndarray, tau: np.ndarray
) -> list[Problem]:
    """Every block's programme of every frame (F, n each), in the order a stream meets them."""
    found = []
    for frame in range(len(q)):
        coefficients, _ = optimization.coefficients(q[frame], u[frame])
        coefficients, target = coefficients[optimization.rows], tau[frame][optimization.rows]
        found.extend(
            Problem(
                index,
                coefficients[np.ix_(block.rows, block.columns)],
                target[block.rows],
                optimization.bounds[block.columns],
            )
            for index, block in enumerate(optimization.blocks)
            if block.variables > block.equations
        )
    return found


def daqp_solver() -> Solver:
    programmes: dict[int, Programme] = {}

    def solve(p: Problem) -> np.ndarray | None:
        rows, columns = p.coefficients.shape
        programme = programmes.setdefault(p.block, Programme(rows, columns))
        z, status, _ = programme.least_squares(p.coefficients, p.target, p.bounds)
        return z[:columns] if status == SolverStatus.SOLVED else None

    return solve


def with_overflow(p: Problem) -> tuple[np.ndarray, ...]:
    """The problem as our programme poses it, z = [x, s+, s-]: hessian diagonal, linear cost,
    equations' matrix, and the bounds of z (the overflow's upper ones infinite)."""
    rows, columns = p.coefficients.shape
    programme = Programme(rows, columns)
    return (
        np.array(programme.quadratic),
        np.array(programme.linear()),
        np.hstack([p.coefficients, np.eye(rows), -np.eye(rows)]),
        np.concatenate([p.bounds[:, 0], np.zeros(2 * rows)]),
        np.concatenate([p.bounds[:, 1], np.full(2 * rows, np.inf)]),
    )


def highs_solver() -> Solver:
    highs = new_highs()

    def solve(p: Problem) -> np.ndarray | None:
        hessian, linear, matrix, lower, upper = with_overflow(p)
        z, status = highs_qp(
            highs,
            hessian=hessian,
            linear=linear,
            matrix=matrix,
            target=p.target,
            lower=lower,
            upper=upper,
        )
        return z[: p.coefficients.shape[1]] if status == SolverStatus.SOLVED else None

    return solve


def proxsuite_solver() -> Solver:
    solvers: dict[int, object] = {}

    def solve(p: Problem) -> np.ndarray | None:
        hessian, linear, matrix, lower, upper = with_overflow(p)
        upper = np.minimum(upper, 1e20)  # proxsuite's infinity
        qp = solvers.get(p.block)
        if qp is None:
            qp = proxsuite.proxqp.dense.QP(len(linear), len(p.target), 0, True)
            qp.settings.eps_abs = 1e-9
            qp.settings.verbose = False
            qp.settings.initial_guess = (
                proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            )
            qp.init(np.diag(hessian), linear, matrix, p.target, None, None, None, lower, upper)
            solvers[p.block] = qp
        else:
            qp.update(np.diag(hessian), linear, matrix, p.target, None, None, None, lower, upper)
        qp.solve()
        solved = qp.results.info.status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
        return np.array(qp.results.x[: p.coefficients.shape[1]]) if solved else None

    return solve


def active_set_solver() -> Solver:
    held: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def solve(p: Problem) -> np.ndarray | None:
        columns = p.coefficients.shape[1]
        active = held.get(p.block, (np.zeros(columns, bool), np.zeros(columns, bool)))
        two = np.full(columns, 2.0)
        pivoted = pivot(two, np.zeros(columns), p.coefficients, p.target, p.bounds, active=active)
        if pivoted is None:
            held.pop(p.block, None)
            return None
        x, _, held[p.block] = pivoted
        return x

    return solve


def compare_solvers(label: str, found: list[Problem], frames: int) -> None:
    """Section 3 on one trial's programmes."""
    print(f'\n3. the p = 2 programmes of {label}: {len(found)} blocks of {frames} frames')
    reference = [highs_solver()(p) for p in found]
    for name, make in (
        ('DAQP (ours)', daqp_solver),
        ('proxsuite', proxsuite_solver),
        ('HiGHS', highs_solver),
        ('active set (earlier)', active_set_solver),
    ):
        solve = make()
        started = time.perf_counter()
        results = [solve(p) for p in found]
        seconds = (time.perf_counter() - started) / frames
        pairs = [(x, r) for x, r in zip(results, reference, strict=True) if x is not None]
        worst = max((float(np.abs(x - r).max()) for x, r in pairs if r is not None), default=0.0)
        failed = sum(x is None for x in results)
        print(
            f'   {name:22} {seconds * 1e3:7.3f} ms per frame, largest |a - HiGHS| {worst:.1e}, '
            f'unsolved {failed} of {len(found)}'
        )


def side_step() -> tuple[StaticOptimization, np.ndarray, np.ndarray, np.ndarray]:
    """CusToM's side step through our offline IK and ID: its optimisation, q, u, tau (F, n)."""
    settings = ModelSettings(model=str(CUSTOM / 'SideStep_Processed' / 'BiomechanicalModel.mat'))
    logging.disable(logging.WARNING)
    capture = read_c3d(CUSTOM / 'ChgtDirection04.c3d')
    logging.disable(logging.NOTSET)
    ik = model_inverse_kinematics(load_model(settings), capture.markers.labels)
    streamed = run_capture_dynamics(ik, capture, {'1': 'LFoot', '2': 'RFoot'})
    optimization = load_static_optimization(settings, physiology=False)
    kinematics = streamed.kinematics
    return optimization, kinematics.q, kinematics.u, streamed.tau


def side_step_section() -> None:
    """Section 2, then section 3 on both trials' programmes."""
    optimization, q, u, tau = side_step()
    seconds, overflowing = np.zeros(len(q)), np.zeros(len(q), dtype=bool)
    for _ in range(PASSES):
        fresh = load_static_optimization(
            ModelSettings(model=str(CUSTOM / 'SideStep_Processed' / 'BiomechanicalModel.mat')),
            physiology=False,
        )
        solutions = [fresh.solve(q[k], u[k], tau[k]) for k in range(len(q))]
        times = np.array([s.seconds for s in solutions])
        seconds = times if not seconds.any() else np.minimum(seconds, times)
        overflowing = np.array([s.status == SolverStatus.OVERFLOW for s in solutions])
    worst = float(np.percentile(seconds[overflowing], 99)) if overflowing.any() else 0.0
    print(
        f'\n2. CusToM side step, p = 2: {np.mean(seconds) * 1e3:.3f} ms per frame '
        f'({len(q)} frames); the {int(overflowing.sum())} overflowing: median '
        f'{np.median(seconds[overflowing]) * 1e3:.3f} ms, p99 {worst * 1e3:.3f} ms '
        f'(target <= {TARGET_OVERFLOW * 1e3:g} ms: {verdict(worst <= TARGET_OVERFLOW)})'
    )
    compare_solvers('CusToM side step', problems(optimization, q, u, tau), len(q))


def path_seconds(paths: MusclePaths, q: np.ndarray) -> float:
    """Best of PASSES of the mean time of ``paths.frame`` over the frames of (F, n) q, s."""
    best = np.inf
    for _ in range(PASSES):
        start = time.perf_counter()
        for frame in q:
            paths.frame(frame)
        best = min(best, (time.perf_counter() - start) / len(q))
    return best


def main() -> int:
    paths, actuators, kinematics, loads = so_trial()
    opensim = opensim_run('opensim_so.py', FOLDER)
    reference = None
    if opensim is None:
        print('OpenSim column skipped: no .venv-opensim (`make bench` makes it)')
    else:
        reference = float(opensim['seconds']) / int(opensim['frames'])
        print(
            f'OpenSim {opensim["version"]} StaticOptimization: {reference * 1e3:.1f} ms per frame '
            f'({opensim["frames"]} frames)'
        )
    print('1. gait2392 SO trial')
    for label, criterion, target in (
        ('polynomial p = 2 (DAQP)', PolynomialCriterion(2.0), TARGET_P2),
        ('polynomial p = 3 (SQP)', PolynomialCriterion(3.0), None),
        ('min/max (HiGHS)', MinMax(), TARGET_MIN_MAX),
    ):
        optimization = StaticOptimization(paths, actuators, criterion=criterion)
        best = np.inf
        for _ in range(PASSES):
            trial = run_static_optimization(
                optimization, kinematics, loads, step_interval=10, start=0.5, end=1.999
            )
            best = min(best, float(np.mean(trial.seconds)))
        ratio = f', {reference / best:.0f}x OpenSim' if reference else ''
        statuses = {str(s): trial.status.count(s) for s in set(trial.status)}
        goal = ''
        if target is not None:
            met = best <= target and (
                target != TARGET_P2 or not reference or (reference / best >= TARGET_OPENSIM)
            )
            goal = (
                f' (target <= {target * 1e3:g} ms'
                + (f' and >= {TARGET_OPENSIM:g}x OpenSim' if target == TARGET_P2 else '')
                + f': {verdict(met)})'
            )
        print(f'   ours, {label}: {best * 1e3:.3f} ms per frame{ratio}{goal}  {statuses}')
        if label.startswith('polynomial p = 2'):
            found = problems(optimization, trial.q, trial.u, trial.tau)
    arms = path_seconds(paths, trial.q)
    print(
        f'   lengths and moment arms of the {len(paths.muscles)} muscles alone: '
        f'{arms * 1e3:.3f} ms per frame (target <= {TARGET_ARMS * 1e3:g} ms: '
        f'{verdict(arms <= TARGET_ARMS)})'
    )
    side_step_section()
    compare_solvers('gait2392 SO trial', found, len(trial.q))
    return 0


if __name__ == '__main__':
    sys.exit(main())
