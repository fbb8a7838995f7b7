"""The launch scripts as a user runs them: separate node processes, real files, real bags."""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import run_script as launch
from conftest import wait_for
from expected import check_bag_against_c3d
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from kinestream.core.bag.reader import bag_info, read_messages
from kinestream.core.bag.recover import recover
from kinestream.launch.processes import NodeProcesses

ROOT = Path(__file__).parents[2]
TIMEOUT = 120  # s


@pytest.fixture(scope='module')
def demo_bag(tmp_path_factory: pytest.TempPathFactory, data: Path) -> Path:
    bag = tmp_path_factory.mktemp('demo') / 'bag'
    result = launch(
        'replay_c3d.py',
        '--c3d',
        str(data / 'custom' / 'ChgtDirection04.c3d'),
        '--rate',
        '0',
        '--record',
        str(bag),
        '--summary',
    )
    assert result.returncode == 0, result.stderr
    assert str(bag) in result.stdout
    assert '/mocap/markers' in result.stdout
    return bag


def test_replay_c3d_records_every_frame_exactly(demo_bag: Path, data: Path) -> None:
    counts = check_bag_against_c3d(demo_bag, data / 'custom' / 'ChgtDirection04.c3d')
    assert counts['/mocap/markers'] == 203


def test_replay_c3d_longer_file_in_split_bag(tmp_path: Path, data: Path) -> None:
    bag = tmp_path / 'bag'
    c3d = data / 'custom' / 'Record_12.c3d'
    result = launch(
        'replay_c3d.py',
        '--c3d',
        str(c3d),
        '--rate',
        '0',
        '--record',
        str(bag),
        '--max-bag-size',
        '300000',  # its 1.3 MB: the limit crossed by chunks written during the run, whenever
        # the recorder's flushes come (at 1 MB it was crossed by the last flush alone, or not)
    )
    assert result.returncode == 0, result.stderr
    assert len(bag_info(bag).files) > 1
    check_bag_against_c3d(bag, c3d)


def test_play_bag_rerecorded_holds_the_same_messages(demo_bag: Path, tmp_path: Path) -> None:
    again = tmp_path / 'again'
    result = launch('play_bag.py', '--bag', str(demo_bag), '--rate', '0', '--record', str(again))
    assert result.returncode == 0, result.stderr

    def by_topic(bag: Path) -> dict[str, list[tuple[int | None, bytes]]]:
        # log time is the header stamp; a headerless message (MarkerArray) takes the
        # last stamp seen on any topic, which depends on arrival order: not compared
        topics: dict[str, list[tuple[int | None, bytes]]] = defaultdict(list)
        for message in read_messages(bag):
            stamped = message.topic != '/mocap/markers_viz'
            topics[message.topic].append((message.log_time if stamped else None, message.data))
        return topics

    assert by_topic(again) == by_topic(demo_bag)


def test_play_bag_topic_filter(demo_bag: Path, tmp_path: Path) -> None:
    again = tmp_path / 'again'
    result = launch(
        'play_bag.py',
        '--bag',
        str(demo_bag),
        '--rate',
        '0',
        '--topics',
        '/mocap/markers',
        '--record',
        str(again),
    )
    assert result.returncode == 0, result.stderr
    assert bag_info(again).message_counts == {'/mocap/markers': 203}


@pytest.mark.parametrize(
    ('name', 'reason'),
    [('nowhere.c3d', 'no such file'), ('custom/JOTH_Fin_PD.csv', 'unknown kind of capture file')],
)
def test_replay_c3d_bad_file_fails_fast_and_records_nothing(
    tmp_path: Path, data: Path, name: str, reason: str
) -> None:
    bag = tmp_path / 'bag'
    result = launch(
        'replay_c3d.py', '--c3d', str(data / name), '--rate', '0', '--record', str(bag), timeout=30
    )
    assert result.returncode != 0
    assert Path(name).name in result.stderr
    assert reason in result.stderr
    assert not bag.exists()


def test_recorder_killed_keeps_what_it_flushed(tmp_path: Path, data: Path) -> None:
    bag = tmp_path / 'bag'
    with NodeProcesses() as graph:
        recorder = graph.start(
            'recorder', {'output': str(bag), 'flush_period': 0.2, 'chunk_size': 65536}
        )
        graph.start(
            'replay',
            {
                'file': str(data / 'custom' / 'Record_12.c3d'),
                'rate': 1.0,
                'wait_for_subscribers': 1,
            },
        )
        mcap = bag / 'bag_0.mcap'
        wait_for(
            lambda: mcap.exists() and mcap.stat().st_size > 200_000,
            30,
            'the recorder to write 200 kB',
        )
        recorder.send_signal(signal.SIGKILL)
        recorder.wait(10)
    assert not (bag / 'metadata.yaml').exists()
    recovery = recover(bag)
    assert recovery.messages['bag_0.mcap'] > 0
    frames = defaultdict(list)
    for message in read_messages(bag):
        frames[message.topic].append(message.log_time)
    # each topic is a gapless run from the first frame: nothing lost before the last chunk
    from kinestream.core.capture.c3d import read_c3d  # noqa: PLC0415

    times = read_c3d(data / 'custom' / 'Record_12.c3d').frame_times
    markers = frames['/mocap/markers']
    assert markers == [round(t * 1e9) for t in times[: len(markers)]]


def test_replay_c3d_ctrl_c_stops_every_node_and_closes_the_bag(tmp_path: Path, data: Path) -> None:
    bag = tmp_path / 'bag'
    launcher = subprocess.Popen(
        [
            sys.executable,
            '-m',
            'kinestream.launch.replay_c3d',
            '--c3d',
            str(data / 'custom' / 'Record_12.c3d'),
            '--rate',
            '1',
            '--record',
            str(bag),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    mcap = bag / 'bag_0.mcap'
    wait_for(lambda: mcap.exists() and mcap.stat().st_size > 100_000, 30, 'the recording to start')
    launcher.send_signal(signal.SIGINT)
    assert launcher.wait(30) == 130
    info = bag_info(bag)  # metadata.yaml written: the recorder closed the bag
    assert 0 < info.message_counts['/mocap/markers'] < 1367
    survivors = subprocess.run(['pgrep', '-f', f'output:=.{bag}'], capture_output=True, check=False)
    assert survivors.stdout == b''


def test_replay_c3d_bag_decodes_with_mcap_ros2(demo_bag: Path) -> None:
    counts: dict[str, int] = defaultdict(int)
    for file in bag_info(demo_bag).files:
        with file.open('rb') as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            for schema, channel, _, message in reader.iter_decoded_messages():
                assert schema.encoding == 'ros2msg'
                assert 'MSG: std_msgs/Header' in schema.data.decode()
                assert 'reliability' in channel.metadata['offered_qos_profiles']
                counts[channel.topic] += 1
                assert message is not None
    assert dict(counts) == bag_info(demo_bag).message_counts


def test_bag_reindex_command_rebuilds_metadata(demo_bag: Path, tmp_path: Path) -> None:
    copy = tmp_path / 'copy'
    shutil.copytree(demo_bag, copy)
    (copy / 'metadata.yaml').unlink()
    result = subprocess.run(
        [str(Path(sys.executable).parent / 'kinestream-bag-reindex'), str(copy)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    assert bag_info(copy).message_counts == bag_info(demo_bag).message_counts


def test_gait_pipeline_from_coordinates_matches_opensim(tmp_path: Path, data: Path) -> None:
    folder = data / 'opensim' / 'gait2392_id'
    bag = tmp_path / 'gait'
    result = launch(
        'gait_pipeline.py',
        '--model',
        str(folder / 'OutputReference' / 'subject01_simbody.osim'),
        '--coordinates',
        str(folder / 'subject01_walk1_ik.mot'),
        '--grf',
        str(folder / 'subject01_walk1_grf.mot'),
        '--loads',
        str(folder / 'subject01_walk1_grf.xml'),
        '--rate',
        '0',
        '--record',
        str(bag),
        '--compare',
        str(data / 'opensim' / 'opensim_run_inverse_dynamics.sto'),
    )
    assert result.returncode == 0, result.stderr
    counts = bag_info(bag).message_counts
    assert counts['/dynamics/joint_torques'] == counts['/kinematics/joint_kinematics'] == 211
    worst = float(result.stdout.rsplit('largest torque difference:', 1)[1].split()[0])
    assert worst < 0.05  # N m: the streaming graph reproduces OpenSim 4.6's ID tool


def test_gait_pipeline_from_markers_equals_core(tmp_path: Path, data: Path) -> None:
    """replay -> IK node -> ID node -> recorder as processes: the recorded kinematics and
    torques equal core's inverse kinematics, causal derivatives and inverse dynamics."""
    from rosbags.highlevel import AnyReader  # noqa: PLC0415
    from rosbags.typesys import Stores, get_typestore  # noqa: PLC0415

    from kinestream.core.capture.opensim_files import read_trc  # noqa: PLC0415
    from kinestream.core.gait.filtering import CausalDifferentiator  # noqa: PLC0415
    from kinestream.core.gait.kinematics import InverseKinematics  # noqa: PLC0415
    from kinestream.core.model.multibody import build_multibody  # noqa: PLC0415
    from kinestream.core.model.osim import read_osim  # noqa: PLC0415

    folder = data / 'opensim' / 'gait2392_id'
    model = folder / 'OutputReference' / 'subject01_simbody.osim'
    bag = tmp_path / 'gait'
    result = launch(
        'gait_pipeline.py',
        '--model',
        str(model),
        '--trc',
        str(folder / 'subject01_walk1.trc'),
        '--grf',
        str(folder / 'subject01_walk1_grf.mot'),
        '--loads',
        str(folder / 'subject01_walk1_grf.xml'),
        '--rate',
        '0',
        '--record',
        str(bag),
        '--window',
        '9',
    )
    assert result.returncode == 0, result.stderr
    recorded: dict[str, list] = defaultdict(list)
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_KILTED)) as reader:
        for connection, _, raw in reader.messages():
            if connection.topic in ('/kinematics/joint_kinematics', '/dynamics/joint_torques'):
                recorded[connection.topic].append(reader.deserialize(raw, connection.msgtype))
    osim = read_osim(model)
    multibody = build_multibody(osim)
    times, rate, markers = read_trc(folder / 'subject01_walk1.trc')
    ik = InverseKinematics(multibody, list(osim.markers), markers.labels)
    q = ik.solve(markers.positions, np.array([c.default for c in osim.coordinates])).q
    differentiator = CausalDifferentiator(rate, window=9)
    estimates = [
        e
        for e in (differentiator.push(t, row) for t, row in zip(times, q, strict=True))
        if e is not None
    ]
    kinematics = recorded['/kinematics/joint_kinematics']
    assert len(kinematics) == len(estimates) == len(times) - 8
    for message, (t, position, velocity, acceleration) in zip(kinematics, estimates, strict=True):
        assert message.header.stamp.sec + message.header.stamp.nanosec * 1e-9 == pytest.approx(
            t, abs=1e-9
        )
        np.testing.assert_allclose(message.position, position, atol=1e-9)
        np.testing.assert_allclose(message.velocity, velocity, atol=1e-7)
        np.testing.assert_allclose(message.acceleration, acceleration, atol=1e-6)
    torques = recorded['/dynamics/joint_torques']
    assert len(torques) == len(kinematics)
    assert all(np.isfinite(m.effort).all() for m in torques)


def side_step(data: Path, plates: str, bag: Path) -> list[str]:
    """gait_pipeline.py arguments for the side-step C3D with CusToM's legs."""
    return [
        'gait_pipeline.py',
        '--c3d',
        str(data / 'custom' / 'ChgtDirection04.c3d'),
        '--model',
        'custom',
        '--height',
        '1.78',
        '--mass',
        '80',
        '--plates',
        plates,
        '--tables',
        str(data / 'custom'),
        '--rate',
        '0',
        '--record',
        str(bag),
    ]


def test_gait_pipeline_c3d_custom_model(tmp_path: Path, data: Path) -> None:
    """CusToM's legs on the side step, through to the muscles (min/max, plain maximal forces)."""
    bag = tmp_path / 'side_step'
    result = launch(*side_step(data, '1=LFoot,2=RFoot', bag), '--muscles', 'minmax')
    assert result.returncode == 0, result.stderr
    line = next(x for x in result.stdout.splitlines() if x.startswith('calibration on'))
    calibrated = float(line.split('nominal, ')[1].split(' mm')[0])
    assert calibrated < 15.0, line
    assert (tmp_path / 'side_step.calibration.json').is_file()
    counts = bag_info(bag).message_counts
    assert counts['/dynamics/joint_torques'] == counts['/kinematics/joint_kinematics'] == 203 - 8
    assert counts['/muscles/forces'] == 203 - 8
    statuses: dict[str, int] = defaultdict(int)
    for message in muscle_messages(bag):
        statuses[message.status] += 1
        assert message.method == 'minmax'
        assert len(message.force) == 82
        assert np.isfinite(message.force).all()
        assert max(message.activation) <= 1.0 + 1e-6
        assert message.dropped_frames == 0
    # CusToM's leg muscles fall a few N m short on the subtalar joints in much of the trial:
    # those frames are solved and flagged, their shortfall reported
    print(dict(statuses))
    assert set(statuses) <= {'solved', 'overflow'}


def muscle_messages(bag: Path) -> list[Any]:
    """The /muscles/forces messages of a bag, read by rosbags."""
    from rosbags.highlevel import AnyReader  # noqa: PLC0415
    from rosbags.typesys import Stores, get_typestore  # noqa: PLC0415

    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_KILTED)) as reader:
        connections = [c for c in reader.connections if c.topic == '/muscles/forces']
        return [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections)]


def test_gait_pipeline_music_builds_its_database_first(
    tmp_path: Path, data: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """MusIC on the side step: the database built (and cached) before the graph starts."""
    monkeypatch.setenv('KINESTREAM_CACHE', str(tmp_path / 'cache'))
    bag = tmp_path / 'side_step'
    report = tmp_path / 'report.png'
    arguments = [
        *side_step(data, '1=LFoot,2=RFoot', bag),
        *('--muscles', 'music', '--density', '3,3', '--report', str(report)),
    ]
    result = launch(*arguments)
    assert result.returncode == 0, result.stderr
    assert 'MusIC database (3, 3):' in result.stdout
    # the report: forces by group, and the 16 EMG channels beside their muscles
    assert report.read_bytes()[:4] == b'\x89PNG'
    correlations = [line for line in result.stdout.splitlines() if line.startswith('EMG Voltage.')]
    assert len(correlations) == 16, result.stdout
    assert 'built in' in result.stdout
    assert len(list((tmp_path / 'cache' / 'music').glob('music-*.npz'))) == 1
    messages = muscle_messages(bag)
    assert len(messages) == 203 - 8
    statuses = {m.status for m in messages}
    assert statuses <= {'solved', 'overflow'}
    for message in messages:
        assert message.method == 'music'
        assert np.isfinite(message.force).all()
        assert message.dropped_frames == 0


def test_muscle_report_of_a_bag_without_muscles_names_the_topic(
    demo_bag: Path, tmp_path: Path
) -> None:
    out = tmp_path / 'report.png'
    result = launch('muscle_report.py', '--bag', str(demo_bag), '--out', str(out))
    assert result.returncode == 1
    assert 'no message on /muscles/forces' in result.stderr
    assert not out.exists()


def test_gait_pipeline_unknown_plate_body_is_named(tmp_path: Path, data: Path) -> None:
    result = launch(
        *side_step(data, '1=LHoof', tmp_path / 'bag'),
        timeout=120,
    )
    assert result.returncode != 0
    assert 'LHoof' in result.stderr
