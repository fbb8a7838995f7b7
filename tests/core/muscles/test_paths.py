"""Muscle paths of gait2392 against OpenSim's own lengths and moment arms over the SO trial."""

from __future__ import annotations

import csv
from typing import TYPE_CHECKING

import numpy as np
import pytest
from conftest import csv_table as table

from kinestream.core.errors import ModelError
from kinestream.core.model.multibody import build_multibody
from kinestream.core.model.osim import read_osim
from kinestream.core.muscles.paths import MusclePaths, read_muscles

if TYPE_CHECKING:
    from pathlib import Path

BOUND = 1e-3  # m RMS, the bound for lengths and moment arms


@pytest.fixture(scope='module')
def so_trial(data: Path):
    folder = data / 'opensim'
    model = folder / 'gait2392_so' / 'subject01_simbody_adjusted_StaticOp.osim'
    multibody = build_multibody(read_osim(model))
    paths = MusclePaths(multibody, read_muscles(model))
    _, q = table(folder / 'reference_geometry' / 'so_trial_coordinates.csv')
    frames = [paths.frame(row[1:]) for row in q]
    return (
        multibody,
        paths,
        np.stack([f[0] for f in frames]),
        np.stack([f[1] for f in frames]),
        folder,
    )


def test_muscles_lengths_match_opensim(so_trial) -> None:
    _, paths, lengths, _, folder = so_trial
    header, expected = table(folder / 'reference_geometry' / 'so_trial_muscle_lengths.csv')
    assert len(paths.muscles) == 92
    ours = lengths[:, [paths.names.index(n) for n in header[1:]]]
    rms = np.sqrt(np.mean((ours - expected[:, 1:]) ** 2, axis=0))
    worst = sorted(zip(rms, header[1:], strict=True))[-10:]
    print('worst length RMS (mm):', [(n, round(e * 1e3, 6)) for e, n in worst])
    assert rms.max() < BOUND


def test_muscles_moment_arms_match_opensim(so_trial) -> None:
    multibody, paths, _, arms, folder = so_trial
    header, expected = table(folder / 'reference_geometry' / 'so_trial_moment_arms.csv')
    rms = []
    for k, pair in enumerate(header[1:]):
        muscle, coordinate = pair.split('@')
        ours = arms[:, paths.names.index(muscle), multibody.coordinates.index(coordinate)]
        rms.append(np.sqrt(np.mean((ours - expected[:, k + 1]) ** 2)))
    worst = sorted(zip(rms, header[1:], strict=True))[-10:]
    print('worst moment-arm RMS (mm):', [(n, round(e * 1e3, 6)) for e, n in worst])
    assert max(rms) < BOUND
    # and no moment arm where OpenSim has none (pairs it dropped are below 1e-10 m)
    kept = {tuple(p.split('@')) for p in header[1:]}
    for m, muscle in enumerate(paths.names):
        for c, coordinate in enumerate(multibody.coordinates):
            if (muscle, coordinate) not in kept:
                assert np.abs(arms[:, m, c]).max() < 1e-9, f'{muscle}@{coordinate}'


def test_muscles_moment_arm_is_minus_the_length_derivative(so_trial) -> None:
    multibody, paths, _, arms, folder = so_trial
    _, q = table(folder / 'reference_geometry' / 'so_trial_coordinates.csv')
    frame = q[40, 1:]
    h = 1e-6
    for c in range(multibody.nq):
        step = np.zeros(multibody.nq)
        step[c] = h
        numeric = -(paths.frame(frame + step)[0] - paths.frame(frame - step)[0]) / (2 * h)
        np.testing.assert_allclose(arms[40, :, c], numeric, atol=1e-7)


def test_muscles_zero_length_path_is_refused(data: Path, tmp_path: Path) -> None:
    model = data / 'opensim' / 'gait2392_so' / 'subject01_simbody_adjusted_StaticOp.osim'
    text = model.read_text()
    # the second point of vas_int_r moved onto its first
    bad = tmp_path / 'zero.osim'
    bad.write_text(
        text.replace(
            '0.038432540000000001 -0.23908482 0.032696339999999997',
            '0.033269960000000001 -0.22072897999999999 0.035564440000000003',
            1,
        )
    )
    paths = MusclePaths(build_multibody(read_osim(bad)), read_muscles(bad))
    with pytest.raises(ModelError, match=r'vas_int_r.*zero-length'):
        paths.frame(np.zeros(23))


def test_muscles_custom_legs(data: Path) -> None:
    from kinestream.core.model.custom import custom_leg_model  # noqa: PLC0415
    from kinestream.core.muscles.paths import custom_leg_muscles  # noqa: PLC0415

    folder = data / 'custom'
    multibody = build_multibody(custom_leg_model(folder, height=1.78, mass=80.0))
    muscles = custom_leg_muscles(folder, height=1.78)
    with (folder / 'leg_muscles.csv').open() as stream:
        table_f0 = sum(float(r['f0_N']) for r in csv.DictReader(stream))
    assert len(muscles) == 82
    assert sum(m.max_isometric_force for m in muscles if m.name.endswith('_r')) == pytest.approx(
        table_f0
    )
    paths = MusclePaths(multibody, muscles)
    q = np.random.default_rng(3).uniform(-0.3, 0.3, multibody.nq)
    q[:6] = 0.0
    # mirror the right leg's configuration onto the left: mirrored muscles have equal lengths
    for joint in (
        'hip_flexion',
        'hip_adduction',
        'hip_rotation',
        'knee_angle',
        'ankle_angle',
        'subtalar_angle',
    ):
        q[multibody.coordinates.index(f'{joint}_l')] = q[multibody.coordinates.index(f'{joint}_r')]
    lengths, arms = paths.frame(q)
    right = [i for i, n in enumerate(paths.names) if n.endswith('_r')]
    left = [paths.names.index(paths.names[i][:-2] + '_l') for i in right]
    np.testing.assert_allclose(lengths[right], lengths[left], rtol=1e-12)
    knee = multibody.coordinates.index('knee_angle_r')
    # knee extensors and flexors pull opposite ways
    assert (
        arms[paths.names.index('VastusLateralis_r'), knee]
        * arms[paths.names.index('BicepsFemorisCaputBreve_r'), knee]
        < 0
    )
    h = 1e-6
    for c in (knee, multibody.coordinates.index('hip_flexion_r')):
        step = np.zeros(multibody.nq)
        step[c] = h
        numeric = -(paths.frame(q + step)[0] - paths.frame(q - step)[0]) / (2 * h)
        np.testing.assert_allclose(arms[:, c], numeric, atol=1e-7)


def test_muscles_wrapping_is_warned_by_muscle(data: Path, tmp_path: Path, caplog) -> None:
    import logging  # noqa: PLC0415

    model = data / 'opensim' / 'gait2392_so' / 'subject01_simbody_adjusted_StaticOp.osim'
    text = model.read_text()
    start = text.index('<Thelen2003Muscle name="vas_int_r">')
    wrap = text.index('<PathWrapSet>', start)
    objects = text.index('<objects />', wrap)
    wrapped = tmp_path / 'wrapped.osim'
    wrapped.write_text(
        text[:objects]
        + '<objects><PathWrap name="knee_wrap" /></objects>'
        + text[objects + len('<objects />') :]
    )
    with caplog.at_level(logging.WARNING):
        muscles = read_muscles(wrapped)
    assert len(muscles) == 92
    messages = [r.getMessage() for r in caplog.records]
    assert sum('vas_int_r' in m and 'wrapping' in m for m in messages) == 1


def test_muscles_a_model_without_muscles_is_named(data: Path) -> None:
    model = data / 'opensim' / 'gait2392_so' / 'subject01_simbody_adjusted_StaticOp.osim'
    with pytest.raises(ModelError, match='no muscles on the model'):
        MusclePaths(build_multibody(read_osim(model)), [])
