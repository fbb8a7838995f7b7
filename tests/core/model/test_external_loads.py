"""ExternalLoads as OpenSim applies them: identifiers, frames, data sources, streamed plates."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pytest

from kinestream.core.bag.cdr import deserialize
from kinestream.core.capture.messages import FORCE_PLATE_FRAME, force_plate_frame
from kinestream.core.capture.opensim_files import read_table
from kinestream.core.capture.records import Capture, Markers, windowed_sampling
from kinestream.core.errors import ModelError
from kinestream.core.model.external_loads import (
    body_loads,
    column_group,
    external_force_plates,
    load_samples,
    read_external_loads,
)
from kinestream.core.model.multibody import build_multibody
from kinestream.core.model.osim import read_osim

if TYPE_CHECKING:
    from pathlib import Path

FORCE = """<ExternalForce name="{name}">
  <applied_to_body>{body}</applied_to_body>
  <force_expressed_in_body>{force_frame}</force_expressed_in_body>
  <point_expressed_in_body>{point_frame}</point_expressed_in_body>
  <force_identifier>{force}</force_identifier>
  <point_identifier>{point}</point_identifier>
  <torque_identifier>{torque}</torque_identifier>
  <data_source_name>Unassigned</data_source_name>
</ExternalForce>"""


def write_loads(path: Path, forces: list[dict[str, str]], datafile: str = '') -> Path:
    objects = '\n'.join(FORCE.format(**force) for force in forces)
    data = f'<datafile>{datafile}</datafile>' if datafile else ''
    path.write_text(
        f'<OpenSimDocument Version="40000"><ExternalLoads name="loads"><objects>{objects}'
        f'</objects>{data}</ExternalLoads></OpenSimDocument>'
    )
    return path


def write_table(path: Path, columns: list[str], rows: np.ndarray) -> Path:
    lines = ['loads', 'version=1', f'nRows={len(rows)}', f'nColumns={len(columns)}', 'endheader']
    lines.append('\t'.join(columns))
    lines += ['\t'.join(repr(float(v)) for v in row) for row in rows]
    path.write_text('\n'.join(lines) + '\n')
    return path


@pytest.fixture(scope='module')
def gait2392(data: Path):
    folder = data / 'opensim' / 'gait2392_id' / 'OutputReference'
    return build_multibody(read_osim(folder / 'subject01_simbody.osim'))


def test_external_loads_foot_floor_torque_identifier_is_honoured(data: Path, gait2392) -> None:
    """foot_floor_loads.xml's right foot takes its torque from the left_foot_torque_ columns."""
    folder = data / 'opensim' / 'gait2392_so'
    loads = read_external_loads(folder / 'foot_floor_loads.xml')
    table = read_table(folder / 'subject01_walk1_grf.mot')
    times = table.times[600:610]  # on the samples: any interpolation gives them back
    q = np.zeros((len(times), gait2392.nq))
    right, left = body_loads(loads, gait2392, q, times)
    assert (right.body, left.body) == ('calcn_r', 'calcn_l')
    left_torque = np.stack([table.column(f'left_foot_torque_{a}')[600:610] for a in 'xyz'], 1)
    np.testing.assert_allclose(right.torque, left_torque, atol=1e-9)
    np.testing.assert_allclose(left.torque, left_torque, atol=1e-9)
    right_force = np.stack([table.column(f'right_foot_force_v{a}')[600:610] for a in 'xyz'], 1)
    np.testing.assert_allclose(right.force, right_force, atol=1e-9)
    right_point = np.stack([table.column(f'right_foot_force_p{a}')[600:610] for a in 'xyz'], 1)
    np.testing.assert_allclose(right.point, right_point, atol=1e-12)


def test_external_loads_frames_of_force_and_point(tmp_path: Path, gait2392) -> None:
    """Force, torque and point expressed in the pelvis, rotated 90 degrees about ground y."""
    rows = np.array([[t, 10.0, 0.0, 0.0, 0.1, 0.2, 0.0, 0.0, 0.0, 5.0] for t in np.arange(6) * 0.1])
    columns = ['time', 'F_x', 'F_y', 'F_z', 'P_x', 'P_y', 'P_z', 'T_x', 'T_y', 'T_z']
    write_table(tmp_path / 'loads.mot', columns, rows)
    common = {'body': 'calcn_r', 'force': 'F_', 'torque': 'T_'}
    loads = read_external_loads(
        write_loads(
            tmp_path / 'loads.xml',
            [
                {'name': 'pelvis_held', 'force_frame': 'pelvis', 'point_frame': 'pelvis'}
                | common
                | {'point': 'P_'},
                {'name': 'at_origin', 'force_frame': 'ground', 'point_frame': 'ground'}
                | common
                | {'point': ''},
            ],
            datafile='loads.mot',
        )
    )
    q = np.zeros((2, gait2392.nq))
    q[:, gait2392.coordinates.index('pelvis_rotation')] = np.pi / 2
    q[:, gait2392.coordinates.index('pelvis_tx')] = 1.0
    q[1, gait2392.coordinates.index('knee_angle_r')] = -0.5
    held, at_origin = body_loads(loads, gait2392, q, np.array([0.15, 0.3]))
    # R_y(90 deg): x -> -z, z -> x; the pelvis origin at (1, 0, 0)
    np.testing.assert_allclose(held.force, [[0.0, 0.0, -10.0]] * 2, atol=1e-12)
    np.testing.assert_allclose(held.torque, [[5.0, 0.0, 0.0]] * 2, atol=1e-12)
    np.testing.assert_allclose(held.point, [[1.0, 0.2, -0.1]] * 2, atol=1e-12)
    # no point: the applied body's origin, wherever the knee puts it
    for k in range(2):
        origin = gait2392.body_origins(q[k], ['calcn_r'])['calcn_r']
        np.testing.assert_allclose(at_origin.point[k], origin, atol=1e-12)
    np.testing.assert_allclose(at_origin.force, [[10.0, 0.0, 0.0]] * 2, atol=1e-12)


def test_external_loads_identifier_must_match_three_columns(tmp_path: Path) -> None:
    rows = np.array([[t, 1.0, 2.0, 3.0, 4.0] for t in np.arange(5) * 0.1])
    write_table(tmp_path / 'four.mot', ['time', 'F_x', 'F_y', 'F_z', 'F_w'], rows)
    loads = read_external_loads(
        write_loads(
            tmp_path / 'four.xml',
            [
                {
                    'name': 'wide',
                    'body': 'calcn_r',
                    'force_frame': 'ground',
                    'point_frame': 'ground',
                    'force': 'F_',
                    'point': '',
                    'torque': '',
                }
            ],
            datafile='four.mot',
        )
    )
    with pytest.raises(ModelError, match=r'four\.xml.*"wide".*F_.*4 columns.*four\.mot'):
        load_samples(loads)


def test_external_loads_unknown_frame_and_missing_data_are_named(tmp_path: Path, gait2392) -> None:
    force = {
        'name': 'hand',
        'body': 'calcn_r',
        'force_frame': 'handle',
        'point_frame': 'ground',
        'force': 'F_',
        'point': '',
        'torque': '',
    }
    loads = read_external_loads(write_loads(tmp_path / 'handle.xml', [force]))
    with pytest.raises(ModelError, match=r'handle\.xml.*"hand".*force_expressed_in_body.*handle'):
        loads.check(gait2392)
    with pytest.raises(ModelError, match=r'handle\.xml: no <datafile>.*Unassigned'):
        load_samples(loads)
    torqueless = force | {'force': '', 'torque': ''}
    with pytest.raises(ModelError, match=r'"hand": no force_identifier nor torque_identifier'):
        read_external_loads(write_loads(tmp_path / 'empty.xml', [torqueless]))


def test_external_loads_streamed_plates_cover_the_end_frames(data: Path) -> None:
    """The SO trial's last frame (1.999 s) gets the 2.0 s sample after it; the first, 0.5 s."""
    folder = data / 'opensim' / 'gait2392_so'
    kinematics = read_table(folder / 'subject01_walk1_Kinematics.sto')
    samples = load_samples(read_external_loads(folder / 'foot_floor_loads.xml'))
    plates = external_force_plates(samples, kinematics.times, source=folder)
    sampling = plates.sampling
    assert [p.name for p in plates.plates] == ['right_foot', 'left_foot']
    assert sampling.times[0] <= kinematics.times[0]
    assert sampling.times[-1] >= kinematics.times[-1]
    last = sampling.frame(len(kinematics.times) - 1)
    assert sampling.times[last][-1] >= kinematics.times[-1]
    # the streamed torque of the right foot is the left foot's column (the file's quirk)
    grf = read_table(folder / 'subject01_walk1_grf.mot')
    _, kept = windowed_sampling(kinematics.times, grf.times)
    np.testing.assert_array_equal(
        plates.plates[0].free_moment[:, 1], grf.column('left_foot_torque_y')[kept]
    )


def test_windowed_sampling_keeps_the_samples_around_the_ends() -> None:
    """Frames at 1 kHz between samples at 600 Hz: the end frames get a sample beyond them."""
    frames = 0.5012 + np.arange(20) * 0.001  # 0.5012 ... 0.5202 s
    samples = np.arange(600) / 600.0
    sampling, kept = windowed_sampling(frames, samples)
    assert samples[kept][0] < frames[0] < samples[kept][1]  # 0.5 s
    assert samples[kept][-2] < frames[-1] < samples[kept][-1]  # 0.52167 s
    assert sampling.offsets[-1] == kept.stop - kept.start
    np.testing.assert_array_equal(sampling.times, samples[kept])


def test_external_loads_streamed_sample_times_are_the_files(data: Path) -> None:
    """The 15 s SO GRF (times rounded to 0.1 ms) framed at 250 Hz: every sample at its own time."""
    folder = data / 'opensim' / 'gait2392_so'
    samples = load_samples(read_external_loads(folder / 'foot_floor_loads.xml'))
    frame_times = np.arange(0.0, 15.0, 0.004)
    plates = external_force_plates(samples, frame_times, source=folder)
    capture = Capture(
        source=folder / 'subject01_walk1_grf.mot',
        point_rate=250.0,
        first_frame=0,
        frame_times=frame_times,
        markers=Markers(
            labels=(),
            positions=np.zeros((len(frame_times), 0, 3)),
            residuals=np.zeros((len(frame_times), 0)),
        ),
        force_plates=plates,
        analogs=None,
    )
    received = []
    for index in range(len(frame_times)):
        message = deserialize(force_plate_frame(capture, index, 'ground'), FORCE_PLATE_FRAME)
        stamp = message.header.stamp.sec + message.header.stamp.nanosec * 1e-9
        grid = stamp + np.arange(message.samples) / message.sample_rate
        received.append(message.sample_times if len(message.sample_times) else grid)
    np.testing.assert_allclose(np.concatenate(received), plates.sampling.times, rtol=0, atol=1e-9)


def test_external_loads_column_groups_stand_for_whole_forces(data: Path) -> None:
    """A table streamed without its loads file: which plate holds all of a force's columns."""
    walk = read_external_loads(data / 'opensim' / 'gait2392_id' / 'subject01_walk1_grf.xml')
    assert [column_group(f) for f in walk.forces] == ['ground', '1_ground']
    floor = read_external_loads(data / 'opensim' / 'gait2392_so' / 'foot_floor_loads.xml')
    # the right foot takes the left foot's torque columns: no single group is it
    assert [column_group(f) for f in floor.forces] == [None, 'left_foot']
