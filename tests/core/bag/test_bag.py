"""Recordings: our writer read back by rosbags and mcap; splits, rosbag2 metadata, recovery."""

from __future__ import annotations

import itertools
import shutil
import signal
import subprocess
import sys
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from kinestream.core.bag.reader import bag_info, read_messages
from kinestream.core.bag.recover import recover
from kinestream.core.bag.topics import TopicInfo
from kinestream.core.bag.writer import MAX_OPEN_FILES, BagWriter
from kinestream.core.capture.c3d import read_c3d
from kinestream.core.capture.messages import ANALOG_FRAME, MARKER_FRAME, analog_frame, marker_frame
from kinestream.core.capture.timeline import to_ns
from kinestream.core.errors import BagError
from kinestream.core.reports.info import describe
from kinestream.launch.reindex import main as reindex

if TYPE_CHECKING:
    from pathlib import Path


class Decoded(NamedTuple):
    schema: object
    channel: object
    ros_msg: object


MCAP_MAGIC = b'\x89MCAP0\r\n'  # the last bytes of a finished MCAP file
QOS = {
    'history': 'keep_last',
    'depth': 100,
    'reliability': 'reliable',
    'durability': 'volatile',
    'deadline': {'sec': 0, 'nsec': 0},
    'lifespan': {'sec': 0, 'nsec': 0},
    'liveliness': 'automatic',
    'liveliness_lease_duration': {'sec': 0, 'nsec': 0},
    'avoid_ros_namespace_conventions': False,
}


def ros2_messages(file: Path) -> list:
    """Every message of an MCAP file decoded by mcap-ros2-support, in log-time order."""
    with file.open('rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        return [
            Decoded(schema, channel, ros_msg)
            for schema, channel, _, ros_msg in reader.iter_decoded_messages(log_time_order=True)
        ]


@pytest.fixture(scope='module')
def capture(data: Path):
    return read_c3d(data / 'custom' / 'ChgtDirection04.c3d')


def record(path: Path, capture, **options) -> None:
    with BagWriter(path, **options) as writer:
        writer.add_topic(TopicInfo('/mocap/markers', MARKER_FRAME, (QOS,)))
        writer.add_topic(TopicInfo('/mocap/analogs', ANALOG_FRAME, (QOS,)))
        for i in range(capture.n_frames):
            stamp = to_ns(capture.frame_times[i])
            writer.write('/mocap/markers', marker_frame(capture, i, 'lab'), log_time=stamp)
            writer.write('/mocap/analogs', analog_frame(capture, i, 'lab'), log_time=stamp)


def test_bag_round_trip_rosbags_decodes_every_message(tmp_path: Path, capture) -> None:
    bag = tmp_path / 'bag'
    record(bag, capture)
    frames = []
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_KILTED)) as reader:
        assert {c.topic for c in reader.connections} == {'/mocap/markers', '/mocap/analogs'}
        for connection, timestamp, raw in reader.messages():
            message = reader.deserialize(raw, connection.msgtype)
            if connection.topic == '/mocap/markers':
                frames.append(message.frame_index)
                expected = capture.markers.positions[message.frame_index].reshape(-1)
                np.testing.assert_array_equal(message.positions, expected)
                assert message.header.stamp.sec * 10**9 + message.header.stamp.nanosec == timestamp
    assert frames == list(range(capture.n_frames))


def test_bag_round_trip_mcap_ros2_decodes_every_message(tmp_path: Path, capture) -> None:
    bag = tmp_path / 'bag'
    record(bag, capture)
    info = bag_info(bag)
    counts: dict[str, int] = {}
    for file in info.files:
        for message in ros2_messages(file):
            counts[message.channel.topic] = counts.get(message.channel.topic, 0) + 1
            assert message.schema.encoding == 'ros2msg'
            assert 'offered_qos_profiles' in message.channel.metadata
            if message.channel.topic == '/mocap/analogs':
                window = capture.analogs.sampling.frame(message.ros_msg.frame_index)
                np.testing.assert_array_equal(
                    np.asarray(message.ros_msg.values), capture.analogs.values[window].reshape(-1)
                )
    assert counts == {'/mocap/markers': capture.n_frames, '/mocap/analogs': capture.n_frames}
    assert info.message_counts == counts


def test_bag_writer_never_overwrites(tmp_path: Path, capture) -> None:
    bag = tmp_path / 'bag'
    record(bag, capture)
    with pytest.raises(BagError, match='never overwritten'):
        record(bag, capture)


def test_bag_split_by_size_keeps_every_message_in_order(tmp_path: Path, capture) -> None:
    bag = tmp_path / 'bag'
    record(bag, capture, max_file_size=100_000, chunk_size=20_000)
    info = bag_info(bag)
    assert len(info.files) > 2
    messages = list(read_messages(bag))
    assert len(messages) == 2 * capture.n_frames
    times = [m.log_time for m in messages]
    assert times == sorted(times)
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_KILTED)) as reader:
        assert sum(1 for _ in reader.messages()) == 2 * capture.n_frames


def test_bag_split_by_duration(tmp_path: Path, capture) -> None:
    bag = tmp_path / 'bag'
    record(bag, capture, max_file_duration=250_000_000)
    info = bag_info(bag)
    assert len(info.files) == 5  # 1.01 s of capture in files of 0.25 s
    assert sum(info.message_counts.values()) == 2 * capture.n_frames


WRITE_AND_DIE = """
import os, signal, sys
from pathlib import Path
from kinestream.core.capture.c3d import read_c3d
from kinestream.core.bag.topics import TopicInfo
from kinestream.core.bag.writer import MAX_OPEN_FILES, BagWriter
from kinestream.core.capture.messages import MARKER_FRAME, marker_frame
capture = read_c3d(sys.argv[1])
writer = BagWriter(Path(sys.argv[2]), chunk_size=16_000)
writer.add_topic(TopicInfo('/mocap/markers', MARKER_FRAME))
for i in range(153):
    writer.write('/mocap/markers', marker_frame(capture, i, 'lab'), log_time=i)
os.kill(os.getpid(), signal.SIGKILL)
"""


def test_bag_recover_after_kill_keeps_every_completed_chunk(
    tmp_path: Path, data: Path, capture
) -> None:
    bag = tmp_path / 'killed'
    result = subprocess.run(
        [
            sys.executable,
            '-c',
            WRITE_AND_DIE,
            str(data / 'custom' / 'ChgtDirection04.c3d'),
            str(bag),
        ],
        check=False,
        timeout=60,
    )
    assert result.returncode == -signal.SIGKILL
    assert not (bag / 'metadata.yaml').exists()
    with pytest.raises(BagError, match='reindex'):
        bag_info(bag)
    recovery = recover(bag)
    assert recovery.repaired == ('killed_0.mcap',)
    kept = recovery.messages['killed_0.mcap']
    # every chunk completed before the kill survives; the one in progress is lost
    per_chunk = -(-16_000 // len(marker_frame(capture, 0, 'lab')))
    assert 153 - per_chunk <= kept < 153
    frames = [m.ros_msg.frame_index for m in ros2_messages(bag / 'killed_0.mcap')]
    assert frames == list(range(kept))
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_KILTED)) as reader:
        assert sum(1 for _ in reader.messages()) == kept
    assert (bag / 'killed_0.mcap.truncated').exists()


def rosbag2_records(file: Path) -> list[dict]:
    """The rosbag2 Metadata records of an MCAP file, as mcap reads them, their YAML parsed."""
    with file.open('rb') as stream:
        records = list(make_reader(stream).iter_metadata())
    assert {r.name for r in records} == {'rosbag2'}
    return [yaml.safe_load(r.metadata['serialized_metadata']) for r in records]


def test_bag_writer_rosbag2_metadata_record_as_rosbag2_storage_mcap(
    tmp_path: Path, capture
) -> None:
    bag = tmp_path / 'bag'
    record(bag, capture, max_file_size=100_000, chunk_size=20_000)
    final = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    files = bag_info(bag).files
    assert len(files) > 2
    for k, file in enumerate(files):
        opened, finished = rosbag2_records(file)  # one when opened, one when finished
        assert [f['path'] for f in opened['files']] == [f.name for f in files[: k + 1]]
        assert opened['files'][k]['message_count'] == 0
        assert opened['version'] == final['version'] == 9
        # finished once its successor took every topic past it: its own count is final
        assert finished['files'][k] == final['files'][k]
    assert rosbag2_records(files[-1])[-1] == final


def test_bag_writer_without_messages_leaves_nothing(tmp_path: Path, capture) -> None:
    bag = tmp_path / 'bag'
    writer = BagWriter(bag)
    writer.add_topic(TopicInfo('/mocap/markers', MARKER_FRAME, (QOS,)))
    assert writer.close() is None
    assert not bag.exists()
    record(bag, capture)  # the same path takes a recording afterwards
    assert bag_info(bag).message_counts['/mocap/markers'] == capture.n_frames


def file_messages(file: Path) -> list:
    """The Message records of an MCAP file, read by mcap itself, in log-time order."""
    with file.open('rb') as stream:
        return [m for _, _, m in make_reader(stream).iter_messages(log_time_order=True)]


def file_log_times(file: Path) -> list[int]:
    """Log times of an MCAP file's messages, read by mcap itself."""
    return [m.log_time for m in file_messages(file)]


def record_lagging(path: Path, capture, lag: int, **options) -> None:
    """Markers and analogs, the analogs ``lag`` frames behind, as a topic that lags another."""
    stamps = [to_ns(t) for t in capture.frame_times]
    with BagWriter(path, **options) as writer:
        writer.add_topic(TopicInfo('/mocap/markers', MARKER_FRAME, (QOS,)))
        writer.add_topic(TopicInfo('/mocap/analogs', ANALOG_FRAME, (QOS,)))
        for i in range(capture.n_frames + lag):
            if i < capture.n_frames:
                writer.write('/mocap/markers', marker_frame(capture, i, 'lab'), log_time=stamps[i])
            if i >= lag:
                frame = analog_frame(capture, i - lag, 'lab')
                writer.write('/mocap/analogs', frame, log_time=stamps[i - lag])


def read_stamped(bag: Path) -> list[tuple[int, int, int]]:
    """(log time, publish time, header stamp) of every message, ns, decoded by mcap-ros2."""
    stamped = []
    for file in bag_info(bag).files:
        for decoded, message in zip(ros2_messages(file), file_messages(file), strict=True):
            stamp = decoded.ros_msg.header.stamp
            stamped.append(
                (message.log_time, message.publish_time, stamp.sec * 10**9 + stamp.nanosec)
            )
    return stamped


def file_spans(bag: Path) -> list[tuple[int, int]]:
    return [(min(t), max(t)) for t in map(file_log_times, bag_info(bag).files)]


@pytest.mark.parametrize(
    ('lag', 'options'),
    [
        (40, {'max_file_size': 100_000, 'chunk_size': 20_000}),
        # a lag of three files: the full ones stay open until the analogs pass them
        (150, {'max_file_duration': 250_000_000}),
    ],
)
def test_bag_split_log_times_never_go_back_across_files(
    tmp_path: Path, capture, lag: int, options: dict[str, int]
) -> None:
    bag = tmp_path / 'bag'
    record_lagging(bag, capture, lag, **options)
    spans = file_spans(bag)
    assert len(spans) > 2
    for (_, end), (start, _) in itertools.pairwise(spans):
        assert end < start
    for log_time, publish_time, stamp in read_stamped(bag):
        assert log_time == publish_time == stamp


def test_bag_split_topic_lagging_beyond_the_open_files_goes_forward(
    tmp_path: Path, capture
) -> None:
    # the analogs MAX_OPEN_FILES + 2 files behind: the oldest files are finished without them
    bag = tmp_path / 'bag'
    rate = round(1 / (capture.frame_times[1] - capture.frame_times[0]))
    lag = (MAX_OPEN_FILES + 2) * rate // 10
    record_lagging(bag, capture, lag, max_file_duration=100_000_000)
    spans = file_spans(bag)
    for (_, end), (start, _) in itertools.pairwise(spans):
        assert end < start
    stamped = read_stamped(bag)
    assert all(publish_time == stamp for _, publish_time, stamp in stamped)
    moved = [(log_time, stamp) for log_time, _, stamp in stamped if log_time != stamp]
    assert moved
    assert all(log_time > stamp for log_time, stamp in moved)
    assert len(moved) < len(stamped) // 4


def test_bag_split_topic_that_stopped_holds_no_file_open(tmp_path: Path, capture) -> None:
    # the analogs send one message and stop: the files the markers fill are finished as they go
    bag = tmp_path / 'bag'
    stamps = [to_ns(t) for t in capture.frame_times]
    with BagWriter(bag, max_file_duration=100_000_000) as writer:
        writer.add_topic(TopicInfo('/mocap/markers', MARKER_FRAME, (QOS,)))
        writer.add_topic(TopicInfo('/mocap/analogs', ANALOG_FRAME, (QOS,)))
        writer.write('/mocap/analogs', analog_frame(capture, 0, 'lab'), log_time=stamps[0])
        for i in range(capture.n_frames):
            writer.write('/mocap/markers', marker_frame(capture, i, 'lab'), log_time=stamps[i])
        files = sorted(bag.glob('*.mcap'), key=lambda f: int(f.stem.rsplit('_', 1)[1]))
        assert len(files) > MAX_OPEN_FILES
        # a finished MCAP file ends with the magic bytes; at most the newest two are still open
        finished = [file.read_bytes().endswith(MCAP_MAGIC) for file in files]
    assert all(finished[:-2]), finished


def test_bag_split_message_older_than_a_finished_file_keeps_its_time_as_publish_time(
    tmp_path: Path, capture
) -> None:
    # a replay looping back to its first frame after two files were finished
    bag = tmp_path / 'bag'
    stamps = [to_ns(t) for t in capture.frame_times]
    with BagWriter(bag, max_file_duration=250_000_000) as writer:
        writer.add_topic(TopicInfo('/mocap/markers', MARKER_FRAME, (QOS,)))
        for i in [*range(capture.n_frames), 0]:
            writer.write('/mocap/markers', marker_frame(capture, i, 'lab'), log_time=stamps[i])
    last = bag_info(bag).files[-1]
    with last.open('rb') as stream:
        messages = [m for _, _, m in make_reader(stream).iter_messages(log_time_order=False)]
    looped = messages[-1]
    assert looped.publish_time == stamps[0]
    spans = [(min(t), max(t)) for t in map(file_log_times, bag_info(bag).files)]
    assert all(end < start for (_, end), (start, _) in itertools.pairwise(spans))
    # logged at the earliest time still open: past every finished file, before its own file
    assert spans[-2][1] < looped.log_time <= min(m.log_time for m in messages[:-1])


def test_bag_single_mcap_file_reads_as_the_bag_of_that_file(tmp_path: Path, capture) -> None:
    bag = tmp_path / 'bag'
    record(bag, capture)
    (file,) = bag_info(bag).files
    whole, single = bag_info(bag), bag_info(file)
    assert single.files == (file,)
    assert single.topics == whole.topics
    assert single.message_counts == whole.message_counts
    assert (single.start, single.duration) == (whole.start, whole.duration)
    assert list(read_messages(file)) == list(read_messages(bag))


def test_bag_truncated_file_names_truncation_and_reindex(tmp_path: Path, capture) -> None:
    bag = tmp_path / 'bag'
    record(bag, capture, chunk_size=20_000)
    (file,) = bag_info(bag).files
    file.write_bytes(file.read_bytes()[: file.stat().st_size // 2])
    reindex = (
        f'{file}: truncated: .* `kinestream-bag-reindex {bag}` recovers the messages it holds '
        rf'\(move {bag}/metadata.yaml away first\)'
    )
    with pytest.raises(BagError, match=reindex):
        list(read_messages(bag))
    with pytest.raises(BagError, match=reindex):
        describe(bag)
    with pytest.raises(BagError, match=f'{file}: truncated'):
        bag_info(file)
    (bag / 'metadata.yaml').unlink()
    recovery = recover(bag)
    assert recovery.repaired == (file.name,)
    assert 0 < recovery.messages[file.name] < 2 * capture.n_frames
    assert len(rosbag2_records(file)) == 1  # the record written when it was opened, kept


def test_bag_recover_refuses_a_file_that_is_not_mcap(
    tmp_path: Path, data: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / 'bag'
    bag.mkdir()
    c3d = data / 'custom' / 'ChgtDirection04.c3d'
    file = bag / 'bag_0.mcap'
    shutil.copyfile(c3d, file)
    with pytest.raises(BagError, match=f'{file}: not an MCAP file'):
        recover(bag)
    assert sorted(p.name for p in bag.iterdir()) == ['bag_0.mcap']  # nothing written
    assert file.read_bytes() == c3d.read_bytes()
    assert reindex([str(bag)]) == 1  # kinestream-bag-reindex
    assert 'not an MCAP file' in capsys.readouterr().err
    assert not (bag / 'metadata.yaml').exists()
