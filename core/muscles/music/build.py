"""MusIC's databases built: every table's node problems solved, on every core.

For each coordinate j that muscles cross, a grid of configurations (see
:mod:`kinestream.core.muscles.music`); at each node, the static optimisation
of j's muscles alone for +tau_ref and -tau_ref on j, stored as activation
shares. The nodes are solved in tasks of :data:`CHUNK`, in this process or
in worker processes started from a fresh server process (multiprocessing's
forkserver), each handed the build's :class:`Job` once, when it starts.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import queue
import time
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from kinestream.core.errors import ModelError
from kinestream.core.muscles.music.cache import database_key, default_cache
from kinestream.core.muscles.music.storage import JointTable, MusicDatabase
from kinestream.core.muscles.paths import MusclePaths
from kinestream.core.muscles.recruitment.optimization import StaticOptimization
from kinestream.core.muscles.recruitment.solution import SolverStatus

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence
    from multiprocessing.process import BaseProcess
    from multiprocessing.queues import Queue
    from pathlib import Path

    import numpy.typing as npt

    from kinestream.core.muscles.recruitment.criteria import Criterion

    FloatArray = npt.NDArray[np.float64]
    IntArray = npt.NDArray[np.intp]
    #: Nodes [start, stop) of table r.
    Task = tuple[int, int, int]
    #: Table r, the first node, shares (2, nodes, W) and the overflowed and failed problems.
    Result = tuple[int, int, npt.NDArray[np.float32], int, int]
    #: Called as the build goes with (nodes solved so far, nodes in all).
    Progress = Callable[[int, int], None]

LOG = logging.getLogger(__name__)
DEFAULT_DENSITY = (4, 4)  # CusToM's default DatabaseDensity
REFERENCE_TORQUE = 100.0  # N m, CusToM's C_database
CHUNK = 64  # grid nodes per task
WAIT = 1.0  # s between checks that the workers still run while waiting for a result


@dataclass(frozen=True, slots=True)
class Layout:
    """A table's grid before it is solved.

    Attributes:
        coordinate: index of the coordinate j in the model's coordinates.
        axes: (D,) coordinates of the grid's axes, j first.
        grids: per axis its values, rad or m.
        muscles: (W,) the muscles crossing j.

    """

    coordinate: int
    axes: IntArray
    grids: tuple[FloatArray, ...]
    muscles: IntArray

    @property
    def size(self) -> int:
        """Nodes of the grid."""
        return int(np.prod([len(g) for g in self.grids]))


def layouts(optimization: StaticOptimization, density: tuple[int, int]) -> list[Layout]:
    """The grid of each coordinate the muscles cross (unlocked coordinates only)."""
    multibody = optimization.paths.multibody
    crossing = optimization.paths.structure()  # (M, n)
    crossing[:, multibody.locked] = False
    layouts = []
    for j in range(multibody.nq):
        muscles = np.flatnonzero(crossing[:, j])
        if not muscles.size:
            continue
        coupled = np.flatnonzero(crossing[muscles].any(axis=0))
        axes = np.array([j, *[k for k in coupled if k != j]], dtype=np.intp)
        grids = []
        for d, k in enumerate(axes):
            low, high = multibody.ranges[k]
            if not (np.isfinite(low) and np.isfinite(high) and high > low):
                msg = (
                    f'MusIC: coordinate {multibody.coordinates[k]} needs finite limits '
                    f'(it has [{low}, {high}])'
                )
                raise ModelError(msg)
            grids.append(np.linspace(low, high, density[0] if d == 0 else density[1]))
        layouts.append(Layout(j, axes, tuple(grids), muscles))
    return layouts


@dataclass(frozen=True, slots=True)
class Job:
    """A database build: what each worker needs, picklable (sent to each worker once).

    Attributes:
        paths: the muscles without their upper activation bound (CusToM's node
            problem: the shares are a pattern, rescaled to the torque online, and
            without an upper bound the reference torque never exceeds capacity).
        criterion: the node problems' criterion.
        physiology: the node problems' muscle physiology.
        layouts: the tables' grids.
        torque: |tau_ref|, N m (or N).

    """

    paths: MusclePaths
    criterion: Criterion
    physiology: bool
    layouts: list[Layout]
    torque: float

    @classmethod
    def of(cls, optimization: StaticOptimization, layouts: list[Layout], torque: float) -> Job:
        """The job of building ``layouts`` for ``optimization``."""
        paths = optimization.paths
        muscles = [replace(m, max_control=np.inf) for m in paths.muscles]
        return cls(
            paths=MusclePaths(paths.multibody, muscles),
            criterion=optimization.criterion,
            physiology=optimization.tendons is not None,
            layouts=layouts,
            torque=float(torque),
        )


class NodeSolver:
    """A job's node problems in one process, each table's optimisation made once."""

    def __init__(self, job: Job) -> None:
        self.job = job
        self._problems: dict[int, StaticOptimization] = {}

    def problem(self, layout: Layout) -> StaticOptimization:
        """The static optimisation of one table's nodes (its coordinate's torque alone)."""
        if layout.coordinate not in self._problems:
            name = self.job.paths.multibody.coordinates[layout.coordinate]
            self._problems[layout.coordinate] = StaticOptimization(
                self.job.paths,
                criterion=self.job.criterion,
                physiology=self.job.physiology,
                coordinates=[name],
            )
        return self._problems[layout.coordinate]

    def solve(self, task: Task) -> Result:
        """Shares (2, nodes, W) of nodes [start, stop) of table r; overflowed, failed problems."""
        r, start, stop = task
        job = self.job
        layout = job.layouts[r]
        problem = self.problem(layout)
        multibody = problem.paths.multibody
        rest = np.clip(0.0, multibody.ranges[:, 0], multibody.ranges[:, 1])
        speeds = np.zeros(multibody.nq)
        index = np.unravel_index(np.arange(start, stop), tuple(len(g) for g in layout.grids))
        values = np.stack([grid[i] for grid, i in zip(layout.grids, index, strict=True)], axis=1)
        shares = np.zeros((2, stop - start, len(layout.muscles)), dtype=np.float32)
        overflowed = failed = 0
        kept = {SolverStatus.SOLVED, SolverStatus.OVERFLOW}
        for node, configuration in enumerate(values):
            q = rest.copy()
            q[layout.axes] = configuration
            coefficients, optimal = problem.coefficients(q, speeds)
            for s, sign in enumerate((1.0, -1.0)):
                tau = np.zeros(multibody.nq)
                tau[layout.coordinate] = sign * job.torque
                solution = problem.recruit(coefficients, optimal, tau)
                a = solution.activations[layout.muscles]
                total = float(np.sum(a))
                if solution.status in kept and np.isfinite(total) and total > 0:
                    shares[s, node] = a / total
                    overflowed += solution.status == SolverStatus.OVERFLOW
                else:
                    failed += 1
        return r, start, shares, overflowed, failed


def _serve(job: Job, tasks: Queue[Task | None], results: Queue[Result | Exception]) -> None:
    """A worker process: solve the tasks it takes until a None, each result to ``results``.

    An error is handed to ``results`` (the build raises it) and ends the worker.
    """
    solver = NodeSolver(job)
    while (task := tasks.get()) is not None:
        try:
            results.put(solver.solve(task))
        except Exception as err:  # noqa: BLE001 - raised by the build, in the parent
            results.put(err)
            return


def _next_result(results: Queue[Result | Exception], workers: Sequence[BaseProcess]) -> Result:
    """The next result a worker hands over; a worker's error raised.

    Raises:
        RuntimeError: every worker ended (died) with results still missing.

    """
    while True:
        running = any(w.is_alive() for w in workers)  # before waiting: what ended, was sent
        try:
            result = results.get(timeout=WAIT)
        except queue.Empty:
            if running:
                continue
            msg = 'MusIC database: the worker processes ended before the build did'
            raise RuntimeError(msg) from None
        if isinstance(result, Exception):
            raise result
        return result


def _solve_tasks(
    job: Job, tasks: list[Task], *, workers: int, done: Callable[[Result], None]
) -> None:
    """Solve ``tasks``, in this process or on ``workers`` processes; ``done`` with each result.

    The workers start from a fresh server process, not from this one, which
    may run threads (rclpy's, BLAS's, a progress bar's) that a fork would copy
    mid-flight; each gets the job once, as its argument.
    """
    if workers <= 1:
        solver = NodeSolver(job)
        for task in tasks:
            done(solver.solve(task))
        return
    context = multiprocessing.get_context('forkserver')
    context.set_forkserver_preload([__name__])
    inbox: Queue[Task | None] = context.Queue()
    results: Queue[Result | Exception] = context.Queue()
    for item in [*tasks, *[None] * workers]:
        inbox.put(item)
    processes = [
        context.Process(target=_serve, args=(job, inbox, results), daemon=True)
        for _ in range(workers)
    ]
    try:
        for process in processes:
            process.start()
        for _ in tasks:
            done(_next_result(results, processes))
    finally:
        for process in processes:
            if process.is_alive():
                process.terminate()
            process.join()
        inbox.cancel_join_thread()  # tasks left when the build stopped early
        inbox.close()
        results.close()


def _solve_tables(
    optimization: StaticOptimization,
    layouts: list[Layout],
    reference_torque: float,
    *,
    workers: int,
    progress: Progress | None,
) -> list[JointTable]:
    sizes = [layout.size for layout in layouts]
    tasks = [(r, a, min(a + CHUNK, n)) for r, n in enumerate(sizes) for a in range(0, n, CHUNK)]
    shares = [
        np.zeros((2, n, len(layout.muscles)), np.float32)
        for layout, n in zip(layouts, sizes, strict=True)
    ]
    counts = np.zeros((len(layouts), 2), dtype=np.int64)  # overflowed, failed
    total, solved = sum(sizes), [0]

    def done(result: Result) -> None:
        r, start, part, overflowed, failed = result
        shares[r][:, start : start + part.shape[1]] = part
        counts[r] += (overflowed, failed)
        solved[0] += part.shape[1]
        if progress is not None:
            progress(solved[0], total)

    _solve_tasks(Job.of(optimization, layouts, reference_torque), tasks, workers=workers, done=done)
    return [
        JointTable(
            coordinate=layout.coordinate,
            axes=layout.axes,
            grids=layout.grids,
            muscles=layout.muscles,
            shares=table,
            overflowed=int(count[0]),
            failed=int(count[1]),
        )
        for layout, table, count in zip(layouts, shares, counts, strict=True)
    ]


def build_database(
    optimization: StaticOptimization,
    *,
    density: tuple[int, int] = DEFAULT_DENSITY,
    reference_torque: float = REFERENCE_TORQUE,
    cache: Path | None = None,
    workers: int | None = None,
    progress: Progress | None = None,
) -> MusicDatabase:
    """The MusIC database of a model, from the cache when it holds it.

    Args:
        optimization: the static optimisation MusIC stands in for: its model,
            muscles, criterion and physiology set the node problems.
        density: (k1, k2) grid values for the joint itself and for each coupled one.
        reference_torque: |tau_ref|, N m (or N for a translation).
        cache: directory of cached databases
            (:func:`~kinestream.core.muscles.music.cache.default_cache` when None).
        workers: processes (default: every core this process may use). They
            start from a fresh server process (multiprocessing's forkserver),
            so a script that builds a database on several workers must guard its
            entry point with ``if __name__ == '__main__':``, as multiprocessing
            requires (notebooks and ``python -m`` modules need nothing).
        progress: called as the nodes are solved with (nodes solved so far,
            nodes in all), e.g. to draw a progress bar; not when read from the cache.

    Raises:
        ModelError: a density below 2, a coupled coordinate without finite
            limits, or no coordinate crossed by a muscle.

    """
    k1, k2 = (int(k) for k in density)
    if min(k1, k2) < 2:  # noqa: PLR2004 - a grid needs its two ends
        msg = f'MusIC density {density}: each of k1, k2 must be at least 2'
        raise ModelError(msg)
    key = database_key(optimization, (k1, k2), reference_torque)
    path = (default_cache() if cache is None else cache) / f'music-{key}.npz'
    if path.exists():
        try:
            database = MusicDatabase.load(path)
        except ModelError as err:
            LOG.warning('%s; building it again', err)
        else:
            LOG.info('MusIC database from %s', path)
            return database
    grids = layouts(optimization, (k1, k2))
    if not grids:
        msg = 'MusIC: no unlocked coordinate is crossed by a muscle: nothing to tabulate'
        raise ModelError(msg)
    started = time.perf_counter()
    tables = _solve_tables(
        optimization,
        grids,
        reference_torque,
        workers=len(os.sched_getaffinity(0)) if workers is None else workers,
        progress=progress,
    )
    database = MusicDatabase(
        tables=tuple(tables),
        density=(k1, k2),
        reference_torque=float(reference_torque),
        key=key,
        seconds=time.perf_counter() - started,
    )
    try:
        database.save(path)
    except OSError as err:
        LOG.warning('MusIC database not cached (%s): it is used all the same', err)
    failed = sum(t.failed for t in tables)
    if failed:
        LOG.warning(
            'MusIC database %s: %d node problems failed (their shares are 0: those '
            'configurations rely on the correction)',
            (k1, k2),
            failed,
        )
    LOG.info(
        'MusIC database %s: %d nodes in %.1f s, cached as %s',
        (k1, k2),
        database.nodes,
        database.seconds,
        path,
    )
    return database
