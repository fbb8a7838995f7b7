"""Recording round trips: our writer, read back by rosbags and by mcap-ros2; split; recovery."""

from __future__ import annotations

import signal
import subprocess
import sys
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from kinestream.core.bag.reader import bag_info, read_messages
from kinestream.core.bag.recover import recover
from kinestream.core.bag.topics import TopicInfo
from kinestream.core.bag.writer import BagWriter
from kinestream.core.c3d import read_c3d
from kinestream.core.errors import BagError
from kinestream.core.mocap_messages import ANALOG_FRAME, MARKER_FRAME, analog_frame, marker_frame
from kinestream.core.timeline import to_ns

if TYPE_CHECKING:
    from pathlib import Path


class Decoded(NamedTuple):
    schema: object
    channel: object
    ros_msg: object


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
from kinestream.core.c3d import read_c3d
from kinestream.core.bag.topics import TopicInfo
from kinestream.core.bag.writer import BagWriter
from kinestream.core.mocap_messages import MARKER_FRAME, marker_frame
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
