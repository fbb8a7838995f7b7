"""MusIC against full static optimisation on gait2392's SO trial (151 frames at 100 Hz).

For densities (k1, k2) = (3,3), (4,4), (6,6), (8,8): the database (nodes, build
time on every core, or read from the cache), and, frame by frame over the
trial, MusIC's recruitment against the full static optimisation it stands in
for (p = 2 on activations, muscle physiology on, gait2392's residuals):
accuracy (cost sum a^2 relative to the optimum, per-muscle force RMS against
each muscle's peak, correlation of the summed force) and time per frame, both
with the moment arms and capacities (``coefficients``, the same for both) and
for the recruitment alone (MusIC: interpolation, scaling, blending and
correction; static optimisation: its programme). Times are the fastest of
three passes over the trial. A build time marked * is the one stored with a
cached database (the build that made it). Then MusIC for the costlier
criteria, p = 3 and min/max, its databases solved with them, per frame
against the static optimisation of the same criterion.
"""

from __future__ import annotations

import functools
import sys
import time
from typing import TYPE_CHECKING

import numpy as np
from static_optimization import so_trial

from kinestream.core.muscles.music.build import build_database
from kinestream.core.muscles.music.recruiter import Music
from kinestream.core.muscles.recruitment.criteria import MinMax, PolynomialCriterion
from kinestream.core.muscles.recruitment.optimization import StaticOptimization
from kinestream.core.muscles.so_tool import run_static_optimization
from kinestream.launch.music import progress_bar

if TYPE_CHECKING:
    from collections.abc import Callable

    from kinestream.core.capture.opensim_files import Table
    from kinestream.core.model.actuators import Actuator
    from kinestream.core.model.external_loads import ExternalLoads
    from kinestream.core.muscles.paths import MusclePaths
    from kinestream.core.muscles.recruitment.criteria import Criterion
    from kinestream.core.muscles.so_tool import TrialRecruitment

DENSITIES = ((3, 3), (4, 4), (6, 6), (8, 8))
TARGET_SPEED, TARGET_COST, TARGET_MEDIAN = 3.0, 1.025, 0.04  # x SO, cost/opt, error
# min/max node problems are linear programmes (~4 ms each): (6,6) would take ~15 min to build
OTHER = (('p = 3', PolynomialCriterion(3.0), ((3, 3), (6, 6))), ('min/max', MinMax(), ((3, 3),)))
PASSES = 3
WINDOW = {'step_interval': 10, 'start': 0.5, 'end': 1.999}


def fastest(frames: list[tuple[np.ndarray, ...]], solve: Callable[..., object]) -> float:
    """Seconds per frame, the fastest of PASSES passes over the frames."""
    best = np.inf
    for _ in range(PASSES):
        started = time.perf_counter()
        for frame in frames:
            solve(*frame)
        best = min(best, (time.perf_counter() - started) / len(frames))
    return float(best)


def accuracy(trial: TrialRecruitment, optimum: TrialRecruitment) -> tuple[float, ...]:
    """Cost ratio mean and largest, share of muscles past 5% RMS/peak, median, correlation."""
    cost = (trial.activations**2).sum(axis=1) / (optimum.activations**2).sum(axis=1)
    rms = np.sqrt(np.mean((trial.forces - optimum.forces) ** 2, axis=0))
    share = rms / np.abs(optimum.forces).max(axis=0)
    summed = np.corrcoef(trial.forces.sum(axis=1), optimum.forces.sum(axis=1))[0, 1]
    return (
        float(cost.mean()),
        float(cost.max()),
        float(np.mean(share > 0.05)),
        float(np.median(share)),
        float(summed),
    )


def music_stage(
    music: Music, q: np.ndarray, coefficients: np.ndarray, optimal: np.ndarray, tau: np.ndarray
) -> object:
    """MusIC's own work on a frame whose coefficients are known: estimate, then correct."""
    toward = music.toward(q, coefficients, tau)
    return music.optimization.recruit(coefficients, optimal, tau, toward=toward)


def main() -> int:
    paths, actuators, kinematics, loads = so_trial()
    optimization = StaticOptimization(paths, actuators)
    optimum = run_static_optimization(optimization, kinematics, loads, **WINDOW)
    states = list(zip(optimum.q, optimum.u, optimum.tau, strict=True))
    coefficients = [optimization.coefficients(q, u) for q, u, _ in states]
    staged = [(c, o, tau) for (c, o), (_, _, tau) in zip(coefficients, states, strict=True)]
    so_frame = fastest(states, optimization.solve)
    so_stage = fastest(staged, optimization.recruit)
    print(
        f'static optimisation, p = 2: {so_frame * 1e3:.3f} ms per frame, '
        f'{so_stage * 1e3:.3f} ms of it recruiting ({len(states)} frames)'
    )
    header = (
        'density   nodes  build s  | ms/frame  x SO | recruit ms  x SO | '
        'cost/opt mean  max | muscles >5%  median | corr'
    )
    print(header)
    verdicts = []
    for density in DENSITIES:
        with progress_bar() as progress:
            database = build_database(optimization, density=density, progress=progress)
        build = f'{database.seconds:7.1f}' + ('*' if database.from_cache else ' ')
        music = Music(StaticOptimization(paths, actuators), database)
        trial = run_static_optimization(music, kinematics, loads, **WINDOW)
        frame = fastest(states, music.solve)
        recruit = fastest(
            [(q, *rest) for (q, _, _), rest in zip(states, staged, strict=True)],
            functools.partial(music_stage, music),
        )
        mean, largest, past, median, correlation = accuracy(trial, optimum)
        statuses = {str(s): trial.status.count(s) for s in set(trial.status)}
        print(
            f'{density!s:8s} {database.nodes:7d} {build}  | {frame * 1e3:8.3f} '
            f'{so_frame / frame:5.2f} | {recruit * 1e3:10.3f} {so_stage / recruit:5.2f} | '
            f'{mean:13.4f} {largest:5.3f} | {past:11.0%} {median:7.1%} | {correlation:.4f}'
            f'  {statuses}'
        )
        if mean <= TARGET_COST and median <= TARGET_MEDIAN:
            verdicts.append((so_frame / frame, density))
    fastest_ok = max(verdicts, default=(0.0, None))
    met = fastest_ok[0] >= TARGET_SPEED
    print(
        f"target: >= {TARGET_SPEED:g}x static optimisation at (6, 6)'s error or better (mean "
        f'cost/opt <= {TARGET_COST}, median muscle error <= {TARGET_MEDIAN:.0%}): '
        + (
            f'met at {fastest_ok[1]}'
            if met
            else f'NOT met: at that error MusIC is {fastest_ok[0]:.2f}x (its speed is given up; '
            'for p = 2 use static optimisation)'
        )
    )
    other_criteria(paths, actuators, kinematics, loads)
    return 0


def criterion_cost(criterion: Criterion, activations: np.ndarray) -> np.ndarray:
    """(F,) the criterion's value of each frame's activations."""
    if isinstance(criterion, MinMax):
        return np.asarray(activations.max(axis=1))
    return np.asarray((activations**criterion.p).sum(axis=1))


def other_criteria(
    paths: MusclePaths, actuators: tuple[Actuator, ...], kinematics: Table, loads: ExternalLoads
) -> None:
    """MusIC for the costlier criteria (its databases solved with them), per frame."""
    print('criterion   density | SO ms/frame | MusIC ms/frame  x SO | cost/opt mean  max')
    for label, criterion, densities in OTHER:
        optimization = StaticOptimization(paths, actuators, criterion=criterion)
        optimum = run_static_optimization(optimization, kinematics, loads, **WINDOW)
        states = list(zip(optimum.q, optimum.u, optimum.tau, strict=True))
        so_frame = fastest(states, optimization.solve)
        for density in densities:
            with progress_bar() as progress:
                database = build_database(optimization, density=density, progress=progress)
            music = Music(StaticOptimization(paths, actuators, criterion=criterion), database)
            trial = run_static_optimization(music, kinematics, loads, **WINDOW)
            frame = fastest(states, music.solve)
            cost = criterion_cost(criterion, trial.activations) / criterion_cost(
                criterion, optimum.activations
            )
            print(
                f'{label:10s} {density!s:8s} | {so_frame * 1e3:11.3f} | {frame * 1e3:14.3f} '
                f'{so_frame / frame:5.1f} | {cost.mean():13.4f} {cost.max():5.3f}'
            )


if __name__ == '__main__':
    sys.exit(main())
