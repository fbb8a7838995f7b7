"""Replay control through its real services: start paused, resume, pause, seek; real-time pacing."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np
import pytest
from conftest import Spinner, wait_for
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from kinestream.core.graph import STATUS
from kinestream.launch.processes import NodeProcesses
from kinestream.nodes.gate import SubscriberGate, unsubscribed
from kinestream.nodes.qos_profiles import qos_profile
from kinestream.nodes.replay import CaptureReplay
from kinestream_msgs.msg import MarkerFrame, ReplayStatus
from kinestream_msgs.srv import Seek

if TYPE_CHECKING:
    from collections.abc import Callable
    from pathlib import Path

TIMEOUT = 20.0


@pytest.fixture
def graph(ros_context, data: Path):
    replay = CaptureReplay(
        context=ros_context,
        parameter_overrides=[
            Parameter('file', value=str(data / 'custom' / 'ChgtDirection04.c3d')),
            Parameter('rate', value=1.0),
            Parameter('start_paused', value=True),
            Parameter('viz_rate', value=0.0),
        ],
    )
    client = Node('services_test', context=ros_context)
    frames: list[tuple[float, int]] = []
    statuses: list[ReplayStatus] = []
    client.create_subscription(
        MarkerFrame,
        '/mocap/markers',
        lambda m: frames.append((time.monotonic(), m.frame_index)),
        QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE),
    )
    client.create_subscription(
        ReplayStatus, '/mocap/replay_status', statuses.append, qos_profile(STATUS)
    )
    spinner = Spinner(ros_context, [replay, client])
    yield replay, client, frames, statuses
    spinner.stop()
    replay.destroy_node()
    client.destroy_node()


def call(client, kind, name: str, request):
    service = client.create_client(kind, name)
    assert service.wait_for_service(timeout_sec=TIMEOUT), f'{name} not available'
    future = service.call_async(request)
    wait_for(future.done, TIMEOUT, f'{name} to answer')
    client.destroy_client(service)
    return future.result()


def test_replay_services_pause_resume_seek(graph) -> None:
    _, client, frames, statuses = graph
    wait_for(
        lambda: statuses and statuses[-1].state == ReplayStatus.PAUSED, TIMEOUT, 'a PAUSED status'
    )
    assert statuses[-1].frames_published == 0
    assert call(client, Trigger, '/mocap_replay/resume', Trigger.Request()).success
    wait_for(lambda: len(frames) >= 20, TIMEOUT, '20 frames after resume')
    assert call(client, Trigger, '/mocap_replay/pause', Trigger.Request()).success
    wait_for(
        lambda: statuses[-1].state == ReplayStatus.PAUSED and statuses[-1].frames_published > 0,
        TIMEOUT,
        'PAUSED after pause',
    )
    paused_at = statuses[-1].next_frame
    published = statuses[-1].message_counts[statuses[-1].topics.index('/mocap/markers')]
    wait_for(lambda: len(frames) == published, TIMEOUT, 'the frames published before the pause')
    answer = call(client, Seek, '/mocap_replay/seek', Seek.Request(frame=150))
    assert answer.success
    assert answer.next_frame == 150
    refused = call(client, Seek, '/mocap_replay/seek', Seek.Request(frame=5000))
    assert not refused.success
    assert '5000' in refused.message
    received = len(frames)
    assert call(client, Trigger, '/mocap_replay/resume', Trigger.Request()).success
    wait_for(lambda: statuses[-1].state == ReplayStatus.FINISHED, TIMEOUT, 'FINISHED')
    published = statuses[-1].message_counts[statuses[-1].topics.index('/mocap/markers')]
    wait_for(lambda: len(frames) == published, TIMEOUT, 'every published frame')
    indices = [i for _, i in frames]
    assert indices[:received] == list(range(received))
    assert received <= paused_at + 1
    assert indices[received:] == list(range(150, 203))


def test_replay_rate_one_follows_the_capture_clock(ros_context, data: Path) -> None:
    node = Node('pacing_test', context=ros_context)
    arrivals: list[float] = []
    node.create_subscription(
        MarkerFrame,
        '/mocap/markers',
        lambda _: arrivals.append(time.monotonic()),
        QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE),
    )
    spinner = Spinner(ros_context, [node])  # EventsExecutor: each message as it comes
    replay = {
        'file': str(data / 'custom' / 'ChgtDirection04.c3d'),
        'rate': 1.0,
        'wait_for_subscribers': 1,
        'wait_topics': ['/mocap/markers'],
    }
    try:
        with NodeProcesses() as graph:
            graph.start('replay', replay)
            wait_for(lambda: len(arrivals) == 203, TIMEOUT, 'every frame')
    finally:
        spinner.stop()
        node.destroy_node()
    intervals = np.diff(arrivals)
    # frames arrive one capture period (5 ms at 200 Hz) apart, and the replay is never ahead
    assert np.median(intervals) == pytest.approx(1 / 200, rel=0.1)
    assert arrivals[-1] - arrivals[0] > 0.9 * 202 / 200


def short_replay(ros_context, data: Path, **parameters: object) -> CaptureReplay:
    """A rate-0 replay of a range of ChgtDirection04 that waits for a markers subscriber."""
    return CaptureReplay(
        context=ros_context,
        parameter_overrides=[
            Parameter('file', value=str(data / 'custom' / 'ChgtDirection04.c3d')),
            Parameter('rate', value=0.0),
            Parameter('wait_for_subscribers', value=1),
            Parameter('wait_topics', value=['/mocap/markers']),
            *(Parameter(name, value=value) for name, value in parameters.items()),
        ],
    )


def frame_listener(ros_context, name: str) -> tuple[Node, list[int], list[ReplayStatus]]:
    """A node collecting the frame indices of /mocap/markers and the replay statuses."""
    node = Node(name, context=ros_context)
    frames: list[int] = []
    statuses: list[ReplayStatus] = []
    node.create_subscription(
        MarkerFrame,
        '/mocap/markers',
        lambda m: frames.append(m.frame_index),
        QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE),
    )
    node.create_subscription(
        ReplayStatus, '/mocap/replay_status', statuses.append, qos_profile(STATUS)
    )
    return node, frames, statuses


def test_replay_loop_starts_again_at_the_first_frame(ros_context, data: Path) -> None:
    replay = short_replay(ros_context, data, loop=True, first_frame=20, last_frame=29)
    node, frames, _ = frame_listener(ros_context, 'loop_test')
    spinner = Spinner(ros_context, [replay, node])
    try:
        wait_for(lambda: len(frames) >= 35, TIMEOUT, '3.5 loops of 10 frames')
    finally:
        spinner.stop()
        replay.destroy_node()
        node.destroy_node()
    assert frames[:35] == [*range(20, 30)] * 3 + [*range(20, 25)]


def test_replay_repeat_plays_the_range_that_many_times_then_finishes(
    ros_context, data: Path
) -> None:
    replay = short_replay(ros_context, data, repeat=3, first_frame=20, last_frame=24)
    node, frames, statuses = frame_listener(ros_context, 'repeat_test')
    spinner = Spinner(ros_context, [replay, node])
    try:
        wait_for(
            lambda: bool(statuses) and statuses[-1].state == ReplayStatus.FINISHED,
            TIMEOUT,
            'FINISHED',
        )
        wait_for(lambda: len(frames) == 15, TIMEOUT, 'every frame')
    finally:
        spinner.stop()
        replay.destroy_node()
        node.destroy_node()
    assert frames == [*range(20, 25)] * 3
    assert statuses[-1].loops_completed == 2


def held_back(
    ros_context,
    data: Path,
    late_name: str,
    release: Callable[[Node], None],
    *,
    check: Callable[[CaptureReplay], None] = lambda _: None,
    **waits: object,
) -> list[int]:
    """The frames of a replay waiting (``waits``) for node ``late_name``, which ``release`` readies.

    For a second after the replay has its markers subscriber, no frame may go
    out (``check`` is asserted meanwhile); then ``release`` readies the node.
    """
    replay = short_replay(ros_context, data, first_frame=20, last_frame=24, **waits)
    node, frames, _ = frame_listener(ros_context, f'{late_name}_listener')
    spinner = Spinner(ros_context, [replay, node])
    late = Node(late_name, context=ros_context)
    try:
        wait_for(
            lambda: replay.count_subscribers('/mocap/markers') >= 1,
            TIMEOUT,
            'the markers subscriber',
        )
        # without the wait the stream would begin now; for a second it does not
        quiet_until = time.monotonic() + 1.0
        while time.monotonic() < quiet_until:
            assert frames == []
            check(replay)
            time.sleep(0.05)
        release(late)
        spinner.add(late)
        wait_for(lambda: len(frames) == 5, TIMEOUT, 'every frame once the late node is ready')
    finally:
        spinner.stop()
        replay.destroy_node()
        node.destroy_node()
        late.destroy_node()
    return frames


def test_replay_waits_for_the_graph_downstream(ros_context, data: Path) -> None:
    """No frame goes out while a node downstream (``wait_graph``) has not subscribed yet."""
    torques = '/dynamics/joint_torques'

    def still_absent(replay: CaptureReplay) -> None:
        assert unsubscribed(replay, {torques: ('late_node',)}) == [f'{torques}: late_node']

    frames = held_back(
        ros_context,
        data,
        'late_node',
        lambda late: late.create_subscription(JointState, torques, lambda _: None, 10),
        check=still_absent,
        wait_graph=[f'{torques}=late_node'],
    )
    assert frames == [*range(20, 25)]


@pytest.mark.parametrize('name', ['gated', '/gated'])
def test_replay_waits_for_the_gates_downstream(ros_context, data: Path, name: str) -> None:
    """No frame goes out until a node named in ``wait_ready`` (either way) has opened its gate."""
    # a gate with nothing to wait for opens at once, and says so
    frames = held_back(
        ros_context,
        data,
        'gated',
        lambda late: SubscriberGate(late, [], wanted=0, timeout=TIMEOUT),
        wait_ready=[name],
    )
    assert frames == [*range(20, 25)]
