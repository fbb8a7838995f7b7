"""MusIC on gait2392's SO trial: the database, its cache, and the recruitment it gives."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator
from scipy.optimize import minimize

from kinestream.core.capture.opensim_files import read_table
from kinestream.core.errors import ModelError
from kinestream.core.model.actuators import read_actuators
from kinestream.core.model.external_loads import read_external_loads
from kinestream.core.model.multibody import build_multibody
from kinestream.core.model.osim import read_osim
from kinestream.core.muscles.music.build import CHUNK, Job, Layout, _solve_tasks, build_database
from kinestream.core.muscles.music.cache import database_key
from kinestream.core.muscles.music.recruiter import Music
from kinestream.core.muscles.music.storage import MusicDatabase
from kinestream.core.muscles.paths import MusclePaths, read_muscles
from kinestream.core.muscles.recruitment.criteria import PolynomialCriterion
from kinestream.core.muscles.recruitment.optimization import StaticOptimization
from kinestream.core.muscles.recruitment.solution import SolverStatus
from kinestream.core.muscles.so_tool import run_static_optimization

if TYPE_CHECKING:
    from pathlib import Path

DENSITY = (3, 3)


@pytest.fixture(scope='module')
def gait(data: Path, tmp_path_factory: pytest.TempPathFactory):
    folder = data / 'opensim' / 'gait2392_so'
    model = folder / 'subject01_simbody_adjusted_StaticOp.osim'
    paths = MusclePaths(build_multibody(read_osim(model)), read_muscles(model))
    actuators = read_actuators(folder / 'gait2392_SO_weak_Residual_Actuators.xml')
    cache = tmp_path_factory.mktemp('music')
    optimization = StaticOptimization(paths, actuators)
    database = build_database(optimization, density=DENSITY, cache=cache, workers=2)
    kinematics = read_table(folder / 'subject01_walk1_Kinematics.sto')
    loads = read_external_loads(folder / 'foot_floor_loads.xml')
    return paths, actuators, cache, database, kinematics, loads


def test_music_at_a_grid_node_equals_the_optimization_it_stored(gait) -> None:
    paths, actuators, _, database, _, _ = gait
    music = Music(StaticOptimization(paths, actuators), database)
    multibody = paths.multibody
    knee = multibody.coordinates.index('knee_angle_r')
    table = next(t for t in database.tables if t.coordinate == knee)
    rng = np.random.default_rng(3)
    rest = np.clip(0.0, multibody.ranges[:, 0], multibody.ranges[:, 1])
    unbounded = [replace(m, max_control=np.inf) for m in paths.muscles]
    node_problem = StaticOptimization(
        MusclePaths(multibody, unbounded), coordinates=['knee_angle_r']
    )
    for node in rng.choice(int(np.prod(table.shape)), 4, replace=False):
        index = np.unravel_index(node, table.shape)
        q = rest.copy()
        q[table.axes] = [grid[i] for grid, i in zip(table.grids, index, strict=True)]
        for sign in (1.0, -1.0):
            tau = np.zeros(multibody.nq)
            tau[knee] = sign * database.reference_torque
            coefficients, _ = music.optimization.coefficients(q, np.zeros(multibody.nq))
            estimate = music.estimate(q, coefficients, tau)[table.muscles]
            stored = node_problem.solve(q, np.zeros(multibody.nq), tau)
            assert stored.status == SolverStatus.SOLVED
            expected = stored.activations[table.muscles]
            high = np.array([paths.muscles[m].max_control for m in table.muscles])
            # the estimate is within the activation bounds: the node problem had none above
            np.testing.assert_allclose(estimate, np.minimum(expected, high), rtol=1e-5, atol=1e-7)
            # and that is the optimum: an independent solver on the same node problem
            row = coefficients[knee, table.muscles]
            low = np.array([paths.muscles[m].min_control for m in table.muscles])
            check = minimize(
                lambda a: a @ a,
                x0=np.clip(expected, low, None),
                jac=lambda a: 2 * a,
                bounds=[(lo, None) for lo in low],
                constraints=[{'type': 'eq', 'fun': lambda a, row=row, t=tau[knee]: row @ a - t}],
                method='SLSQP',
                options={'ftol': 1e-12, 'maxiter': 500},
            )
            assert check.success
            assert expected @ expected <= check.fun * (1 + 1e-6)


def test_music_recruitment_meets_every_torque_near_the_optimum(gait) -> None:
    paths, actuators, _, database, kinematics, loads = gait
    window = {'step_interval': 10, 'start': 0.5, 'end': 1.0}
    optimum = run_static_optimization(
        StaticOptimization(paths, actuators), kinematics, loads, **window
    )
    music = Music(StaticOptimization(paths, actuators), database)
    trial = run_static_optimization(music, kinematics, loads, **window)
    assert set(trial.status) == {SolverStatus.SOLVED}
    for k in range(len(trial.times)):
        coefficients, _ = music.optimization.coefficients(trial.q[k], trial.u[k])
        controls = trial.actuator_forces[k] / music.optimization.actuators.optimal_force
        x = np.concatenate([trial.activations[k], controls])
        rows = music.optimization.rows
        np.testing.assert_allclose(coefficients[rows] @ x, trial.tau[k][rows], atol=1e-6)
    bounds = music.optimization.bounds[: len(paths.muscles)]
    assert np.all(trial.activations >= bounds[:, 0] - 1e-9)
    assert np.all(trial.activations <= bounds[:, 1] + 1e-9)
    cost = (trial.activations**2).sum(axis=1) / (optimum.activations**2).sum(axis=1)
    print(f'\nMusIC {DENSITY}: cost / optimum mean {cost.mean():.4f}, largest {cost.max():.4f}')
    assert np.all(cost >= 1 - 1e-6)  # never better than the optimum
    assert cost.mean() < 1.1


def test_music_database_is_cached_and_keyed_by_settings(gait) -> None:
    paths, actuators, cache, database, _, _ = gait
    optimization = StaticOptimization(paths, actuators)
    again = build_database(optimization, density=DENSITY, cache=cache)
    assert again.from_cache
    assert not database.from_cache
    assert again.seconds == database.seconds > 0
    assert again.key == database.key
    for mine, theirs in zip(database.tables, again.tables, strict=True):
        np.testing.assert_array_equal(mine.shares, theirs.shares)
        np.testing.assert_array_equal(mine.muscles, theirs.muscles)
    files = sorted(cache.glob('music-*.npz'))
    assert [f.name for f in files] == [f'music-{database.key}.npz']
    cubic = StaticOptimization(paths, actuators, criterion=PolynomialCriterion(3.0))
    with pytest.raises(ModelError, match='another model, criterion or physiology'):
        Music(cubic, database)
    with pytest.raises(ModelError, match='at least 2'):
        build_database(optimization, density=(1, 3), cache=cache)
    (cache / 'broken.npz').write_bytes(b'not a database')
    with pytest.raises(ModelError, match=r'broken\.npz: not a readable MusIC database'):
        MusicDatabase.load(cache / 'broken.npz')
    # the key follows the muscles and the density
    stronger = [replace(m, max_isometric_force=m.max_isometric_force * 1.01) for m in paths.muscles]
    other = StaticOptimization(MusclePaths(paths.multibody, stronger), actuators)
    assert database_key(other, DENSITY, 100.0) != database.key
    assert database_key(optimization, (3, 4), 100.0) != database.key


def test_music_unreadable_cache_entry_is_built_again(gait, tmp_path: Path) -> None:
    paths, actuators, *_ = gait
    optimization = StaticOptimization(paths, actuators, physiology=False)
    first = build_database(optimization, density=(2, 2), cache=tmp_path)
    entry = tmp_path / f'music-{first.key}.npz'
    entry.write_bytes(entry.read_bytes()[:1000])  # a truncated file
    again = build_database(optimization, density=(2, 2), cache=tmp_path)
    assert not again.from_cache
    assert MusicDatabase.load(entry).from_cache  # replaced by a whole one


def test_music_interpolates_multilinearly_between_and_beyond_nodes(gait) -> None:
    paths, actuators, _, database, _, _ = gait
    music = Music(StaticOptimization(paths, actuators), database)
    multibody = paths.multibody
    rng = np.random.default_rng(11)
    for r, table in enumerate(database.tables):
        for sign, s in ((1.0, 0), (-1.0, 1)):
            reference = RegularGridInterpolator(
                table.grids,
                table.shares[s].reshape(*table.shape, -1).astype(np.float64),
                method='linear',
                bounds_error=False,
                fill_value=None,  # extrapolated, as MusIC does
            )
            for _ in range(3):
                q = np.zeros(multibody.nq)
                q[table.axes] = [rng.uniform(g[0] - 0.05, g[-1] + 0.05) for g in table.grids]
                tau = np.zeros(multibody.nq)
                tau[table.coordinate] = sign
                expected = np.maximum(reference(q[table.axes])[0], 0.0)
                np.testing.assert_allclose(
                    music.shares(q, tau)[music.slots(r)], expected, atol=1e-12
                )


def test_music_database_on_one_process_equals_the_pool(gait, tmp_path: Path) -> None:
    paths, actuators, *_ = gait
    optimization = StaticOptimization(paths, actuators, physiology=False)
    # (3, 3): the knee's 729 nodes are split among tasks
    serial = build_database(optimization, density=DENSITY, cache=tmp_path / 'a', workers=1)
    pooled = build_database(optimization, density=DENSITY, cache=tmp_path / 'b', workers=2)
    assert serial.key == pooled.key
    for one, other in zip(serial.tables, pooled.tables, strict=True):
        np.testing.assert_array_equal(one.shares, other.shares)


def test_music_flags_a_nan_frame(gait) -> None:
    paths, actuators, _, database, _, _ = gait
    music = Music(StaticOptimization(paths, actuators), database)
    n = paths.multibody.nq
    q = np.zeros(n)
    q[3] = np.nan
    assert music.solve(q, np.zeros(n), np.zeros(n)).status == SolverStatus.INVALID
    tau = np.zeros(n)
    tau[10] = np.nan
    solution = music.solve(np.zeros(n), np.zeros(n), tau)
    assert solution.status == SolverStatus.INVALID
    assert np.isnan(solution.forces).all()


def test_music_build_reports_its_progress(gait, tmp_path: Path) -> None:
    paths, actuators, *_ = gait
    optimization = StaticOptimization(paths, actuators, physiology=False)
    calls: list[tuple[int, int]] = []
    database = build_database(
        optimization, density=(2, 2), cache=tmp_path, workers=2, progress=lambda *c: calls.append(c)
    )
    solved = [done for done, _ in calls]
    assert {total for _, total in calls} == {database.nodes}
    assert solved == sorted(set(solved))  # nodes solved so far, increasing
    assert solved[-1] == database.nodes
    assert len(calls) == sum(-(-int(np.prod(t.shape)) // CHUNK) for t in database.tables)
    calls.clear()
    again = build_database(
        optimization, density=(2, 2), cache=tmp_path, progress=lambda *c: calls.append(c)
    )
    assert again.from_cache
    assert calls == []


def test_music_build_raises_what_a_worker_raised(gait) -> None:
    paths, actuators, *_ = gait
    optimization = StaticOptimization(paths, actuators, physiology=False)
    nowhere = Layout(
        coordinate=paths.multibody.nq,  # no such coordinate
        axes=np.array([0]),
        grids=(np.array([0.0, 1.0]),),
        muscles=np.array([0]),
    )
    job = Job.of(optimization, [nowhere], 100.0)
    for workers in (1, 2):
        with pytest.raises(IndexError):
            _solve_tasks(job, [(0, 0, 2)], workers=workers, done=lambda _: None)
