"""The source's fitness reproduced, its unsafe count checked by its own rule; DE, sensitivity."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np
import pytest

from kinestream.core.ride.envelope import EAGER_2016, evaluate
from kinestream.core.ride.fitness import (
    PERIOD,
    SOURCE_ENVELOPE,
    _source_unsafe,
    envelope_fitness,
    source_fitness,
)
from kinestream.core.ride.global_formulation import (
    ride_model,
    seat_rotations,
    seat_states,
    solve_global,
)
from kinestream.core.ride.optimization import optimize, sensitivity
from kinestream.core.ride.parameters import PROFILE_PARAMETERS, STANDARD_GRAVITY
from kinestream.core.ride.profiles import profile_jets

if TYPE_CHECKING:
    from kinestream.core.ride.parameters import Winx


def source_counter(signal: np.ndarray) -> float:
    """The source's unsafe count its own way: a counter per axis and limit, reset when safe."""
    total = 0.0
    limits = {0: (-1.5, 5.0), 1: (-2.5, 2.5), 2: (-1.5, 5.0)}
    for axis, (low, high) in limits.items():
        for beyond in (lambda a, h=high: a > h, lambda a, lo=low: a < lo):
            counter = 0
            for value in signal[:, axis]:
                if beyond(value):
                    counter += 1
                else:
                    if counter > 7.5:
                        total += counter - 7.5
                    counter = 0
    return total


def brute_violations(force: np.ndarray, period: float) -> np.ndarray:
    """(N, 6) the envelope's rule by its definition, every run of every length tried.

    Sample j of a side is beyond the envelope when some run of samples i..j
    ending at it stays above a level that the run's duration (j - i + 1)
    periods does not allow: min(signal[i..j]) > allowed((j - i + 1) period),
    allowed log-linear in duration between Table 1's rows, held beyond them.
    """
    signal = np.concatenate([force.T, -force.T])  # x+, y+, z+, x-, y-, z-
    count = signal.shape[1]
    durations, levels = EAGER_2016.durations, EAGER_2016.levels
    exposure = np.log(np.maximum(np.arange(1, count + 1) * period, durations[0]))
    allowed = np.stack([np.interp(exposure, np.log(durations), side) for side in levels])
    beyond = np.zeros((count, len(signal)), dtype=bool)
    for j in range(count):
        lowest = np.minimum.accumulate(signal[:, j::-1], axis=1)  # min over j - k .. j
        beyond[j] = (lowest > allowed[:, : j + 1]).any(axis=1)
    return beyond


def pinocchio_specific_force(winx: Winx, t: np.ndarray) -> np.ndarray:
    """(N, 3) the felt force along the source optimum by the Pinocchio model, g on the passenger."""
    ride = ride_model(winx.geometry, winx.inertia)
    solution = solve_global(ride, profile_jets(winx.optimum, t), t)
    accel = seat_states(ride, solution.q, solution.v, solution.a)[:, 2]
    felt = accel + np.array([0.0, 0.0, STANDARD_GRAVITY])
    return np.einsum('nji,nj->ni', seat_rotations(ride, solution.q), felt) / STANDARD_GRAVITY


def test_source_optimum_reproduced(winx: Winx) -> None:
    reported = winx.source['fitness']['reported_best']
    terms = source_fitness(winx.geometry).terms(winx.optimum)
    assert terms.total == pytest.approx(reported['fitness'], abs=1e-3)
    seconds = terms.fun_seconds
    for k, key in enumerate(('sec_vel_x_h', 'sec_vel_x_l', 'sec_vel_z_h', 'sec_vel_z_l')):
        assert seconds[k] == pytest.approx(reported[key])
    assert terms.unsafe == reported['sec_not_safety'] == 0
    assert terms.jerk == pytest.approx(reported['avg_jerk'], rel=1e-6)


@pytest.mark.parametrize('seed', [0, 1, 2, 3])
def test_source_unsafe_count_equals_the_source_counter(seed: int) -> None:
    rng = np.random.default_rng(seed)
    signal = np.cumsum(rng.normal(0.0, 0.6, (900, 3)), axis=0) / 3 + [1.0, 0.0, 1.0]
    mask = evaluate(SOURCE_ENVELOPE, signal, PERIOD).violated
    expected = source_counter(signal)
    assert expected > 0
    assert _source_unsafe(mask) == pytest.approx(expected)


def test_fitness_of_a_singular_profile_is_infinite(winx: Winx) -> None:
    vector = dataclasses.replace(winx.optimum, alpha_s=0.45).vector
    assert source_fitness(winx.geometry)(vector) == np.inf


def test_envelope_fitness_counts_each_unsafe_sample_once(winx: Winx) -> None:
    # the source's criterion sees no unsafe sample; the full envelope, on a - g, sees many,
    # often on two sides at once (x- and y+): 1000 per sample, each counted once
    fitness = envelope_fitness(winx.geometry)
    terms = fitness.terms(winx.optimum)
    beyond = brute_violations(pinocchio_specific_force(winx, fitness.times), PERIOD)
    assert terms.unsafe == np.count_nonzero(beyond.any(axis=1))
    assert terms.unsafe < np.count_nonzero(beyond)  # fewer samples than side-samples
    # the same fun and comfort terms as the source's criterion (whose unsafe count is 0)
    source = source_fitness(winx.geometry).terms(winx.optimum)
    assert terms.total == pytest.approx(source.total + 1000 * terms.unsafe, rel=1e-12)


def test_envelope_verdict_of_the_source_optimum_side_by_side(winx: Winx) -> None:
    # every side-sample of the 900 beyond the envelope (564 of them), against the definition
    fitness = envelope_fitness(winx.geometry)
    force = pinocchio_specific_force(winx, fitness.times)
    verdict = evaluate(EAGER_2016, force, PERIOD)
    np.testing.assert_array_equal(verdict.violated, brute_violations(force, PERIOD))


def test_differential_evolution_finds_a_reduced_optimum(winx: Winx) -> None:
    # omega_s and omega_5 free, the rest at the source's optimum, against an exhaustive grid
    fitness = source_fitness(winx.geometry)
    held = {name: getattr(winx.optimum, name) for name in ('alpha_s', 'omega_1', 'omega_6')}
    free = [PROFILE_PARAMETERS.index(name) for name in ('omega_s', 'omega_5')]
    grid = np.linspace(winx.bounds[free, 0], winx.bounds[free, 1], 25)
    vector = winx.optimum.vector
    best = np.inf
    for omega_s in grid[:, 0]:
        for omega_5 in grid[:, 1]:
            vector[free] = omega_s, omega_5
            best = min(best, fitness(vector))
    optimum = optimize(
        fitness, winx.bounds, generations=25, population=30, seed=3, workers=2, fixed=held
    )
    assert optimum.fitness.total <= best + 1e-9
    for name, value in held.items():
        assert getattr(optimum.profile, name) == value
    assert np.all(optimum.profile.vector >= winx.bounds[:, 0])
    assert np.all(optimum.profile.vector <= winx.bounds[:, 1])


def test_sensitivity_omega_s_and_omega_5_dominate(winx: Winx) -> None:
    result = sensitivity(
        source_fitness(winx.geometry), winx.optimum, winx.bounds, samples=80, seed=0, workers=2
    )
    dominant = {PROFILE_PARAMETERS[k] for k in np.argsort(result.local_mean)[-2:]}
    assert dominant == {'omega_s', 'omega_5'}
