"""The replay's events (/mocap/events) and segment poses (/mocap/rotations), live and recorded."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np
import pytest
from c3d_samples import rotation_file
from conftest import Spinner, wait_for
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from kinestream.core.capture.c3d import read_c3d
from kinestream.core.capture.messages import event_frames
from kinestream.nodes.recorder import Recorder
from kinestream.nodes.replay import CaptureReplay
from kinestream_msgs.msg import CaptureEvent, MarkerFrame

if TYPE_CHECKING:
    from pathlib import Path

TIMEOUT = 60.0  # s
RELIABLE = QoSProfile(
    history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE, depth=1000
)


def seconds(stamp: object) -> float:
    return stamp.sec + stamp.nanosec * 1e-9  # type: ignore[attr-defined]


def replay(context: object, path: Path, rate: float, topics: list[str]) -> CaptureReplay:
    """A replay of ``path`` that starts once ``topics`` have a subscriber."""
    return CaptureReplay(
        context=context,
        parameter_overrides=[
            Parameter('file', value=str(path)),
            Parameter('rate', value=rate),
            Parameter('viz_rate', value=0.0),
            Parameter('wait_for_subscribers', value=1),
            Parameter('wait_topics', value=topics),
        ],
    )


@pytest.mark.parametrize(
    'name',
    [
        'PiG_Motion-FlatFoot-Full.c3d',  # EVENT group: foot strikes and offs, left and right
        'Eb015pi.c3d',  # the header's events
    ],
)
def test_replay_publishes_every_event_at_its_stamp_in_order(
    ros_context, data: Path, name: str
) -> None:
    path = data / 'c3d' / name
    events = read_c3d(path).events
    assert events is not None
    client = Node('events_test', context=ros_context)
    received: list[CaptureEvent] = []
    client.create_subscription(CaptureEvent, '/mocap/events', received.append, RELIABLE)
    node = replay(ros_context, path, 0.0, ['/mocap/events'])
    spinner = Spinner(ros_context, [node, client])
    try:
        wait_for(lambda: len(received) >= len(events.times), TIMEOUT, 'every event')
        wait_for(node.streamer.finished.is_set, TIMEOUT, 'the replay to finish')
        time.sleep(0.2)  # nothing more comes
    finally:
        spinner.stop()
        node.destroy_node()
        client.destroy_node()
    assert [seconds(m.header.stamp) for m in received] == pytest.approx(events.times, abs=1e-9)
    assert [m.label for m in received] == list(events.labels)
    assert [m.context for m in received] == list(events.contexts)
    assert [m.header.frame_id for m in received] == ['lab'] * len(events.times)


def test_replay_publishes_each_event_when_its_time_comes(ros_context, data: Path) -> None:
    path = data / 'c3d' / 'PiG_Motion-FlatFoot-Full.c3d'
    capture = read_c3d(path)
    rate = 2.0
    client = Node('events_pacing_test', context=ros_context)
    markers: dict[int, float] = {}
    arrivals: list[float] = []
    client.create_subscription(
        MarkerFrame,
        '/mocap/markers',
        lambda m: markers.setdefault(m.frame_index, time.monotonic()),
        RELIABLE,
    )
    client.create_subscription(
        CaptureEvent, '/mocap/events', lambda _: arrivals.append(time.monotonic()), RELIABLE
    )
    node = replay(ros_context, path, rate, ['/mocap/events', '/mocap/markers'])
    spinner = Spinner(ros_context, [node, client])
    try:
        wait_for(lambda: len(markers) == capture.n_frames, TIMEOUT, 'every frame')
        wait_for(lambda: len(arrivals) == len(capture.events.times), TIMEOUT, 'every event')
    finally:
        spinner.stop()
        node.destroy_node()
        client.destroy_node()
    # the replay's start, as the frames show it: the earliest arrival less its frame's due time
    due = (capture.frame_times - capture.frame_times[0]) / rate
    start = min(markers[i] - due[i] for i in range(capture.n_frames))
    # each event comes with its frame: never before that frame is due at the replay's rate
    assert (np.array(arrivals) - start >= due[event_frames(capture)] - 0.01).all()


@pytest.mark.parametrize('name', ['c3d/Qualisys.c3d', 'rotations.c3d'])
def test_replay_events_and_rotations_are_recorded_and_decode(
    ros_context, data: Path, tmp_path: Path, name: str
) -> None:
    from rosbags.highlevel import AnyReader  # noqa: PLC0415
    from rosbags.typesys import Stores, get_typestore  # noqa: PLC0415

    if name == 'rotations.c3d':  # no shared file has a ROTATION group
        path = tmp_path / name
        rotation_file(path, ratio=2)
    else:
        path = data / name
    capture = read_c3d(path)
    bag = tmp_path / 'bag'
    recorder = Recorder(
        context=ros_context,
        parameter_overrides=[
            Parameter('output', value=str(bag)),
            Parameter('finish_on_status', value='/mocap/replay_status'),
        ],
    )
    node = CaptureReplay(
        context=ros_context,
        parameter_overrides=[
            Parameter('file', value=str(path)),
            Parameter('rate', value=0.0),
            Parameter('wait_for_subscribers', value=1),
        ],
    )
    spinner = Spinner(ros_context, [recorder, node])
    try:
        assert recorder.done.wait(TIMEOUT), f'recorder incomplete: {recorder.counts}'
    finally:
        recorder.close()
        spinner.stop()
        node.destroy_node()
        recorder.destroy_node()
    messages: dict[str, list[object]] = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_KILTED)) as reader:
        for connection, _, raw in reader.messages():
            message = reader.deserialize(raw, connection.msgtype)
            messages.setdefault(connection.topic, []).append(message)
    if capture.events is not None:
        events = messages['/mocap/events']
        assert [m.label for m in events] == list(capture.events.labels)
        stamps = [seconds(m.header.stamp) for m in events]
        assert stamps == pytest.approx(capture.events.times, abs=1e-9)
    if capture.rotations is not None:
        frames = messages['/mocap/rotations']
        assert [m.frame_index for m in frames] == list(range(capture.n_frames))
        rotation = np.concatenate([m.rotations for m in frames]).reshape(-1, 2, 3, 3)
        np.testing.assert_array_equal(rotation, capture.rotations.rotation)
    assert ('/mocap/events' in messages) == (capture.events is not None)
    assert ('/mocap/rotations' in messages) == (capture.rotations is not None)
