"""Recordings of real graphs, read back with mcap's own reader: log times, split files, metadata.

A rate-0 replay of Record_12 (1367 frames at 200 Hz, with the 3-D view on
/mocap/markers_viz) recorded into split files; a 3-D view that comes after a
later frame; and a recorder whose graph failed before its first message,
whose output path then takes a recording.
"""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING

import pytest
import yaml
from conftest import Spinner, wait_for
from conftest import run_script as launch
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.node import Node
from rclpy.parameter import Parameter
from visualization_msgs.msg import MarkerArray

from kinestream.core.bag.reader import bag_info
from kinestream.core.capture.c3d import read_c3d
from kinestream.core.capture.messages import marker_frame, markers_view
from kinestream.core.capture.timeline import to_ns
from kinestream.nodes.recorder import Recorder
from kinestream_msgs.msg import MarkerFrame

if TYPE_CHECKING:
    from pathlib import Path


@pytest.fixture(scope='module')
def split_bag(tmp_path_factory: pytest.TempPathFactory, data: Path) -> Path:
    bag = tmp_path_factory.mktemp('split') / 'bag'
    result = launch(
        'replay_c3d.py',
        '--c3d',
        str(data / 'custom' / 'Record_12.c3d'),
        '--rate',
        '0',
        '--record',
        str(bag),
        '--max-bag-size',
        '300000',
    )
    assert result.returncode == 0, result.stderr
    assert len(bag_info(bag).files) > 2
    return bag


def messages(file: Path, topics: list[str] | None = None) -> list[tuple[str, int, object]]:
    """(topic, log time, decoded message) of an MCAP file, by mcap and mcap-ros2, in file order."""
    with file.open('rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        return [
            (channel.topic, message.log_time, decoded)
            for _, channel, message, decoded in reader.iter_decoded_messages(
                topics=topics, log_time_order=False
            )
        ]


def test_recording_markers_viz_logged_at_their_markers_stamp(split_bag: Path) -> None:
    recorded = [m for file in bag_info(split_bag).files for m in messages(file)]
    frames = {t for topic, t, _ in recorded if topic == '/mocap/markers'}
    assert len(frames) == 1367
    viz = [(t, array) for topic, t, array in recorded if topic == '/mocap/markers_viz']
    assert len(viz) > 100
    for log_time, array in viz:
        stamp = array.markers[0].header.stamp
        assert log_time == stamp.sec * 1_000_000_000 + stamp.nanosec
        assert log_time in frames  # the stamp of the frame it shows


def test_recorder_logs_a_marker_array_at_its_first_markers_stamp(
    ros_context, tmp_path: Path, data: Path
) -> None:
    # the 3-D view of frame 0 comes after the markers of frame 150, as a lagging topic does
    capture = read_c3d(data / 'custom' / 'ChgtDirection04.c3d')
    bag = tmp_path / 'bag'
    topics = ['/mocap/markers', '/mocap/markers_viz']
    recorder = Recorder(
        context=ros_context,
        parameter_overrides=[
            Parameter('output', value=str(bag)),
            Parameter('topics', value=topics),
        ],
    )
    replay = Node('mocap_replay', context=ros_context)
    markers = replay.create_publisher(MarkerFrame, topics[0], 10)
    viz = replay.create_publisher(MarkerArray, topics[1], 10)
    spinner = Spinner(ros_context, [recorder])
    try:
        wait_for(
            lambda: markers.get_subscription_count() and viz.get_subscription_count(),
            30,
            'the recorder to subscribe',
        )
        markers.publish(marker_frame(capture, 150, 'lab'))
        wait_for(lambda: recorder.counts[topics[0]] == 1, 30, 'the markers to be recorded')
        viz.publish(markers_view(capture, 0, 'lab'))
        wait_for(lambda: recorder.counts[topics[1]] == 1, 30, 'the 3-D view to be recorded')
    finally:
        recorder.close()
        spinner.stop()
        replay.destroy_node()
        recorder.destroy_node()
    (file,) = bag_info(bag).files
    logged = {topic: t for topic, t, _ in messages(file)}
    assert logged == {
        '/mocap/markers': to_ns(capture.frame_times[150]),
        '/mocap/markers_viz': to_ns(capture.frame_times[0]),
    }


def test_recording_split_files_never_go_back_in_log_time(split_bag: Path) -> None:
    spans = []
    for file in bag_info(split_bag).files:
        times = [t for _, t, _ in messages(file)]
        spans.append((min(times), max(times)))
    for (_, end), (start, _) in itertools.pairwise(spans):
        assert end < start, spans


def test_recording_rosbag2_metadata_record_in_every_file(split_bag: Path) -> None:
    final = yaml.safe_load((split_bag / 'metadata.yaml').read_text())
    files = bag_info(split_bag).files
    for k, file in enumerate(files):
        with file.open('rb') as stream:
            records = [r for r in make_reader(stream).iter_metadata() if r.name == 'rosbag2']
        opened, finished = (yaml.safe_load(r.metadata['serialized_metadata']) for r in records)
        assert opened['files'][-1]['path'] == file.name
        assert finished['files'][k] == final['rosbag2_bagfile_information']['files'][k]
        if k == len(files) - 1:
            assert finished == final['rosbag2_bagfile_information']


def test_recording_after_a_graph_that_failed_before_any_message(
    ros_context, tmp_path: Path, data: Path
) -> None:
    # the replay advertised its markers and died before publishing: the recorder closes
    bag = tmp_path / 'bag'
    recorder = Recorder(
        context=ros_context,
        parameter_overrides=[
            Parameter('output', value=str(bag)),
            Parameter('topics', value=['/mocap/markers']),
        ],
    )
    replay = Node('mocap_replay', context=ros_context)
    replay.create_publisher(MarkerFrame, '/mocap/markers', 10)
    spinner = Spinner(ros_context, [recorder])
    try:
        wait_for(lambda: '/mocap/markers' in recorder.counts, 30, 'the recorder to subscribe')
        replay.destroy_node()
        assert recorder.close() is None
    finally:
        spinner.stop()
        recorder.destroy_node()
    assert not bag.exists()
    c3d = data / 'custom' / 'ChgtDirection04.c3d'
    result = launch('replay_c3d.py', '--c3d', str(c3d), '--rate', '0', '--record', str(bag))
    assert result.returncode == 0, result.stderr
    assert bag_info(bag).message_counts['/mocap/markers'] == 203
