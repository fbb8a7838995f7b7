"""OpenSim IK setup files: the reader, OpenSim's task semantics, and IK against OpenSim's output."""

from __future__ import annotations

import logging
import re
import xml.etree.ElementTree as ET
from typing import TYPE_CHECKING

import numpy as np
import pytest

from kinestream.core.capture.opensim_files import read_table, read_trc
from kinestream.core.errors import ModelError
from kinestream.core.gait.id_tool import coordinates_from_table, in_range
from kinestream.core.gait.kinematics import CoordinateTask
from kinestream.core.model.ik_setup import model_inverse_kinematics, read_ik_setup
from kinestream.core.model.multibody import build_multibody
from kinestream.core.model.osim import read_osim

if TYPE_CHECKING:
    from pathlib import Path


@pytest.fixture(scope='module')
def walk(data: Path):
    folder = data / 'opensim' / 'gait2392_id'
    osim = read_osim(folder / 'OutputReference' / 'subject01_simbody.osim')
    times, _, markers = read_trc(folder / 'subject01_walk1.trc')
    return folder, osim, build_multibody(osim), times, markers


def variant(source: Path, tmp_path: Path, *edits: tuple[str, str]) -> Path:
    """A copy of a setup beside its marker file, with regex ``edits`` (pattern, replacement)."""
    text = source.read_text()
    for pattern, replacement in edits:
        text, count = re.subn(pattern, replacement, text, count=1, flags=re.DOTALL)
        assert count == 1, pattern
    path = tmp_path / 'setup.xml'
    path.write_text(text)
    return path


def task(name: str, field: str, value: str) -> tuple[str, str]:
    """An edit setting ``field`` of the task named ``name``."""
    return (
        rf'(<IK\w+Task name="{re.escape(name)}">.*?<{field}>)[^<]*(</{field}>)',
        rf'\g<1>{value}\g<2>',
    )


def test_ik_setup_reads_the_gait2392_setup(walk) -> None:
    folder = walk[0]
    path = folder / 'subject01_Setup_IK.xml'
    setup = read_ik_setup(path)
    tool = ET.parse(path).getroot().find('InverseKinematicsTool')  # noqa: S314 - a data file
    markers = tool.findall('IKTaskSet/objects/IKMarkerTask')
    coordinates = tool.findall('IKTaskSet/objects/IKCoordinateTask')
    assert [(t.name, t.apply, t.weight) for t in setup.marker_tasks] == [
        (e.get('name'), e.findtext('apply').strip() == 'true', float(e.findtext('weight')))
        for e in markers
    ]
    assert [(t.name, t.weight, t.value_type, t.value) for t in setup.coordinate_tasks] == [
        (e.get('name'), float(e.findtext('weight')), e.findtext('value_type'), 0.0)
        for e in coordinates
    ]
    assert setup.time_range == tuple(float(v) for v in tool.findtext('time_range').split())
    assert setup.accuracy == float(tool.findtext('accuracy'))
    assert setup.constraint_weight == float(tool.findtext('constraint_weight'))
    assert setup.model_file == folder / tool.findtext('model_file')
    assert setup.marker_file == folder / 'subject01_walk1.trc'
    assert setup.marker_file.exists()
    assert setup.coordinate_file is None
    assert setup.default_marker_weight == 0.0


def test_ik_setup_tracks_only_markers_of_applied_tasks(walk, tmp_path: Path) -> None:
    """OpenSim's MarkersReference: with a task set, markers without an applied task are dropped."""
    folder, osim, multibody, _, markers = walk
    source = folder / 'subject01_Setup_IK.xml'
    setup = read_ik_setup(source)
    model_markers = {m.name for m in osim.markers}
    ik = model_inverse_kinematics(osim, markers.labels, setup=setup, multibody=multibody)
    tasks = {t.name: t.weight for t in setup.marker_tasks}
    assert set(ik.used) == set(tasks) & set(markers.labels) & model_markers
    assert dict(zip(ik.used, ik.weights, strict=True)) == {n: tasks[n] for n in ik.used}
    # a marker of the model and the trial that no task lists is not used
    unlisted = read_ik_setup(
        variant(source, tmp_path, (r'<IKMarkerTask name="Sternum">.*?</IKMarkerTask>', ''))
    )
    ik = model_inverse_kinematics(osim, markers.labels, setup=unlisted, multibody=multibody)
    assert 'Sternum' in set(markers.labels) & model_markers
    assert 'Sternum' not in ik.used
    assert 'Sternum' in ik.untracked
    assert 'Sternum' not in ik.unknown
    off = read_ik_setup(variant(source, tmp_path, task('Top.Head', 'apply', 'false')))
    ik = model_inverse_kinematics(osim, markers.labels, setup=off, multibody=multibody)
    assert 'Top.Head' not in ik.used
    # the node's weights parameter wins over the setup, and can add markers to it
    ik = model_inverse_kinematics(
        osim, markers.labels, setup=off, weights={'Top.Head': 2.0}, multibody=multibody
    )
    assert ik.weights[ik.used.index('Top.Head')] == 2.0
    # no applied marker task: every marker of the model, weight 1
    text = source.read_text().replace('<apply>true</apply>', '<apply>false</apply>')
    (tmp_path / 'none.xml').write_text(text)
    none = read_ik_setup(tmp_path / 'none.xml')
    assert none.default_marker_weight == 1.0
    assert none.coordinate_targets(osim) == {}
    ik = model_inverse_kinematics(osim, markers.labels, setup=none, multibody=multibody)
    assert set(ik.used) == set(markers.labels) & model_markers
    assert np.all(ik.weights == 1.0)


def test_ik_setup_coordinate_task_values(walk, tmp_path: Path) -> None:
    folder, osim, *_ = walk
    path = variant(
        folder / 'subject01_Setup_IK.xml',
        tmp_path,
        (r'<IKCoordinateTask name="subtalar_angle_r">', '<IKCoordinateTask name="pelvis_ty">'),
        task('mtp_angle_r', 'value_type', 'manual_value'),
        task('mtp_angle_r', 'value', '-0.25'),
        task('mtp_angle_l', 'apply', 'false'),
    )
    targets = read_ik_setup(path).coordinate_targets(osim)
    default = {c.name: c.default for c in osim.coordinates}
    assert set(targets) == {'pelvis_ty', 'mtp_angle_r', 'subtalar_angle_l'}
    assert targets['pelvis_ty'] == CoordinateTask(1000.0, default['pelvis_ty'])
    assert default['pelvis_ty'] != 0
    assert targets['mtp_angle_r'] == CoordinateTask(1000.0, -0.25)  # manual: as it is, rad


@pytest.mark.parametrize(
    ('edit', 'match'),
    [
        (task('R.ASIS', 'weight', 'ten'), r'IKMarkerTask "R.ASIS": <weight> is not a number'),
        (task('R.ASIS', 'weight', '-1'), r'IKMarkerTask "R.ASIS": <weight> is -1.0'),
        (task('L.ASIS', 'apply', 'maybe'), r'IKMarkerTask "L.ASIS": <apply> is \'maybe\''),
        (
            task('mtp_angle_r', 'value_type', 'spline'),
            r'IKCoordinateTask "mtp_angle_r": <value_type> is \'spline\'',
        ),
        (
            (r'<IKMarkerTask name="L.ASIS">', '<IKMarkerTask name="R.ASIS">'),
            r'IKMarkerTask "R.ASIS": a second task',
        ),
        (
            (
                r'<IKMarkerTask name="L.ASIS">(.*?)</IKMarkerTask>',
                r'<IKBodyTask name="L">\1</IKBodyTask>',
            ),
            r'IKBodyTask "L": unsupported task',
        ),
        ((r'<time_range>[^<]*<', '<time_range> 0.5<'), r'<time_range> has 1 numbers'),
        (
            (r'<InverseKinematicsTool (.*)</InverseKinematicsTool>', r'<ScaleTool \1</ScaleTool>'),
            r'OpenSimDocument: no <InverseKinematicsTool>',
        ),
        ((r'</IKMarkerTask>\s*<IKCoordinateTask', '<IKCoordinateTask'), 'not well-formed'),
    ],
)
def test_ik_setup_errors_name_the_file_and_element(
    walk, tmp_path: Path, edit: tuple[str, str], match: str
) -> None:
    path = variant(walk[0] / 'subject01_Setup_IK.xml', tmp_path, edit)
    with pytest.raises(ModelError, match=re.escape(str(path)) + '.*' + match):
        read_ik_setup(path)


@pytest.mark.parametrize(
    ('edit', 'match'),
    [
        (
            (r'<IKCoordinateTask name="mtp_angle_r">', '<IKCoordinateTask name="mtp_r">'),
            r'IKCoordinateTask "mtp_r": the model .*subject01_simbody.osim has no such coordinate',
        ),
        (
            task('mtp_angle_r', 'value_type', 'from_file'),
            r'IKCoordinateTask "mtp_angle_r": value_type from_file .* not supported',
        ),
    ],
)
def test_ik_setup_unusable_coordinate_task_is_named(
    walk, tmp_path: Path, edit: tuple[str, str], match: str
) -> None:
    folder, osim, _, _, markers = walk
    path = variant(folder / 'subject01_Setup_IK.xml', tmp_path, edit)
    setup = read_ik_setup(path)
    with pytest.raises(ModelError, match=re.escape(str(path)) + '.*' + match):
        model_inverse_kinematics(osim, markers.labels, setup=setup)


def test_ik_setup_missing_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(ModelError, match=r'nothere\.xml: no such file'):
        read_ik_setup(tmp_path / 'nothere.xml')


def test_ik_setup_task_set_in_its_own_file(walk, tmp_path: Path) -> None:
    """``<IKTaskSet file="...">``: the tasks come from that file (relative to the setup)."""
    source = walk[0] / 'subject01_Setup_IK.xml'
    text = source.read_text()
    start, end = text.index('<IKTaskSet'), text.index('</IKTaskSet>') + len('</IKTaskSet>')
    (tmp_path / 'tasks.xml').write_text(
        f'<OpenSimDocument Version="30000">{text[start:end]}</OpenSimDocument>'
    )
    (tmp_path / 'setup.xml').write_text(
        text[:start] + '<IKTaskSet file="tasks.xml" />' + text[end:]
    )
    split, whole = read_ik_setup(tmp_path / 'setup.xml'), read_ik_setup(source)
    assert split.marker_tasks == whole.marker_tasks
    assert split.coordinate_tasks == whole.coordinate_tasks


def test_ik_setup_frames_are_the_time_range_nearest_frames(walk) -> None:
    folder, *_, times, _ = walk
    setup = read_ik_setup(folder / 'subject01_Setup_IK.xml')
    frames = setup.frames(times)
    np.testing.assert_array_equal(
        np.arange(len(times))[frames], np.flatnonzero(in_range(times, *setup.time_range))
    )


def test_ik_setup_coordinate_tasks_minimise_the_documented_cost(walk, tmp_path: Path) -> None:
    """The solution zeroes the gradient of sum w |p - x|^2 + W sum w_c (q_c - v_c)^2,
    evaluated here from forward kinematics alone, by central differences."""
    folder, osim, multibody, times, markers = walk
    path = variant(
        folder / 'subject01_Setup_IK.xml',
        tmp_path,
        (r'<IKCoordinateTask name="mtp_angle_r">', '<IKCoordinateTask name="knee_angle_r">'),
        task('knee_angle_r', 'value_type', 'manual_value'),
        task('knee_angle_r', 'value', '-1.0'),
        task('knee_angle_r', 'weight', '0.02'),
    )
    setup = read_ik_setup(path)
    ik = model_inverse_kinematics(osim, markers.labels, setup=setup, multibody=multibody)
    targets = markers.positions[setup.frames(times)][0, ik.columns]
    fit = ik.first_frame(targets)
    tasks = setup.coordinate_targets(osim)
    index = [multibody.coordinates.index(name) for name in tasks]
    weights = np.array([t.weight for t in tasks.values()])
    values = np.array([t.value for t in tasks.values()])

    def cost(q: np.ndarray) -> float:
        distances = ((ik.marker_positions(q) - targets) ** 2).sum(axis=1)
        return float(ik.weights @ distances + ik.weights.sum() * weights @ (q[index] - values) ** 2)

    def gradient(q: np.ndarray, step: float = 1e-6) -> np.ndarray:
        return np.array(
            [
                (cost(q + step * e) - cost(q - step * e)) / (2 * step)
                for e in np.eye(multibody.nq)[ik.observable]
            ]
        )

    assert cost(fit.q) == pytest.approx(fit.cost, rel=1e-12)
    knee = multibody.coordinates.index('knee_angle_r')
    away = fit.q.copy()
    away[knee] += 0.01
    print(
        f'\ngradient at the solution {np.abs(gradient(fit.q)).max():.2e}, '
        f'0.01 rad away {np.abs(gradient(away)).max():.2e}'
    )
    assert np.abs(gradient(fit.q)).max() < 1e-4 * np.abs(gradient(away)).max()
    # the task pulls the knee away from the markers' own fit, toward its value
    alone = model_inverse_kinematics(osim, markers.labels, multibody=multibody).first_frame(targets)
    assert alone.q[knee] > fit.q[knee] > -1.0


def test_ik_setup_reproduces_opensim_reference_ik_within_1_degree(walk) -> None:
    """subject01 walk1 with its setup: every rotation within 1 degree RMS of OpenSim's IK output
    (OutputReference/subject01_walk1_ik.mot) over 0.5-2.5 s; translations printed in mm."""
    folder, osim, multibody, times, markers = walk
    setup = read_ik_setup(folder / 'subject01_Setup_IK.xml')
    logging.disable(logging.WARNING)
    ik = model_inverse_kinematics(osim, markers.labels, setup=setup, multibody=multibody)
    logging.disable(logging.NOTSET)
    frames = setup.frames(times)
    result = ik.solve(markers.positions[frames])
    reference = read_table(folder / 'OutputReference' / 'subject01_walk1_ik.mot')
    keep = in_range(reference.times, times[frames][0], times[frames][-1])
    # the reference's times are rounded to 3 decimals, as the .trc's
    np.testing.assert_allclose(reference.times[keep], times[frames], atol=1e-9)
    error = result.q - coordinates_from_table(multibody, reference)[keep]
    rms = np.sqrt(np.mean(error**2, axis=0))
    rotational = multibody.rotational
    print('\nRMS difference to OpenSim reference IK, 0.5-2.5 s (deg; mm):')
    for i, name in enumerate(multibody.coordinates):
        value, unit = (np.rad2deg(rms[i]), 'deg') if rotational[i] else (rms[i] * 1e3, 'mm')
        print(f'  {name:<18} {value:8.4f} {unit}')
    assert result.converged.all()
    assert np.rad2deg(rms[rotational]).max() < 1.0
