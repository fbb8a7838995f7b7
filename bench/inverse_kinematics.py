"""Inverse kinematics of subject01 walk1 with OpenSim's setup file, beside OpenSim 4.6's IK tool.

Prints, in one run: time per frame of our offline IK with subject01_Setup_IK.xml
(its marker tasks and weights, coordinate tasks and time range, 0.5-2.5 s) and
of OpenSim 4.6's InverseKinematicsTool on the same setup, run from the optional
bench venv (.venv-opensim, made by `make bench`; skipped when absent); then the
RMS difference per coordinate (degrees; mm for the pelvis translations) of ours
and of OpenSim 4.6 to OutputReference/subject01_walk1_ik.mot, and of ours to
OpenSim 4.6 (target: every rotation within 1 degree RMS of the reference). Last,
the side step (ChgtDirection04.c3d, CusToM's legs, nominal) streamed as the IK
node does: first-frame time, ms per frame, the first step against the median.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from pathlib import Path

import numpy as np
from inverse_dynamics import OPENSIM_PYTHON, opensim_run

from kinestream.core.capture.c3d import read_c3d
from kinestream.core.capture.opensim_files import read_table, read_trc
from kinestream.core.gait.id_tool import coordinates_from_table, in_range
from kinestream.core.gait.kinematics import stream_inverse_kinematics
from kinestream.core.model.custom import custom_leg_model
from kinestream.core.model.ik_setup import model_inverse_kinematics, read_ik_setup
from kinestream.core.model.multibody import build_multibody
from kinestream.core.model.osim import read_osim

ROOT = Path(__file__).parents[1]
DATA = Path(os.environ.get('KINESTREAM_DATA', ROOT.parent / 'shared' / 'data'))
FOLDER = DATA / 'opensim' / 'gait2392_id'
SETUP = FOLDER / 'subject01_Setup_IK.xml'
REPEAT = 3


def in_units(error: np.ndarray, rotational: np.ndarray) -> np.ndarray:
    """(F, n) differences in degrees for rotations and mm for translations."""
    out = np.array(error, dtype=np.float64)
    out[:, rotational] = np.rad2deg(out[:, rotational])
    out[:, ~rotational] *= 1e3
    return out


def walk() -> None:
    setup = read_ik_setup(SETUP)
    osim = read_osim(FOLDER / 'OutputReference' / 'subject01_simbody.osim')
    multibody = build_multibody(osim)
    times, _, markers = read_trc(FOLDER / 'subject01_walk1.trc')
    ik = model_inverse_kinematics(osim, markers.labels, setup=setup, multibody=multibody)
    frames = setup.frames(times)
    positions = markers.positions[frames]
    best = np.inf
    for _ in range(REPEAT):
        start = time.perf_counter()
        result = ik.solve(positions)
        best = min(best, time.perf_counter() - start)
    count = len(result.q)
    print(
        f'subject01 walk1 with {SETUP.name}: {count} frames, {len(ik.used)} markers, '
        f'{len(ik.task_index)} coordinate tasks, {multibody.nq} coordinates'
    )
    print(
        f'kinestream IK: {best / count * 1e3:6.2f} ms/frame '
        f'({result.iterations[1:].mean():.1f} iterations per frame after the first, which took '
        f'{result.iterations[0]}; every frame converged: {bool(result.converged.all())})'
    )
    reference = read_table(FOLDER / 'OutputReference' / 'subject01_walk1_ik.mot')
    keep = in_range(reference.times, float(times[frames][0]), float(times[frames][-1]))
    expected = coordinates_from_table(multibody, reference)[keep]
    columns = {'ours - reference': in_units(result.q - expected, multibody.rotational)}
    opensim = opensim_run('opensim_ik.py', FOLDER, SETUP)
    if opensim is None:
        print(f'OpenSim: not run ({OPENSIM_PYTHON} absent; `make bench` makes it)')
    else:
        theirs = np.array(opensim['q']).T
        names = list(opensim['coordinates'])
        theirs = theirs[:, [names.index(c) for c in multibody.coordinates]]
        per_frame = float(opensim['seconds']) / int(opensim['frames']) * 1e3
        ours = best / count * 1e3
        met = ours <= 0.3 and per_frame / ours >= 10
        print(
            f'OpenSim {opensim["version"]} InverseKinematicsTool, same setup: '
            f'{per_frame:6.2f} ms/frame ({per_frame / ours:.1f} x ours; target ours <= 0.3 ms '
            f'and >= 10 x: {"met" if met else "NOT met"})'
        )
        columns['OpenSim - reference'] = in_units(theirs - expected, multibody.rotational)
        columns['ours - OpenSim'] = in_units(result.q - theirs, multibody.rotational)
    print(
        '\nRMS difference per coordinate over 0.5-2.5 s '
        '(degrees; mm for translations; target <= 1 degree):'
    )
    print(f'{"coordinate":<20}' + ''.join(f'{k:>22}' for k in columns))
    for i, name in enumerate(multibody.coordinates):
        unit = 'deg' if multibody.rotational[i] else 'mm'
        print(
            f'{name:<20}'
            + ''.join(f'{np.sqrt(np.mean(e[:, i] ** 2)):18.4f} {unit:<3}' for e in columns.values())
        )
    worst = {
        k: np.sqrt(np.mean(e**2, axis=0))[multibody.rotational].max() for k, e in columns.items()
    }
    print('largest rotation RMS: ' + ', '.join(f'{k} {v:.4f} deg' for k, v in worst.items()))


def side_step() -> None:
    capture = read_c3d(DATA / 'custom' / 'ChgtDirection04.c3d')
    osim = custom_leg_model(DATA / 'custom', height=1.78, mass=80.0)
    ik = model_inverse_kinematics(osim, capture.markers.labels)
    targets = capture.markers.positions[:, ik.columns]
    start = time.perf_counter()
    first = ik.first_frame(targets[0])
    first_s = time.perf_counter() - start
    start = time.perf_counter()
    streamed = stream_inverse_kinematics(
        ik, capture.frame_times, capture.markers.positions, rate=capture.point_rate
    )
    stream_s = time.perf_counter() - start
    q = ik.solve(capture.markers.positions).q
    steps = np.abs(np.diff(q, axis=0))
    ratio = steps[0] / np.median(steps, axis=0)
    print(
        f'\nside step (ChgtDirection04, CusToM legs nominal, {len(q)} frames): first frame '
        f'{first_s * 1e3:.0f} ms ({first.iterations} iterations over its starts), streamed '
        f'{stream_s / len(q) * 1e3:.2f} ms/frame; {streamed.valid.sum()} of '
        f'{len(streamed.valid)} published frames valid'
    )
    print(
        '  first step |q1 - q0| / median step, largest: '
        + ', '.join(
            f'{ik.multibody.coordinates[i]} {ratio[i]:.2f}' for i in np.argsort(ratio)[::-1][:3]
        )
    )


def main() -> int:
    logging.disable(logging.WARNING)
    walk()
    side_step()
    return 0


if __name__ == '__main__':
    sys.exit(main())
