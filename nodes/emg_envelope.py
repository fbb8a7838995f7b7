"""EMG envelope node: the capture's EMG channels as live linear envelopes.

Subscribes ``mocap/analogs`` (kinestream_msgs/AnalogFrame) and publishes
``emg/envelopes`` (the same message type, one per analog frame, every
sub-sample): for each EMG channel the causal band-pass, rectification and
low-pass of :class:`kinestream.core.muscles.emg.LiveEnvelope`, normalised by its peak
so far (unit ``1``), to watch beside the predicted activations. The offline
report computes the zero-phase envelopes instead.

Parameters: ``channels`` (analog labels; empty: every label that names an
EMG muscle and side, ``Voltage.GM_Droit``), ``wait_for_subscribers`` and
``wait_timeout`` (:mod:`kinestream.nodes.gate`).
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np
from rclpy.node import Node
from rclpy.parameter import Parameter

from kinestream.core.errors import KinestreamError
from kinestream.core.graph import ANALOGS, EMG_ENVELOPE, ENVELOPES, INPUT
from kinestream.core.muscles.emg import LiveEnvelope, emg_channels
from kinestream.nodes.gate import SubscriberGate
from kinestream.nodes.joint_messages import floats
from kinestream.nodes.qos_profiles import qos_profile
from kinestream.nodes.spin import NodeRun, run_nodes
from kinestream_msgs.msg import AnalogFrame


class EmgEnvelopeNode(Node):
    """Publishes the EMG envelopes; see the module docstring."""

    def __init__(self, **kwargs: Any) -> None:  # noqa: ANN401 - rclpy Node options
        super().__init__(EMG_ENVELOPE.name, **kwargs)
        self._wanted: list[str] = (
            self.declare_parameter('channels', Parameter.Type.STRING_ARRAY).value or []
        )
        self._columns: list[int] | None = None
        self._labels: list[str] = []
        self._envelope: LiveEnvelope | None = None
        self._publisher = self.create_publisher(
            AnalogFrame, ENVELOPES.relative, qos_profile(ENVELOPES.qos)
        )
        self._gate = SubscriberGate(
            self,
            [self._publisher],
            wanted=int(self.declare_parameter('wait_for_subscribers', 0).value),
            timeout=float(self.declare_parameter('wait_timeout', 30.0).value),
        )
        self.create_subscription(
            AnalogFrame, ANALOGS.relative, self._on_analogs, qos_profile(INPUT)
        )

    def _start(self, message: AnalogFrame) -> None:
        labels = list(message.labels)
        if self._wanted:
            missing = [w for w in self._wanted if w not in labels]
            if missing:
                msg = f'parameter channels: no analog channel {", ".join(missing)}'
                raise KinestreamError(msg)
            self._columns = [labels.index(w) for w in self._wanted]
        else:
            self._columns = emg_channels(labels)
        self._labels = [labels[c] for c in self._columns]
        self._envelope = LiveEnvelope(message.sample_rate, len(self._columns))
        self.get_logger().info(f'EMG envelopes of {len(self._columns)} channels')

    def _on_analogs(self, message: AnalogFrame) -> None:
        if self._envelope is None:
            try:
                self._start(message)
            except KinestreamError as err:
                self.get_logger().error(str(err), throttle_duration_sec=5.0)
                return
        if self._columns is None or self._envelope is None or not self._columns:
            return
        values = np.asarray(message.values).reshape(message.samples, len(message.labels))
        envelopes = self._envelope.update(values[:, self._columns])
        self._gate.publish(
            self._publisher,
            AnalogFrame(
                header=message.header,
                frame_index=message.frame_index,
                sample_rate=message.sample_rate,
                samples=message.samples,
                labels=self._labels,
                units=['1'] * len(self._labels),
                values=floats(envelopes.ravel()),
            ),
        )


RUN = NodeRun(EmgEnvelopeNode, EMG_ENVELOPE.name)


def main(args: list[str] | None = None) -> int:
    """Run the EMG envelope node until shut down."""
    return run_nodes([RUN], args)


if __name__ == '__main__':
    sys.exit(main())
