"""Ride safety monitor node: seat accelerations in, the envelope's verdict and diagnostics out.

Subscribes ``ride/seat_accel`` (geometry_msgs/AccelStamped: the specific force
on the passenger axes, m/s^2) and judges every sample with
:class:`kinestream.core.ride.monitor.SafetyMonitor`. Publishes:

- ``ride/safety`` (kinestream_msgs/RideSafety): after every sample, and when
  the watchdog finds the stream stale;
- ``/diagnostics`` (diagnostic_msgs/DiagnosticArray): the status (OK, WARN
  near the envelope or after a violation, ERROR beyond it, on an unknown
  sample or a stale stream), on every change of level and every
  ``diagnostics_period`` s, with the margins, the time beyond the envelope
  (each side's, and on some side, a sample counted once), counts and the
  per-sample processing time's 99th percentile.

The watchdog runs on the node's clock: when no sample has come for
``stale_periods`` sample periods of wall time, the status turns ERROR (also
before the first sample). A stream that is not in real time needs a limit
above its healthy silences: a replay at rate 0 pauses for its subscribers'
acknowledgements (``launch_scripts/ride.py`` sets the limit from the rate).
Processing time is measured from the callback's start to the publication of
the verdict.

Parameters: ``envelope`` (``eager2016``: Eager, Pendrill and Reistad 2016;
``source``: the WINX source's 1.5 s limits), ``period`` (the stream's sample
period, s, 0.01 by default), ``warn_margin`` (g, 0.5), ``stale_periods``
(3), ``diagnostics_period`` (s, 0.5), ``wait_for_subscribers`` and
``wait_timeout`` (hold the verdicts until that many subscribers:
:mod:`kinestream.nodes.gate`).
"""

from __future__ import annotations

import sys
import time
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import AccelStamped
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from kinestream.core.errors import KinestreamError
from kinestream.core.ride.envelope import EAGER_2016
from kinestream.core.ride.fitness import SOURCE_ENVELOPE
from kinestream.core.ride.monitor import SIDES, Level, SafetyMonitor, Status
from kinestream.core.ride.parameters import STANDARD_GRAVITY
from kinestream.nodes.gate import SubscriberGate
from kinestream.nodes.joint_messages import header, stamp_seconds
from kinestream.nodes.spin import run_node
from kinestream_msgs.msg import RideSafety

ENVELOPES = {'eager2016': EAGER_2016, 'source': SOURCE_ENVELOPE}
INPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
OUTPUT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE
)
LATENCIES = 10_000  # processing times kept for the percentile
DIAGNOSTIC_NAME = 'kinestream/ride_safety'
HARDWARE = 'WINX seat accelerometer'


class RideSafetyNode(Node):
    """Judges the seat-acceleration stream; see the module docstring for its interface."""

    def __init__(self, **kwargs: Any) -> None:  # noqa: ANN401 - rclpy Node options
        super().__init__('ride_safety', **kwargs)
        name = str(self.declare_parameter('envelope', 'eager2016').value)
        if name not in ENVELOPES:
            msg = f'parameter envelope: {name!r}; one of {", ".join(ENVELOPES)}'
            raise KinestreamError(msg)
        self.envelope = ENVELOPES[name]
        self.period = float(self.declare_parameter('period', 0.01).value)
        self.monitor = SafetyMonitor(
            self.envelope,
            period=self.period,
            warn_margin=float(self.declare_parameter('warn_margin', 0.5).value),
            stale_periods=float(self.declare_parameter('stale_periods', 3.0).value),
        )
        diagnostics_period = float(self.declare_parameter('diagnostics_period', 0.5).value)
        if not diagnostics_period > 0:
            msg = f'parameter diagnostics_period: {diagnostics_period} s must be positive'
            raise KinestreamError(msg)
        self._latencies = np.zeros(LATENCIES)
        self._processed = 0
        self._received_at: float | None = None  # monotonic time of the last sample
        self._level: Level | None = None
        self._safety = self.create_publisher(RideSafety, 'ride/safety', OUTPUT_QOS)
        self._diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', OUTPUT_QOS)
        # verdicts wait for their subscribers (a recorder) as the other derived topics do
        self._gate = SubscriberGate(
            self,
            [self._safety],
            wanted=int(self.declare_parameter('wait_for_subscribers', 0).value),
            timeout=float(self.declare_parameter('wait_timeout', 30.0).value),
        )
        self.create_subscription(AccelStamped, 'ride/seat_accel', self._on_sample, INPUT_QOS)
        self.create_timer(max(self.period, 0.001), self._watchdog)
        self.create_timer(diagnostics_period, self._publish_diagnostics)
        self.get_logger().info(
            f'judging ride/seat_accel every {self.period:g} s against {self.envelope.name}'
        )

    def _on_sample(self, message: AccelStamped) -> None:
        started = time.perf_counter()
        self._received_at = time.monotonic()
        linear = message.accel.linear
        force = np.array([linear.x, linear.y, linear.z]) / STANDARD_GRAVITY
        status = self.monitor.update(stamp_seconds(message.header), force)
        safety = self._message(status, force)
        safety.processing_time = time.perf_counter() - started
        self._gate.publish(self._safety, safety)
        self._latencies[self._processed % LATENCIES] = safety.processing_time
        self._processed += 1
        if status.level is not self._level:
            self._publish_diagnostics()

    def _watchdog(self) -> None:
        stamp = self.monitor.status.stamp
        if self._received_at is None or not np.isfinite(stamp):
            now = np.inf  # nothing yet: stale from the start
        else:
            now = stamp + (time.monotonic() - self._received_at)  # wall time, on the ride's clock
        was_stale = self.monitor.status.stale
        status = self.monitor.check(now)
        if status.stale and not was_stale:
            self._gate.publish(self._safety, self._message(status, np.full(3, np.nan)))
            self._publish_diagnostics()

    def _message(self, status: Status, force: np.ndarray) -> RideSafety:
        worst = int(np.nanargmin(np.where(np.isnan(status.margin), np.inf, status.margin)))
        allowed = status.level_g + status.margin  # each side's allowed level, positive g
        return RideSafety(
            header=header(0.0 if np.isnan(status.stamp) else status.stamp, 'passenger'),
            level=int(status.level),
            message=status.message,
            envelope=self.envelope.name,
            acceleration=force.tolist(),
            margin=status.axis_margin().tolist(),
            side_margin=status.margin.tolist(),
            exposure_level=status.level_g.tolist(),
            exposure_duration=status.exposure.tolist(),
            side_violated=status.violated.tolist(),
            envelope_upper=allowed[:3].tolist(),
            envelope_lower=(-allowed[3:]).tolist(),
            violation=bool(status.violated.any()),
            worst_margin=float(status.margin[worst]),
            worst_side=SIDES[worst],
            worst_exposure_level=float(status.level_g[worst]),
            worst_exposure_duration=float(status.exposure[worst]),
            violated_time=status.violated_seconds.tolist(),
            beyond_time=status.beyond_seconds,
            samples=status.samples,
            unknown_samples=status.unknown,
            rejected_samples=status.rejected,
            stale=status.stale,
        )

    def processing_percentile(self, q: float = 99.0) -> float:
        """The per-sample processing time's ``q``-th percentile over the last samples, s."""
        count = min(self._processed, LATENCIES)
        return float(np.percentile(self._latencies[:count], q)) if count else float('nan')

    def _publish_diagnostics(self) -> None:
        status = self.monitor.status
        self._level = status.level
        margin = status.axis_margin()
        values = {
            'envelope': self.envelope.name,
            **{f'margin {axis} (g)': f'{m:.3f}' for axis, m in zip('xyz', margin, strict=True)},
            **{
                f'violated {side} (s)': f'{s:.3f}'
                for side, s in zip(SIDES, status.violated_seconds, strict=True)
            },
            'beyond the envelope (s)': f'{status.beyond_seconds:.3f}',
            'samples': str(status.samples),
            'unknown samples': str(status.unknown),
            'rejected samples': str(status.rejected),
            'stale': str(status.stale).lower(),
            'processing p99 (ms)': f'{self.processing_percentile() * 1e3:.3f}',
        }
        diagnostic = DiagnosticStatus(
            level=bytes([int(status.level)]),
            name=DIAGNOSTIC_NAME,
            message=status.message,
            hardware_id=HARDWARE,
            values=[KeyValue(key=k, value=v) for k, v in values.items()],
        )
        stamp = 0.0 if np.isnan(status.stamp) else status.stamp
        self._diagnostics.publish(DiagnosticArray(header=header(stamp, ''), status=[diagnostic]))

    def verdict(self) -> str:
        """The run's verdict and processing time, one line."""
        status = self.monitor.status
        return (
            f'{status.samples} samples, {status.unknown} unknown, {status.rejected} rejected; '
            f'beyond the envelope {status.beyond_seconds:.2f} s (on some side); '
            f'processing p99 {self.processing_percentile() * 1e3:.3f} ms'
        )


def _finish(node: RideSafetyNode) -> int:
    """Say the run's verdict (on stderr: the ROS context may be gone by now)."""
    print(f'ride_safety: {node.verdict()}', file=sys.stderr)
    return 0


def main(args: list[str] | None = None) -> int:
    """Run the safety monitor until shut down; 1 on a bad parameter."""
    return run_node(RideSafetyNode, 'ride_safety', args, finish=_finish)


if __name__ == '__main__':
    sys.exit(main())
