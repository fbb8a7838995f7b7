"""The EMG envelope node on a real capture: its envelopes are the core's, frame by frame."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from conftest import Spinner, wait_for
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from kinestream.core.capture.c3d import read_c3d
from kinestream.core.muscles.emg import LiveEnvelope, emg_channels
from kinestream.nodes.emg_envelope import EmgEnvelopeNode
from kinestream.nodes.replay import CaptureReplay
from kinestream_msgs.msg import AnalogFrame

if TYPE_CHECKING:
    from pathlib import Path

QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


def test_emg_envelope_node_equals_core(ros_context, data: Path) -> None:
    c3d = data / 'custom' / 'ChgtDirection04.c3d'
    capture = read_c3d(c3d)
    node = EmgEnvelopeNode(context=ros_context, parameter_overrides=[])
    listener = Node('envelope_listener', context=ros_context)
    received: list[AnalogFrame] = []
    listener.create_subscription(AnalogFrame, 'emg/envelopes', received.append, QOS)
    spinner = Spinner(ros_context, [node, listener])
    replay = CaptureReplay(
        context=ros_context,
        parameter_overrides=[
            Parameter('file', value=str(c3d)),
            Parameter('rate', value=0.0),
            Parameter('wait_for_subscribers', value=1),
            Parameter('wait_topics', value=['/mocap/analogs']),
        ],
    )
    spinner.add(replay)
    frames = len(capture.frame_times)
    try:
        wait_for(lambda: len(received) >= frames, 60, 'an envelope frame per capture frame')
    finally:
        spinner.stop()
        replay.destroy_node()
        node.destroy_node()
        listener.destroy_node()
    analogs = capture.analogs
    columns = emg_channels(analogs.labels)
    assert len(columns) == 16
    expected = LiveEnvelope(analogs.sampling.rate, len(columns)).update(analogs.values[:, columns])
    got = np.concatenate([np.asarray(m.values).reshape(m.samples, len(m.labels)) for m in received])
    assert list(received[0].labels) == [analogs.labels[c] for c in columns]
    np.testing.assert_allclose(got, expected, atol=1e-12)


def test_live_envelope_blocks_and_nan() -> None:
    rng = np.random.default_rng(0)
    signal = rng.normal(0.0, 1.0, (3000, 2)) * np.sin(np.linspace(0, 6, 3000))[:, None]
    whole = LiveEnvelope(1000.0, 2).update(signal)
    live = LiveEnvelope(1000.0, 2)
    parts = np.concatenate([live.update(signal[k : k + 7]) for k in range(0, 3000, 7)])
    np.testing.assert_allclose(parts, whole, atol=1e-12)
    assert whole.max() == 1.0
    broken = signal.copy()
    broken[1000, 0] = np.nan
    out = LiveEnvelope(1000.0, 2).update(broken)
    assert np.isnan(out[1000, 0])
    assert np.isfinite(out[1001:, 0]).all()  # the filters restart: it does not poison the rest
    np.testing.assert_allclose(out[:, 1], whole[:, 1], atol=1e-12)  # the other channel untouched
