"""The WINX ride: fitness, offline kinematics and monitor, the monitor node at 1 kHz, dynamics, DE.

Prints:
1. one fitness evaluation of a 180 s ride at 0.2 s (the source's criterion and
   the full envelope's), fastest of several; target <= 5 ms; and the source
   optimum's terms under both;
2. kinematics plus monitor offline over a 180 s ride at 100 Hz and 1 kHz
   (seat motion by jets, then the envelope's verdict), as a multiple of real
   time; target >= 1000x; the source optimum's verdict at 100 Hz (time beyond
   the envelope on some side, each sample once, and per side; the vertical
   load's mean and its longest continuous runs); and the online monitor's
   cost per sample in-process;
3. the monitor node judging a 1 kHz stream in real time (ride.py graph with
   recorder, 20 s): its per-sample processing time (receipt to publish, as
   each RideSafety message reports it), p50, p99, max; target p99 <= 1 ms,
   the period; and its stale verdicts (none once the stream has started);
4. dynamics: inverse dynamics along the ride; forward simulation with the
   drive forces, Baumgarte and projection, over 30 s and 180 s: constraint
   drift, trajectory error, wall time; with the drives' servos (10 rad/s)
   and with the feedforward forces alone (how long it follows within 1 mm);
5. differential evolution: the source's budget (13 generations of 60) on
   several seeds, a long run (100 generations), the full envelope's optimum,
   and the Monte Carlo sensitivity around the source's optimum.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kinestream.core.bag.cdr import deserialize
from kinestream.core.bag.reader import read_messages
from kinestream.core.graph import SAFETY
from kinestream.core.ride.dynamics import Stabilisation, drive_forces, simulate
from kinestream.core.ride.envelope import EAGER_2016, evaluate
from kinestream.core.ride.fitness import envelope_fitness, source_fitness
from kinestream.core.ride.global_formulation import ride_model
from kinestream.core.ride.monitor import SIDES, SafetyMonitor
from kinestream.core.ride.optimization import optimize, sensitivity
from kinestream.core.ride.parameters import PROFILE_PARAMETERS, Winx, load_winx
from kinestream.core.ride.profiles import times
from kinestream.core.ride.seat import profile_motion
from kinestream.launch import ride as ride_launch

if TYPE_CHECKING:
    from collections.abc import Callable

ROOT = Path(__file__).parents[1]
DATA = Path(os.environ.get('KINESTREAM_DATA', ROOT.parent / 'shared' / 'data'))
RIDE = DATA / 'winx' / 'winx_ride.json'
REPEATS = 20


def fastest(function: Callable[[], object], repeats: int = REPEATS) -> float:
    """Seconds of the fastest of ``repeats`` calls."""
    best = np.inf
    for _ in range(repeats):
        started = time.perf_counter()
        function()
        best = min(best, time.perf_counter() - started)
    return float(best)


def fitness_section(winx: Winx) -> None:
    print('1. fitness of a 180 s ride sampled every 0.2 s (900 samples, t = 0.2 .. 180 s)')
    for label, fitness in (
        ('source criterion', source_fitness(winx.geometry)),
        ('full envelope', envelope_fitness(winx.geometry)),
    ):
        vector = winx.optimum.vector
        seconds = fastest(lambda f=fitness, x=vector: f(x))
        print(f'   {label:17s} {seconds * 1e3:6.2f} ms   (target <= 5 ms: {5e-3 / seconds:.1f}x)')
        terms = fitness.terms(winx.optimum)
        print(
            f'     source optimum: fitness {terms.total:.4f}, unsafe {terms.unsafe:g} samples '
            f'= {terms.unsafe_seconds:.1f} s (fun {terms.fun_seconds.round(1).tolist()} s)'
        )


def offline_section(winx: Winx) -> None:
    print('2. kinematics + monitor offline, 180 s ride')
    for rate in (100, 1000):
        t = times(180.0, 1.0 / rate, start=0.0)

        def run(t: np.ndarray = t, rate: int = rate) -> None:
            motion = profile_motion(winx.geometry, winx.optimum, t, frame_orders=1)
            evaluate(EAGER_2016, motion.specific_force(winx.inertia.gravity), 1.0 / rate)

        seconds = fastest(run, 5)
        print(
            f'   {rate:5d} Hz: {seconds * 1e3:7.1f} ms = {180.0 / seconds:8.0f}x real time '
            f'(target >= 1000x)'
        )
    verdict_section(winx)
    t = times(20.0, 0.001, start=0.0)
    force = profile_motion(winx.geometry, winx.optimum, t).specific_force(winx.inertia.gravity)
    monitor = SafetyMonitor(EAGER_2016, period=0.001)
    costs = np.zeros(len(t))
    for k, sample in enumerate(force):
        started = time.perf_counter()
        monitor.update(t[k], sample)
        costs[k] = time.perf_counter() - started
    print(
        f'   online monitor in-process, 1 kHz: {np.median(costs) * 1e6:.0f} us median, '
        f'p99 {np.percentile(costs, 99) * 1e6:.0f} us per sample'
    )


def verdict_section(winx: Winx) -> None:
    period = 0.01
    t = times(180.0, period, start=0.0)
    force = profile_motion(winx.geometry, winx.optimum, t, frame_orders=1).specific_force(
        winx.inertia.gravity
    )
    verdict = evaluate(EAGER_2016, force, period)
    sides = ', '.join(
        f'{side} {seconds:.2f} s'
        for side, seconds in zip(SIDES, verdict.violated_seconds, strict=True)
        if seconds > 0
    )
    print(
        f'   source optimum at 100 Hz: beyond the envelope {verdict.beyond_seconds:.2f} s of '
        f'180 on some side (each sample once); per side {sides} '
        f'(sum {verdict.violated_seconds.sum():.2f} s)'
    )
    vertical = force[:, 2]
    window = round(12.0 / period)
    means = np.convolve(vertical, np.ones(window) / window, mode='valid')
    runs = ', '.join(
        f'>= {level:g} g {longest_run(vertical >= level) * period:.2f} s' for level in (2.0, 2.5)
    )
    print(
        f'   vertical load: mean {vertical.mean():.2f} g, 12 s means '
        f'{means.min():.2f}..{means.max():.2f} g; longest continuous runs {runs}; '
        f'z+ margin {verdict.margin[2]:+.2f} g (at {verdict.level[2]:.2f} g for '
        f'{verdict.exposure[2]:.2f} s)'
    )


def longest_run(mask: np.ndarray) -> int:
    """Samples in the longest run of true values of ``mask`` (N,)."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return int((np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)).max(initial=0))


def node_section() -> None:
    print('3. the monitor node on a 1 kHz stream in real time (20 s, ride.py graph, recorded)')
    with tempfile.TemporaryDirectory() as directory:
        bag = Path(directory) / 'bag'
        code = ride_launch.main(
            [
                '--ride',
                str(RIDE),
                '--duration',
                '20',
                '--period',
                '0.001',
                '--rate',
                '1',
                '--record',
                str(bag),
            ]
        )
        if code != 0:
            print(f'   ride.py failed ({code})')
            return
        verdicts = [
            deserialize(raw.data, SAFETY.type) for raw in read_messages(bag, topics=[SAFETY.name])
        ]
    processing = np.array([v.processing_time for v in verdicts if not v.stale])
    stale = sum(v.stale for v in verdicts)
    false = sum(v.stale for v in verdicts if v.samples)  # the stream never stopped
    p99 = np.percentile(processing, 99)
    print(
        f'   {len(processing)} verdicts ({stale} stale, {false} after the first sample): '
        f'processing median '
        f'{np.median(processing) * 1e3:.3f} ms, p99 {p99 * 1e3:.3f} ms, max '
        f'{processing.max() * 1e3:.3f} ms (target p99 <= 1 ms: {1e-3 / p99:.1f}x)'
    )


def dynamics_section(winx: Winx) -> None:
    print('4. dynamics (drive forces from inverse dynamics, DOP853 rtol = atol = 1e-10)')
    ride = ride_model(winx.geometry, winx.inertia)
    for duration in (30.0, 180.0):
        t = times(duration, 0.01, start=0.0)
        motion = profile_motion(winx.geometry, winx.optimum, t)
        started = time.perf_counter()
        forces = drive_forces(ride, t, motion.q[0], motion.q[1], motion.q[2])
        peak = np.abs(forces.drives).max(axis=0)
        print(
            f'   {duration:.0f} s: inverse dynamics {len(t)} samples in '
            f'{time.perf_counter() - started:.2f} s; peak |c1| {peak[0]:.0f} '
            f'N m, prism {peak[1]:.0f} N, c5 '
            f'{peak[2]:.0f} N m, c6 {peak[3]:.0f} N m'
        )
        for servo in (10.0, None):
            if servo is None and duration > 30.0:
                continue
            for stabilisation in Stabilisation:
                started = time.perf_counter()
                simulation = simulate(
                    ride,
                    forces,
                    motion.q[0, 0],
                    motion.q[1, 0],
                    stabilisation=stabilisation,
                    output_period=0.05,
                    servo_frequency=servo,
                )
                wall = time.perf_counter() - started
                reference = profile_motion(winx.geometry, winx.optimum, simulation.times)
                error = np.abs(simulation.q - reference.q[0]).max(axis=1)
                seat = np.linalg.norm(
                    reference.position[0] - seat_positions(winx, simulation.q), axis=1
                )
                label = f'servo {servo:g} rad/s' if servo else 'feedforward only'
                followed = (
                    simulation.times[np.argmax(seat > 1e-3)] if (seat > 1e-3).any() else duration
                )
                print(
                    f'     {stabilisation.value:10s} {label:17s}: drift |phi| max '
                    f'{simulation.position_drift.max():.1e} m, '
                    f'|J v| {simulation.velocity_drift.max():.1e} m/s; '
                    f'error max {error.max():.1e} rad|m, seat {seat.max():.1e} m '
                    f'(within 1 mm for {followed:.1f} s); {wall:.1f} s wall'
                )


def seat_positions(winx: Winx, q: np.ndarray) -> np.ndarray:
    """(N, 3) the seat point at coordinates q (N, 6)."""
    from kinestream.core.ride.mechanism import seat_chain  # noqa: PLC0415

    jet = np.zeros((4, *q.shape))
    jet[0] = q
    return seat_chain(winx.geometry, jet)[0][0]


def optimization_section(winx: Winx) -> None:
    print('5. differential evolution (F 0.7, CR 0.8, population 60, every core)')
    source = source_fitness(winx.geometry)
    reference = source.terms(winx.optimum)
    print(
        f'   source optimum {np.round(winx.optimum.vector, 4).tolist()}: '
        f'fitness {reference.total:.4f}'
    )
    for label, fitness, generations, seeds in (
        ('source criterion, source budget', source, 13, range(5)),
        ('source criterion, 100 generations', source, 100, range(2)),
        ('full envelope, 100 generations', envelope_fitness(winx.geometry), 100, range(2)),
    ):
        for seed in seeds:
            started = time.perf_counter()
            optimum = optimize(fitness, winx.bounds, generations=generations, seed=seed)
            terms = optimum.fitness
            print(
                f'   {label} (seed {seed}): {np.round(optimum.profile.vector, 4).tolist()} '
                f'fitness {terms.total:.2f} (fun {terms.fun_seconds.round(1).tolist()} s, '
                f'unsafe {terms.unsafe_seconds:.1f} s, jerk {terms.jerk:.0f}); '
                f'{optimum.evaluations} evaluations, {time.perf_counter() - started:.1f} s'
            )
    result = sensitivity(source, winx.optimum, winx.bounds, samples=200)
    print('   sensitivity around the source optimum (200 draws each, 5% of the range):')
    for k, name in enumerate(PROFILE_PARAMETERS):
        print(
            f'     {name:8s} mean change {result.local_mean[k]:+7.2f}, '
            f'spread {result.local[k]:6.2f}; '
            f'rank correlation over the box {result.rank_correlation[k]:+.2f}'
        )


def main() -> int:
    winx = load_winx(RIDE)
    fitness_section(winx)
    offline_section(winx)
    node_section()
    dynamics_section(winx)
    optimization_section(winx)
    return 0


if __name__ == '__main__':
    sys.exit(main())
