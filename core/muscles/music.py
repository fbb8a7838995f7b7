"""MusIC: muscle forces by interpolation in a database of optimisations, then correction.

The method of Muller, Pontonnier and Dumont ("The MusIC method: a fast and
quasi-optimal solution to the muscle forces estimation problem", Comput.
Methods Biomech. Biomed. Eng. 21(2), 2018; "MusIC method enhancement by a
sensitivity study of its performance", 2018), as CusToM implements it.

Offline, for each coordinate j that muscles cross, a database over a grid of
configurations: k1 values of q_j and k2 values of each coordinate muscularly
coupled to it (crossed by a muscle that crosses j), evenly spaced between
their limits, the other coordinates at 0 (clipped into their range) and every
speed 0. At each node, the static optimisation of the muscles crossing j alone
for a torque of +tau_ref, and of -tau_ref, on j (the other torques left free,
as CusToM does), stored as activation shares a / sum(a).

Online, at a state (q, u) with generalized forces tau:

1. each joint's shares, interpolated multilinearly in its table of the sign of
   tau_j (linearly extrapolated beyond the grid);
2. scaled to the torque with the current coefficients: a_j = s tau_j / (C_j . s),
   C_j the generalized force on j of each muscle at full activation (moment
   arm times its capacity at this state), so that j's muscles produce tau_j;
3. blended: a muscle crossing several joints takes the |tau_j|-weighted mean
   of its a_j;
4. corrected: the activations and controls nearest (least squares) to that
   estimate that produce every generalized force within the bounds, the
   static optimisation's programme with sum (x - estimate)^2 as its criterion
   (:meth:`StaticOptimization.recruit`); a frame beyond capacity overflows and
   is flagged as there.

Databases are built on all cores (workers forked from a fresh server process)
and cached on disk under a key of the model, the muscles, the settings and
the code version.
"""

from __future__ import annotations

import hashlib
import logging
import multiprocessing
import os
import pickle
import tempfile
import time
import zipfile
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from tqdm import tqdm

from kinestream.core.errors import ModelError
from kinestream.core.model import actuators, functions, multibody, osim
from kinestream.core.muscles import hill, recruitment
from kinestream.core.muscles import paths as muscle_paths
from kinestream.core.muscles.paths import MusclePaths
from kinestream.core.muscles.recruitment import OVERFLOW, SOLVED, StaticOptimization

if TYPE_CHECKING:
    from collections.abc import Sequence

    import numpy.typing as npt

    from kinestream.core.muscles.recruitment import Criterion, Solution

    FloatArray = npt.NDArray[np.float64]
    IntArray = npt.NDArray[np.intp]

LOG = logging.getLogger(__name__)
#: Changes whenever the database's content or layout changes: part of the cache key.
DATABASE_FORMAT = 3
DEFAULT_DENSITY = (4, 4)  # CusToM's default DatabaseDensity
REFERENCE_TORQUE = 100.0  # N m, CusToM's C_database
CHUNK = 64  # grid nodes per task of the pool
SHAPING_MODULES = (hill, muscle_paths, recruitment, actuators, functions, multibody, osim)


def default_cache() -> Path:
    """``$KINESTREAM_CACHE/music``, else ``$XDG_CACHE_HOME/kinestream/music`` (~/.cache)."""
    root = os.environ.get('KINESTREAM_CACHE')
    if root:
        return Path(root) / 'music'
    xdg = os.environ.get('XDG_CACHE_HOME') or str(Path.home() / '.cache')
    return Path(xdg) / 'kinestream' / 'music'


@dataclass(frozen=True, slots=True)
class JointTable:
    """One coordinate's database.

    Attributes:
        coordinate: index of the coordinate j in the model's coordinates.
        axes: (D,) coordinates of the grid's axes, j first.
        grids: per axis its values, rad or m (k1 for j, k2 for the others).
        muscles: (W,) the muscles crossing j.
        shares: (2, N, W) activation shares at +tau_ref then -tau_ref, nodes in
            C order over ``grids`` (N = prod of their lengths).
        overflowed: node problems (a node at one sign) whose muscles could not
            produce tau_ref: shares of the least overflow.
        failed: node problems without a solution: shares 0.

    """

    coordinate: int
    axes: IntArray
    grids: tuple[FloatArray, ...]
    muscles: IntArray
    shares: npt.NDArray[np.float32]
    overflowed: int = 0
    failed: int = 0

    @property
    def shape(self) -> tuple[int, ...]:
        """The grid's shape, one length per axis."""
        return tuple(len(g) for g in self.grids)


@dataclass(frozen=True, slots=True)
class MusicDatabase:
    """The per-coordinate tables of a model, with what they were built for."""

    tables: tuple[JointTable, ...]
    density: tuple[int, int]
    reference_torque: float
    key: str
    seconds: float = 0.0  # the build's time, s
    from_cache: bool = False  # read from the cache rather than built

    @property
    def nodes(self) -> int:
        """Grid nodes over all tables (each solved at both signs)."""
        return sum(int(np.prod(t.shape)) for t in self.tables)

    def save(self, path: Path) -> None:
        """Write to ``path`` (.npz), atomically: a partial file never takes its name."""
        arrays: dict[str, npt.NDArray[np.generic]] = {
            'meta': np.array(
                [DATABASE_FORMAT, *self.density, self.reference_torque, self.seconds],
                dtype=np.float64,
            ),
            'key': np.array(self.key),
        }
        for r, table in enumerate(self.tables):
            arrays[f'{r}_coordinate'] = np.array([table.coordinate, table.overflowed, table.failed])
            arrays[f'{r}_axes'] = table.axes
            arrays[f'{r}_muscles'] = table.muscles
            arrays[f'{r}_shares'] = table.shares
            for d, grid in enumerate(table.grids):
                arrays[f'{r}_grid_{d}'] = grid
        path.parent.mkdir(parents=True, exist_ok=True)
        handle, name = tempfile.mkstemp(dir=path.parent, prefix=f'.{path.name}.', suffix='.partial')
        partial = Path(name)
        try:
            with os.fdopen(handle, 'wb') as stream:
                np.savez(stream, allow_pickle=False, **arrays)
                stream.flush()
                os.fsync(stream.fileno())
            partial.replace(path)
        finally:
            partial.unlink(missing_ok=True)

    @classmethod
    def load(cls, path: Path) -> MusicDatabase:
        """Read a database written by :meth:`save`.

        Raises:
            ModelError: an unreadable file, or one of another format.

        """
        try:
            with np.load(path, allow_pickle=False) as stored:
                meta = stored['meta']
                if int(meta[0]) != DATABASE_FORMAT:
                    msg = f'{path}: MusIC database format {int(meta[0])}, not {DATABASE_FORMAT}'
                    raise ModelError(msg)
                tables = []
                r = 0
                while f'{r}_axes' in stored:
                    axes = stored[f'{r}_axes']
                    coordinate, overflowed, failed = stored[f'{r}_coordinate']
                    tables.append(
                        JointTable(
                            coordinate=int(coordinate),
                            axes=axes,
                            grids=tuple(stored[f'{r}_grid_{d}'] for d in range(len(axes))),
                            muscles=stored[f'{r}_muscles'],
                            shares=stored[f'{r}_shares'],
                            overflowed=int(overflowed),
                            failed=int(failed),
                        )
                    )
                    r += 1
                return cls(
                    tables=tuple(tables),
                    density=(int(meta[1]), int(meta[2])),
                    reference_torque=float(meta[3]),
                    key=str(stored['key']),
                    seconds=float(meta[4]),
                    from_cache=True,
                )
        except (OSError, KeyError, ValueError, zipfile.BadZipFile) as err:
            msg = f'{path}: not a readable MusIC database ({err})'
            raise ModelError(msg) from err


def _code_digest() -> bytes:
    """A hash of the source files whose code shapes a database (the code version)."""
    digest = hashlib.sha256()
    for source in (__file__, *(module.__file__ or '' for module in SHAPING_MODULES)):
        digest.update(Path(source).read_bytes())
    return digest.digest()


def database_key(
    optimization: StaticOptimization, density: tuple[int, int], reference_torque: float
) -> str:
    """The cache key: model, muscles, criterion, physiology, settings and code version.

    The code version is a hash of the modules that compute a database (this
    one, the recruitment, the muscles and their curves, the model), so that a
    change to any of them builds the databases anew.
    """
    paths = optimization.paths
    multibody = paths.multibody
    digest = hashlib.sha256()
    for part in (
        multibody.model.saveToString().encode(),
        pickle.dumps(
            (multibody.coordinates, multibody.ranges, multibody.locked, paths.muscles),
            protocol=5,
        ),
        repr(
            (
                optimization.criterion,
                optimization.tendons is not None,
                density,
                reference_torque,
                DATABASE_FORMAT,
            )
        ).encode(),
        _code_digest(),
    ):
        digest.update(hashlib.sha256(part).digest())
    return digest.hexdigest()[:32]


@dataclass(frozen=True, slots=True)
class _Layout:
    """A table's grid before it is solved."""

    coordinate: int
    axes: IntArray
    grids: tuple[FloatArray, ...]
    muscles: IntArray


def _layouts(optimization: StaticOptimization, density: tuple[int, int]) -> list[_Layout]:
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
        layouts.append(_Layout(j, axes, tuple(grids), muscles))
    return layouts


@dataclass(frozen=True, slots=True)
class _Job:
    """A database build: what each worker needs, picklable (sent to each worker once).

    Attributes:
        paths: the muscles without their upper activation bound (CusToM's node
            problem: the shares are a pattern, rescaled to the torque online, and
            without an upper bound the reference torque never exceeds capacity).

    """

    paths: MusclePaths
    criterion: Criterion
    physiology: bool
    layouts: list[_Layout]
    torque: float
    problems: dict[int, StaticOptimization] = field(default_factory=dict)

    @classmethod
    def of(cls, optimization: StaticOptimization, layouts: list[_Layout], torque: float) -> _Job:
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

    def problem(self, layout: _Layout) -> StaticOptimization:
        """The static optimisation of one table's nodes (made once per process)."""
        if layout.coordinate not in self.problems:
            name = self.paths.multibody.coordinates[layout.coordinate]
            self.problems[layout.coordinate] = StaticOptimization(
                self.paths,
                criterion=self.criterion,
                physiology=self.physiology,
                coordinates=[name],
            )
        return self.problems[layout.coordinate]


# The build under way in this process (a worker gets it from _install).
_CURRENT: list[_Job] = []


def _install(job: _Job) -> None:
    """A worker's initializer: the job it solves nodes of."""
    _CURRENT[:] = [job]


def _solve_nodes(
    task: tuple[int, int, int],
) -> tuple[int, int, npt.NDArray[np.float32], int, int]:
    """Shares (2, nodes, W) of nodes [start, stop) of table ``r``; overflowed, failed problems."""
    r, start, stop = task
    job = _CURRENT[0]
    layout = job.layouts[r]
    problem = job.problem(layout)
    multibody = problem.paths.multibody
    rest = np.clip(0.0, multibody.ranges[:, 0], multibody.ranges[:, 1])
    speeds = np.zeros(multibody.nq)
    index = np.unravel_index(np.arange(start, stop), tuple(len(g) for g in layout.grids))
    values = np.stack([grid[i] for grid, i in zip(layout.grids, index, strict=True)], axis=1)
    shares = np.zeros((2, stop - start, len(layout.muscles)), dtype=np.float32)
    overflowed = failed = 0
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
            if solution.status in {SOLVED, OVERFLOW} and np.isfinite(total) and total > 0:
                shares[s, node] = a / total
                overflowed += solution.status == OVERFLOW
            else:
                failed += 1
    return r, start, shares, overflowed, failed


def _solve_tables(
    optimization: StaticOptimization,
    layouts: list[_Layout],
    reference_torque: float,
    *,
    workers: int,
    progress: bool,
) -> list[JointTable]:
    sizes = [int(np.prod([len(g) for g in layout.grids])) for layout in layouts]
    tasks = [(r, a, min(a + CHUNK, n)) for r, n in enumerate(sizes) for a in range(0, n, CHUNK)]
    shares = [
        np.zeros((2, n, len(layout.muscles)), np.float32)
        for layout, n in zip(layouts, sizes, strict=True)
    ]
    counts = np.zeros((len(layouts), 2), dtype=np.int64)  # overflowed, failed
    job = _Job.of(optimization, layouts, reference_torque)
    _install(job)
    pool = None
    if workers > 1:
        # workers forked from a fresh server process, not from this one, which may
        # run threads (rclpy's, BLAS's, tqdm's) that a fork would copy mid-flight
        context = multiprocessing.get_context('forkserver')
        context.set_forkserver_preload(['kinestream.core.muscles.music'])
        pool = context.Pool(workers, initializer=_install, initargs=(job,))
    bar = tqdm(
        total=sum(sizes), unit='node', desc='MusIC database', disable=not progress, leave=False
    )
    try:
        results = (
            map(_solve_nodes, tasks) if pool is None else pool.imap_unordered(_solve_nodes, tasks)
        )
        for r, start, part, overflowed, failed in results:
            shares[r][:, start : start + part.shape[1]] = part
            counts[r] += (overflowed, failed)
            bar.update(part.shape[1])
    finally:
        bar.close()
        if pool is not None:
            pool.terminate()
            pool.join()
        _CURRENT.clear()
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
    progress: bool = True,
) -> MusicDatabase:
    """The MusIC database of a model, from the cache when it holds it.

    Args:
        optimization: the static optimisation MusIC stands in for: its model,
            muscles, criterion and physiology set the node problems.
        density: (k1, k2) grid values for the joint itself and for each coupled one.
        reference_torque: |tau_ref|, N m (or N for a translation).
        cache: directory of cached databases (:func:`default_cache` when None).
        workers: processes (default: every core this process may use). They
            start from a fresh server process (multiprocessing's forkserver),
            so a script that builds a database on several workers must guard its
            entry point with ``if __name__ == '__main__':``, as multiprocessing
            requires (notebooks and ``python -m`` modules need nothing).
        progress: show a progress bar.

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
    layouts = _layouts(optimization, (k1, k2))
    if not layouts:
        msg = 'MusIC: no unlocked coordinate is crossed by a muscle: nothing to tabulate'
        raise ModelError(msg)
    started = time.perf_counter()
    tables = _solve_tables(
        optimization,
        layouts,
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


@dataclass(frozen=True, slots=True)
class _Lookup:
    """Where each table's interpolated shares come from: arrays over tables, entries and slots.

    A table r has D_r grid axes (padded to ``depth`` with axes of weight 0),
    2^D_r corners around the current cell and W_r muscles: the entries
    (corner, muscle) of every table, in one flat array of all the tables.
    Slots are the (table, muscle) pairs, table by table.
    """

    axis: IntArray  # (R, depth) coordinate of each axis
    low: FloatArray  # (R, depth) first grid value
    step: FloatArray  # (R, depth) grid spacing
    cells: IntArray  # (R, depth) index of the last cell (k - 2)
    real: npt.NDArray[np.bool_]  # (R, depth) false on padding axes
    strides: IntArray  # (R, depth) node-index stride of each axis (C order)
    nodes: IntArray  # (R,) nodes per table
    width: IntArray  # (R,) muscles per table
    static: IntArray  # (entries,) flat index in ``values`` at cell 0, sign +
    entry_table: IntArray  # (entries,) table of each entry
    entry_weight: IntArray  # (entries,) flat index in the (R, 2^depth) corner weights
    entry_slot: IntArray  # (entries,) slot of each entry
    slot_muscle: IntArray  # (S,) muscle of each slot
    slot_table: IntArray  # (S,) table of each slot
    values: FloatArray  # every table's shares, flattened one after the other
    corner_factors: IntArray  # (2^depth, depth) 2 d + bit d of each corner

    @classmethod
    def of(cls, tables: Sequence[JointTable]) -> _Lookup:
        """The lookup of ``tables``."""
        count, depth = len(tables), max(len(t.axes) for t in tables)
        axis = np.zeros((count, depth), dtype=np.intp)
        low, step = np.zeros((count, depth)), np.ones((count, depth))
        cells = np.ones((count, depth), dtype=np.intp)
        strides = np.zeros((count, depth), dtype=np.intp)
        bits = (np.arange(2**depth)[:, None] >> np.arange(depth)) & 1
        static: list[IntArray] = []
        entry_table: list[IntArray] = []
        entry_weight: list[IntArray] = []
        entry_slot: list[IntArray] = []
        slot_muscle: list[int] = []
        offset = 0
        for r, table in enumerate(tables):
            d, shape, width = len(table.axes), table.shape, len(table.muscles)
            axis[r, :d] = table.axes
            low[r, :d] = [g[0] for g in table.grids]
            step[r, :d] = [g[1] - g[0] for g in table.grids]
            cells[r, :d] = [len(g) - 2 for g in table.grids]
            strides[r, :d] = [int(np.prod(shape[a + 1 :])) for a in range(d)]
            corners = np.arange(2**d)  # the padding axes' bits are 0 on these
            rows = bits[corners, :d] @ strides[r, :d]
            static.append((offset + rows[:, None] * width + np.arange(width)).ravel())
            entry_table.append(np.full(corners.size * width, r))
            entry_weight.append(np.repeat(r * 2**depth + corners, width))
            entry_slot.append(np.tile(len(slot_muscle) + np.arange(width), corners.size))
            slot_muscle.extend(table.muscles.tolist())
            offset += 2 * int(np.prod(shape)) * width
        widths = [len(t.muscles) for t in tables]
        return cls(
            axis=axis,
            low=low,
            step=step,
            cells=cells,
            real=np.arange(depth) < np.array([len(t.axes) for t in tables])[:, None],
            strides=strides,
            nodes=np.array([int(np.prod(t.shape)) for t in tables], dtype=np.intp),
            width=np.array(widths, dtype=np.intp),
            static=np.concatenate(static),
            entry_table=np.concatenate(entry_table),
            entry_weight=np.concatenate(entry_weight),
            entry_slot=np.concatenate(entry_slot),
            slot_muscle=np.array(slot_muscle, dtype=np.intp),
            slot_table=np.repeat(np.arange(count), widths),
            values=np.concatenate([t.shares.ravel() for t in tables]).astype(np.float64),
            corner_factors=2 * np.arange(depth) + bits,
        )


class Music:
    """MusIC recruitment, one frame at a time, standing in for ``optimization``.

    Args:
        optimization: the static optimisation the database was built for; its
            programme makes the correction.
        database: from :func:`build_database` with that optimisation.

    Raises:
        ModelError: a database built for another model or other settings.

    """

    def __init__(self, optimization: StaticOptimization, database: MusicDatabase) -> None:
        expected = database_key(optimization, database.density, database.reference_torque)
        if database.key != expected:
            msg = 'MusIC database built for another model, criterion or physiology'
            raise ModelError(msg)
        self.optimization = optimization
        self.database = database
        self.coordinates = np.array([t.coordinate for t in database.tables], dtype=np.intp)
        self._lookup = _Lookup.of(database.tables)
        self._slot_coordinate = self.coordinates[self._lookup.slot_table]
        bounds = optimization.bounds[: optimization.muscles]
        self._low_activation, self._high_activation = bounds[:, 0], bounds[:, 1]
        self._slot_high = self._high_activation[self._lookup.slot_muscle]

    @property
    def paths(self) -> MusclePaths:
        """The muscles on their model."""
        return self.optimization.paths

    def slots(self, table: int) -> slice:
        """Where table ``table``'s muscles are in :meth:`shares` (in its ``muscles`` order)."""
        start = int(self._lookup.width[:table].sum())
        return slice(start, start + int(self._lookup.width[table]))

    @property
    def names(self) -> tuple[str, ...]:
        """The muscles' names."""
        return self.optimization.names

    def shares(self, q: FloatArray, tau: FloatArray) -> FloatArray:
        """(S,) each table's muscles' shares, interpolated at q in the table of tau's sign."""
        lookup = self._lookup
        t = (np.asarray(q, dtype=np.float64)[lookup.axis] - lookup.low) / lookup.step
        cell = np.clip(np.floor(t), 0, lookup.cells).astype(np.intp)
        fraction = np.where(lookup.real, t - cell, 0.0)  # beyond the grid: extrapolated
        # corner weights (R, 2^depth): bit d of corner c picks f_d (1) or 1 - f_d (0)
        factors = np.stack([1.0 - fraction, fraction], axis=2).reshape(len(cell), -1)
        weights = factors[:, lookup.corner_factors].prod(axis=2)
        negative = np.asarray(tau, dtype=np.float64)[self.coordinates] < 0
        start = (negative * lookup.nodes + (cell * lookup.strides).sum(axis=1)) * lookup.width
        values = lookup.values[lookup.static + start[lookup.entry_table]]
        values *= weights.ravel()[lookup.entry_weight]
        shares = np.bincount(lookup.entry_slot, values, minlength=len(lookup.slot_muscle))
        return np.maximum(shares, 0.0)  # extrapolated beyond the grid, a share may dip below 0

    def estimate(self, q: FloatArray, coefficients: FloatArray, tau: FloatArray) -> FloatArray:
        """(M,) activations interpolated, scaled and blended, before the correction.

        Args:
            q: (n,) coordinates.
            coefficients: (n, M + K) from :meth:`StaticOptimization.coefficients` at this state.
            tau: (n,) generalized forces, N m or N.

        """
        lookup = self._lookup
        tau = np.asarray(tau, dtype=np.float64)
        shares = self.shares(q, tau)
        produced = coefficients[self._slot_coordinate, lookup.slot_muscle] * shares
        per_unit = np.bincount(lookup.slot_table, produced, minlength=len(self.coordinates))
        torque = tau[self.coordinates]
        usable = per_unit * torque > 0
        scale = np.where(usable, torque / np.where(usable, per_unit, 1.0), 0.0)
        activation = np.minimum(shares * scale[lookup.slot_table], self._slot_high)
        weight = np.abs(torque)[lookup.slot_table]
        muscles = self.optimization.muscles
        total = np.bincount(lookup.slot_muscle, weight * activation, minlength=muscles)
        norm = np.bincount(lookup.slot_muscle, weight, minlength=muscles)
        blended = np.where(norm > 0, total / np.where(norm > 0, norm, 1.0), 0.0)
        return np.clip(blended, self._low_activation, self._high_activation)

    def toward(self, q: FloatArray, coefficients: FloatArray, tau: FloatArray) -> FloatArray:
        """(M + K,) the estimate and zero controls: what the correction recruits nearest to."""
        estimate = self.estimate(q, coefficients, tau)
        return np.concatenate([estimate, np.zeros(self.optimization.controls)])

    def solve(self, q: FloatArray, u: FloatArray, tau: FloatArray) -> Solution:
        """Recruit the muscles for one frame (as :meth:`StaticOptimization.solve`)."""
        return self.optimization.solve(q, u, tau, guess=self.toward)


def densities(text: str) -> tuple[int, int]:
    """(k1, k2) from ``'k1,k2'`` (or one number for both).

    Raises:
        ValueError: not one or two integers of at least 2.

    """
    parts = [p for p in text.replace('x', ',').split(',') if p.strip()]
    values: Sequence[int] = [int(p) for p in parts]
    if len(values) == 1:
        values = [values[0], values[0]]
    if len(values) != 2 or min(values) < 2:  # noqa: PLR2004 - k1, k2; a grid has two ends
        msg = f'MusIC density {text!r}: give k1,k2, each at least 2'
        raise ValueError(msg)
    return values[0], values[1]
