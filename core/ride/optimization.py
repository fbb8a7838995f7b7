"""Motion-profile optimisation by differential evolution, and the fitness's sensitivity.

Differential evolution is scipy's (``rand/1/bin``, the source's F = 0.7 and
CR = 0.8, population 60 for five parameters), evaluated on every core through
a forkserver pool (workers never inherit a running ROS node's or BLAS's
threads). Sensitivity is Monte Carlo, seeded: one parameter at a time drawn
around a centre profile (normal, a fraction of its search range, kept in
the box), the spread of the fitness it causes; and over the whole box, the
rank correlation of each parameter with the fitness.
"""

from __future__ import annotations

import multiprocessing
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import differential_evolution
from scipy.stats import spearmanr

from kinestream.core.ride.parameters import PROFILE_PARAMETERS, Profile

if TYPE_CHECKING:
    from collections.abc import Callable

    import numpy.typing as npt

    from kinestream.core.ride.fitness import Fitness, RideFitness

    FloatArray = npt.NDArray[np.float64]

MUTATION = 0.7
RECOMBINATION = 0.8
POPULATION = 60


@dataclass(frozen=True, slots=True)
class Optimum:
    """The best profile differential evolution found.

    Attributes:
        profile: the best profile.
        fitness: its fitness and terms.
        evaluations: fitness evaluations made.
        generations: generations run.

    """

    profile: Profile
    fitness: Fitness
    evaluations: int
    generations: int


def workers_count() -> int:
    """The cores this process may use."""
    return len(os.sched_getaffinity(0))


def optimize(
    fitness: RideFitness,
    bounds: FloatArray,
    *,
    generations: int = 100,
    population: int = POPULATION,
    seed: int = 0,
    workers: int | None = None,
    fixed: dict[str, float] | None = None,
    progress: Callable[[FloatArray, float], None] | None = None,
) -> Optimum:
    """The profile of least fitness within ``bounds`` by differential evolution.

    Args:
        fitness: what to minimise (picklable, for the workers).
        bounds: (5, 2) box of (alpha_s m, omega_s, omega_1, omega_5, omega_6 rad/s).
        generations: at most this many generations.
        population: individuals per generation (at least 5 per free parameter).
        seed: of the initial population and the evolution.
        workers: processes (every core by default; 1 to stay in this process).
        fixed: parameters held at a value (a reduced problem), by name.
        progress: called after each generation with the best vector and fitness.

    """
    bounds = np.asarray(bounds, dtype=np.float64)
    fixed = dict(fixed or {})
    unknown = set(fixed) - set(PROFILE_PARAMETERS)
    if unknown:
        msg = f'ride optimisation: no parameter {", ".join(sorted(unknown))}'
        raise ValueError(msg)
    free = [k for k, name in enumerate(PROFILE_PARAMETERS) if name not in fixed]
    template = np.array([fixed.get(name, np.nan) for name in PROFILE_PARAMETERS])
    objective = _Reduced(fitness, template, free)
    count = workers_count() if workers is None else workers

    def callback(intermediate_result: object) -> None:
        if progress is not None:
            x = np.asarray(intermediate_result.x)  # type: ignore[attr-defined]
            progress(objective.full(x), float(intermediate_result.fun))  # type: ignore[attr-defined]

    options = {
        'strategy': 'rand1bin',
        'mutation': MUTATION,
        'recombination': RECOMBINATION,
        'popsize': max(1, population // len(free)),
        'maxiter': generations,
        'seed': seed,
        'polish': False,  # the fitness counts samples: piecewise constant, no gradient
        'init': 'latinhypercube',
        'tol': 0.0,
        'callback': callback,
    }
    if count > 1:
        context = multiprocessing.get_context('forkserver')
        with context.Pool(count) as pool:
            result = differential_evolution(
                objective, bounds[free], workers=pool.map, updating='deferred', **options
            )
    else:
        result = differential_evolution(objective, bounds[free], **options)
    best = Profile.of(objective.full(result.x), alpha_6=fitness.alpha_6)
    return Optimum(
        profile=best,
        fitness=fitness.terms(best),
        evaluations=int(result.nfev),
        generations=int(result.nit),
    )


class _Reduced:
    """The fitness of the free parameters, the others held (picklable)."""

    def __init__(self, fitness: RideFitness, template: FloatArray, free: list[int]) -> None:
        self.fitness, self.template, self.free = fitness, template, free

    def full(self, x: FloatArray) -> FloatArray:
        """(5,) every parameter from the free ones."""
        vector = self.template.copy()
        vector[self.free] = x
        return vector

    def __call__(self, x: FloatArray) -> float:
        return self.fitness(self.full(x))


@dataclass(frozen=True, slots=True)
class Sensitivity:
    """How much each parameter moves the fitness (:data:`PROFILE_PARAMETERS` order).

    Attributes:
        local: (5,) standard deviation of the fitness when only that parameter
            is drawn around the centre.
        local_mean: (5,) mean change of the fitness from the centre's, same draws.
        rank_correlation: (5,) Spearman correlation of each parameter with
            the fitness over draws of all parameters in the whole box.
        samples: draws per parameter (local) and in the box (global).

    """

    local: FloatArray
    local_mean: FloatArray
    rank_correlation: FloatArray
    samples: int


def sensitivity(
    fitness: RideFitness,
    centre: Profile,
    bounds: FloatArray,
    *,
    samples: int = 200,
    spread: float = 0.05,
    seed: int = 0,
    workers: int | None = None,
) -> Sensitivity:
    """Monte Carlo sensitivity of ``fitness`` around ``centre`` and over the box ``bounds``.

    Args:
        fitness: the fitness.
        centre: the profile the local draws are around.
        bounds: (5, 2) the search box.
        samples: draws per parameter, and in the box.
        spread: the local draws' standard deviation, as a fraction of the range.
        seed: of the draws.
        workers: processes (every core by default).

    """
    bounds = np.asarray(bounds, dtype=np.float64)
    rng = np.random.default_rng(seed)
    count = len(PROFILE_PARAMETERS)
    width = bounds[:, 1] - bounds[:, 0]
    base = centre.vector
    local = np.repeat(base[None], count * samples, axis=0)
    for k in range(count):
        draws = base[k] + spread * width[k] * rng.standard_normal(samples)
        local[k * samples : (k + 1) * samples, k] = np.clip(draws, *bounds[k])
    box = bounds[:, 0] + width * rng.random((samples, count))
    values = _evaluate(fitness, np.vstack([local, box]), workers)
    reference = fitness(base)
    changes = values[: count * samples].reshape(count, samples) - reference
    finite = np.isfinite(values[count * samples :])
    correlation = np.array(
        [
            spearmanr(box[finite, k], values[count * samples :][finite]).statistic
            for k in range(count)
        ]
    )
    return Sensitivity(
        local=np.nanstd(np.where(np.isfinite(changes), changes, np.nan), axis=1),
        local_mean=np.nanmean(np.where(np.isfinite(changes), changes, np.nan), axis=1),
        rank_correlation=correlation,
        samples=samples,
    )


def _evaluate(fitness: RideFitness, vectors: FloatArray, workers: int | None) -> FloatArray:
    """The fitness of each row of ``vectors``, on ``workers`` processes."""
    count = workers_count() if workers is None else workers
    if count > 1:
        with multiprocessing.get_context('forkserver').Pool(count) as pool:
            return np.array(pool.map(fitness, list(vectors), chunksize=32))
    return np.array([fitness(v) for v in vectors])
