"""The Foxglove bridge against a real WebSocket client, while the ride graph runs."""

from __future__ import annotations

import json
import struct
import time
from typing import TYPE_CHECKING

import numpy as np
import pytest
from conftest import Spinner, wait_for
from rclpy.parameter import Parameter
from websockets.sync.client import connect

from kinestream.core.bag.cdr import deserialize
from kinestream.core.errors import KinestreamError
from kinestream.nodes.foxglove_bridge import FoxgloveBridge
from kinestream.nodes.ride_replay import RideReplay
from kinestream.nodes.ride_safety import RideSafetyNode

if TYPE_CHECKING:
    from pathlib import Path

TIMEOUT = 30.0  # s
PROTOCOL = 'foxglove.sdk.v1'
MESSAGE_DATA = 0x01  # binary opcode of a message on a subscription
WANTED = ('/ride/seat_accel', '/ride/safety', '/ride/joint_states')


def advertised(ws, topics: tuple[str, ...]) -> dict[str, dict]:
    """Read the server's text messages until every topic is advertised: topic -> channel."""
    channels: dict[str, dict] = {}
    deadline = time.monotonic() + TIMEOUT
    while not set(topics) <= set(channels):
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            pytest.fail(f'channels advertised within {TIMEOUT} s: {sorted(channels)}')
        message = ws.recv(timeout=remaining)
        if isinstance(message, str):
            content = json.loads(message)
            if content.get('op') == 'advertise':
                channels |= {c['topic']: c for c in content['channels']}
    return channels


def test_bridge_serves_the_ride_to_a_websocket_client(ros_context, data: Path) -> None:
    bridge = FoxgloveBridge(
        context=ros_context,
        parameter_overrides=[Parameter('port', value=0), Parameter('discovery_period', value=0.1)],
    )
    safety = RideSafetyNode(context=ros_context, parameter_overrides=[])
    replay = RideReplay(
        context=ros_context,
        parameter_overrides=[
            Parameter('ride', value=str(data / 'winx' / 'winx_ride.json')),
            Parameter('duration', value=60.0),
            Parameter('rate', value=1.0),
            Parameter('loop', value=True),
        ],
    )
    spinner = Spinner(ros_context, [bridge, safety, replay])
    received: dict[str, list] = {topic: [] for topic in WANTED}
    try:
        # connect once the channels exist: foxglove-sdk 0.30 can answer a subscription to a
        # channel it advertised to a connected client a moment before with "unknown channel"
        # (seen in one of three runs on two busy cores); those advertised at connection are known
        wait_for(lambda: set(WANTED) <= set(bridge.channels), TIMEOUT, 'the bridged channels')
        with connect(f'ws://127.0.0.1:{bridge.port}', subprotocols=[PROTOCOL]) as ws:
            channels = advertised(ws, WANTED)
            for topic in WANTED:
                assert channels[topic]['encoding'] == 'cdr'
                assert channels[topic]['schemaEncoding'] == 'ros2msg'
            by_subscription = {k: channels[topic] for k, topic in enumerate(WANTED)}
            subscriptions = [{'id': k, 'channelId': c['id']} for k, c in by_subscription.items()]
            ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subscriptions}))
            deadline = time.monotonic() + TIMEOUT
            while min(len(v) for v in received.values()) < 20:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    pytest.fail(
                        f'messages within {TIMEOUT} s: { {k: len(v) for k, v in received.items()} }'
                    )
                frame = ws.recv(timeout=remaining)
                if isinstance(frame, str) or frame[0] != MESSAGE_DATA:
                    continue
                subscription, log_time = struct.unpack_from('<IQ', frame, 1)
                channel = by_subscription[subscription]
                message = deserialize(bytes(frame[13:]), channel['schemaName'])
                received[channel['topic']].append((log_time, message))
    finally:
        spinner.stop()
        replay.destroy_node()
        safety.destroy_node()
        bridge.destroy_node()
    stream = replay.stream
    for log_time, accel in received['/ride/seat_accel']:
        stamp = accel.header.stamp.sec + accel.header.stamp.nanosec * 1e-9
        assert log_time == accel.header.stamp.sec * 10**9 + accel.header.stamp.nanosec
        index = round(stamp / 0.01)
        linear = accel.accel.linear
        np.testing.assert_array_equal([linear.x, linear.y, linear.z], stream.force[index])
        assert accel.header.frame_id == 'passenger'
    for _, verdict in received['/ride/safety']:
        assert verdict.level in {0, 1, 2}
        assert len(verdict.side_margin) == 6
    names = [tuple(m.name) for _, m in received['/ride/joint_states']]
    assert set(names) == {('theta1', 'theta2', 's', 'theta4', 'theta5', 'theta6')}


def test_bridge_port_in_use_is_a_clear_error(ros_context) -> None:
    first = FoxgloveBridge(context=ros_context, parameter_overrides=[Parameter('port', value=0)])
    try:
        with pytest.raises(KinestreamError, match='cannot serve'):
            FoxgloveBridge(
                context=ros_context, parameter_overrides=[Parameter('port', value=first.port)]
            )
    finally:
        first.destroy_node()
