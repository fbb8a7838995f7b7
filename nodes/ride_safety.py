"""Ride safety monitor node: seat accelerations in, the envelope's verdict and diagnostics out.

Subscribes ``ride/seat_accel`` (geometry_msgs/AccelStamped: the specific force
on the passenger axes, m/s^2) and judges every sample with
:class:`kinestream.core.ride.monitor.SafetyMonitor`. Publishes:

- ``ride/safety`` (kinestream_msgs/RideSafety): after every sample, when
  the watchdog finds the stream stale, after a reset, and when the node stops
  before its source finished;
- ``/diagnostics`` (diagnostic_msgs/DiagnosticArray): the status (OK, WARN
  near the envelope, after a violation or after refusing another publisher's
  samples, ERROR beyond it, on an unknown or refused sample or a stale
  stream), on every change of level or run and every ``diagnostics_period``
  s, with the margins, the time beyond the envelope (each side's, and on some
  side, a sample counted once), the source, counts and the per-sample
  processing time's 99th percentile.

**One source.** Samples are taken from one publisher of ``ride/seat_accel``:
the first to send of the node named ``source`` (``ride_replay``; empty: of
any node). Another publisher's samples are refused (ERROR, counted in
``rejected_samples`` and as foreign on /diagnostics); a publisher named
``source`` takes over only once the current one has left the graph. A
publisher is known by its GID (each message's info) and named by the graph,
which may learn of a new one after its first messages: those (and the ones
after them, in order) wait for its name up to :data:`NAME_WAIT` s; then it
is a stranger, refused unless the graph names it later.

**Runs.** The monitor's state changes only by its own rules: a stamp going
back is a rejected sample, never a new run. A new run starts on ``~/reset``
(std_srvs/Trigger) or when the source announces it on ``status_topic``
(kinestream_msgs/ReplayStatus of the source's node, ``ride/replay_status``):
a loop (``loops_completed`` up), a seek back (``next_frame`` back) or a new
replay (another status publisher). The replay publishes its status about
once a second, so samples of the new run may come first: they are refused
and judged meanwhile as the next run's, which the announcement adopts if it
comes within ``restart_grace`` s (2).

The watchdog runs on wall time: when no sample of the source has come for
``stale_after`` s (0.25, well above a 1 kHz stream's jitter), the status
turns ERROR (also before the first sample). A stream that is not in real
time needs a limit above its healthy silences: a replay at rate 0 pauses for
its subscribers' acknowledgements (``launch_scripts/ride.py`` sets the limit
from the rate). Stopped (SIGINT, SIGTERM) while its source has not finished,
the node publishes a last stale ERROR verdict and waits up to
:data:`STOP_ACK_TIMEOUT` s for its subscribers to have it, so that a
recording of a graph torn down after a crash ends with it. Processing time
is measured from the callback's start to the publication of the verdict.

Parameters: ``envelope`` (``eager2016``: Eager, Pendrill and Reistad 2016;
``source``: the WINX source's 1.5 s limits), ``period`` (the stream's sample
period, s, 0.01 by default), ``warn_margin`` (g, 0.5), ``stale_after`` (s,
0.25), ``source`` (``ride_replay``), ``status_topic``
(``ride/replay_status``), ``restart_grace`` (s, 2), ``diagnostics_period``
(s, 0.5), ``wait_for_subscribers``, ``wait_nodes`` and ``wait_timeout``
(hold the verdicts until their subscribers came: :mod:`kinestream.nodes.gate`).
"""

from __future__ import annotations

import inspect
import sys
import time
from collections import deque
from typing import TYPE_CHECKING, Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import AccelStamped
from rclpy.duration import Duration
from rclpy.node import Node
from std_srvs.srv import Trigger

from kinestream.core.capture.timeline import stamp_seconds
from kinestream.core.errors import KinestreamError
from kinestream.core.graph import (
    DIAGNOSTICS,
    INPUT,
    RIDE_REPLAY,
    RIDE_SAFETY,
    RIDE_STATUS,
    SAFETY,
    SEAT_ACCEL,
    STATUS,
)
from kinestream.core.ride.envelope import EAGER_2016
from kinestream.core.ride.fitness import SOURCE_ENVELOPE
from kinestream.core.ride.monitor import SIDES, STALE_AFTER, Level, SafetyMonitor, Status
from kinestream.core.ride.parameters import STANDARD_GRAVITY
from kinestream.nodes.gate import SubscriberGate
from kinestream.nodes.joint_messages import header
from kinestream.nodes.qos_profiles import qos_profile
from kinestream.nodes.spin import NodeRun, run_nodes
from kinestream_msgs.msg import ReplayStatus, RideSafety

if TYPE_CHECKING:
    from collections.abc import Callable

    import numpy.typing as npt
    from rclpy.subscription import MessageInfo

    FloatArray = npt.NDArray[np.float64]

ENVELOPES = {'eager2016': EAGER_2016, 'source': SOURCE_ENVELOPE}
LATENCIES = 10_000  # processing times kept for the percentile
DIAGNOSTIC_NAME = 'kinestream/ride_safety'
HARDWARE = 'WINX seat accelerometer'
NAME_WAIT = 5.0  # s: how long a new publisher may take to be named in the graph (heartbeats: 3 s)
UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'  # the graph's name for a node it has not heard of yet
WATCHDOG_PERIOD = 0.1  # s: the watchdog's longest period (else a tenth of stale_after)
STOP_ACK_TIMEOUT = 3.0  # s: a DDS heartbeat period, when acknowledgements come
NO_FORCE = np.full(3, np.nan)


def with_message_info(callback: Callable[[Any, MessageInfo], None]) -> Callable[..., None]:
    """A subscription callback that gets each message's info (its publisher among it).

    rclpy hands the message info to a callback that takes two arguments;
    rclpy 9's EventsExecutor hands it both as one (message, info) tuple,
    the other executors as two arguments. This takes either.
    """

    def receive(*taken: Any) -> None:  # noqa: ANN401 - a message of any type
        message, info = taken if len(taken) == 2 else taken[0]  # noqa: PLR2004 - two arguments
        callback(message, info)

    two = [
        inspect.Parameter(name, inspect.Parameter.POSITIONAL_ONLY) for name in ('message', 'info')
    ]
    receive.__signature__ = inspect.Signature(two)  # type: ignore[attr-defined]
    return receive


def publisher_gid(info: MessageInfo) -> bytes | None:
    """The GID of the publisher of a message, None when the middleware does not say."""
    gid = info.get('publisher_gid')
    return bytes(gid['data']) if gid else None


class RideSafetyNode(Node):
    """Judges the seat-acceleration stream; see the module docstring for its interface."""

    def __init__(self, **kwargs: Any) -> None:  # noqa: ANN401 - rclpy Node options
        super().__init__(RIDE_SAFETY.name, **kwargs)
        name = str(self.declare_parameter('envelope', 'eager2016').value)
        if name not in ENVELOPES:
            msg = f'parameter envelope: {name!r}; one of {", ".join(ENVELOPES)}'
            raise KinestreamError(msg)
        self.envelope = ENVELOPES[name]
        self.period = float(self.declare_parameter('period', 0.01).value)
        stale_after = float(self.declare_parameter('stale_after', STALE_AFTER).value)
        self.monitor = SafetyMonitor(
            self.envelope,
            period=self.period,
            warn_margin=float(self.declare_parameter('warn_margin', 0.5).value),
            stale_after=stale_after,
        )
        diagnostics_period = float(self.declare_parameter('diagnostics_period', 0.5).value)
        self._grace = float(self.declare_parameter('restart_grace', 2.0).value)
        for parameter, value in (
            ('diagnostics_period', diagnostics_period),
            ('restart_grace', self._grace),
        ):
            if not value > 0:
                msg = f'parameter {parameter}: {value} s must be positive'
                raise KinestreamError(msg)
        self._source = str(self.declare_parameter('source', RIDE_REPLAY.name).value)
        self._topic = self.resolve_topic_name(SEAT_ACCEL.relative)
        status_topic = str(self.declare_parameter('status_topic', RIDE_STATUS.relative).value)
        self._status_topic = self.resolve_topic_name(status_topic)
        self._source_gid: bytes | None = None  # the publisher samples are taken from
        self._source_name = ''
        self._names: dict[bytes, str] = {}  # publisher GID: its node's name
        self._strangers: set[bytes] = set()  # publishers the graph did not name in time
        self._replay: tuple[bytes | None, int, int] | None = None  # GID, loops, next frame
        self._finished = False  # the source said it finished
        # messages received, their publisher's GID and the time they came (perf_counter)
        self._held: deque[tuple[AccelStamped | ReplayStatus, bytes | None, float]] = deque()
        self._restart_since: float | None = None  # monotonic time a restart became pending
        self._latencies = np.zeros(LATENCIES)
        self._processed = 0
        self._received_at: float | None = None  # monotonic time of the source's last sample
        self._level: Level | None = None  # the status on /diagnostics: level, run, refusals
        self._run = self.monitor.runs
        self._foreign = 0
        self._safety = self.create_publisher(RideSafety, SAFETY.relative, qos_profile(SAFETY.qos))
        self._diagnostics = self.create_publisher(
            DiagnosticArray, DIAGNOSTICS.relative, qos_profile(DIAGNOSTICS.qos)
        )
        # verdicts and diagnostics wait for their subscribers (a recorder) as the other
        # derived topics do
        self._gate = SubscriberGate(
            self,
            [self._safety],
            wanted=int(self.declare_parameter('wait_for_subscribers', 0).value),
            timeout=float(self.declare_parameter('wait_timeout', 30.0).value),
            side=[self._diagnostics],
        )
        self.create_subscription(
            AccelStamped, self._topic, with_message_info(self._receive), qos_profile(INPUT)
        )
        self.create_subscription(
            ReplayStatus, self._status_topic, with_message_info(self._receive), qos_profile(STATUS)
        )
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_timer(min(WATCHDOG_PERIOD, stale_after / 10), self._watchdog)
        self.create_timer(diagnostics_period, self._publish_diagnostics)
        self.get_logger().info(
            f'judging {self._topic} from {self._source or "its first publisher"} every '
            f'{self.period:g} s against {self.envelope.name}'
        )

    def _receive(self, message: AccelStamped | ReplayStatus, info: MessageInfo) -> None:
        self._held.append((message, publisher_gid(info), time.perf_counter()))
        self._release()

    def _release(self) -> None:
        """Handle the messages received, as far as the graph names their publishers.

        A publisher whose first messages come before the graph names its node
        has them (and its later ones, to keep their order) wait for up to
        :data:`NAME_WAIT` s; unnamed after that, it is a stranger, whose
        messages are handled at once from then on (refused, unless named).
        Other publishers' messages do not wait for it.
        """
        waiting: set[bytes | None] = set()
        kept: deque[tuple[AccelStamped | ReplayStatus, bytes | None, float]] = deque()
        while self._held:
            entry = self._held.popleft()
            message, gid, received = entry
            if gid in waiting:
                kept.append(entry)
                continue
            name = None
            if isinstance(message, ReplayStatus) or gid != self._source_gid:
                topic = self._status_topic if isinstance(message, ReplayStatus) else self._topic
                name = self._name(topic, gid)
                if name is None and gid is not None and gid not in self._strangers:
                    if time.perf_counter() - received < NAME_WAIT:
                        waiting.add(gid)
                        kept.append(entry)
                        continue
                    self._strangers.add(gid)
            if isinstance(message, ReplayStatus):
                self._on_status(message, gid, name)
            else:
                self._on_sample(message, gid, name, received)
        self._held = kept

    def _on_sample(
        self, message: AccelStamped, gid: bytes | None, name: str | None, received: float
    ) -> None:
        linear = message.accel.linear
        force = np.array([linear.x, linear.y, linear.z]) / STANDARD_GRAVITY
        if gid != self._source_gid and not self._admit(gid, name):
            status = self.monitor.refuse(
                f'sample of {self._publisher(gid)} refused: {self._topic} is taken from '
                f'{self._publisher(self._source_gid) if self._source_gid else self._source} only'
            )
        else:
            self._received_at = time.monotonic()
            pending = self.monitor.restart_pending
            status = self.monitor.update(stamp_seconds(message.header), force)
            if self.monitor.restart_pending and not pending:
                self._restart_since = self._received_at
        safety = self._message(status, force)
        safety.processing_time = time.perf_counter() - received
        self._gate.publish(self._safety, safety)
        self._latencies[self._processed % LATENCIES] = safety.processing_time
        self._processed += 1
        if (
            status.level is not self._level
            or status.run != self._run
            or (status.foreign and not self._foreign)  # the first refusal is news at once
        ):
            self._publish_diagnostics()

    def _admit(self, gid: bytes | None, name: str | None) -> bool:
        """Whether samples of publisher ``gid`` (of node ``name``) are the stream's.

        If so, it becomes the source.
        """
        if gid is None:  # a middleware that does not say who published: nothing to check
            return True
        if name is None or name != (self._source or name):
            return False
        if self._source_gid is not None and any(
            bytes(p.endpoint_gid) == self._source_gid
            for p in self.get_publishers_info_by_topic(self._topic)
        ):
            return False  # the source is still there: a second publisher of its name
        self._source_gid, self._source_name = gid, name
        self.get_logger().info(f'{self._topic}: taking the samples of {self._publisher(gid)}')
        return True

    def _name(self, topic: str, gid: bytes | None) -> str | None:
        """The name of the node of publisher ``gid`` of ``topic``; None while the graph has none."""
        if gid is None:
            return None
        if gid not in self._names:
            for endpoint in self.get_publishers_info_by_topic(topic):
                if endpoint.node_name != UNKNOWN_NODE:  # its node's name not in the graph yet
                    self._names.setdefault(bytes(endpoint.endpoint_gid), endpoint.node_name)
        return self._names.get(gid)

    def _publisher(self, gid: bytes | None) -> str:
        """A publisher, for people: its node's name and GID."""
        if gid is None:
            return 'a publisher'
        return f'{self._names.get(gid, "an unknown node")} (publisher {gid.hex()})'

    def _on_status(self, status: ReplayStatus, gid: bytes | None, name: str | None) -> None:
        if name is None or name != (self._source or self._source_name):
            return  # not the source's node: nothing it says is about this stream
        previous, self._replay = self._replay, (gid, status.loops_completed, status.next_frame)
        self._finished = status.state == ReplayStatus.FINISHED
        if previous is None:
            return
        if gid != previous[0]:
            self._announce(f'{name} started again')
        elif status.loops_completed > previous[1]:
            self._announce(f'{name} looped')
        elif status.next_frame < previous[2]:
            self._announce(f'{name} went back to frame {status.next_frame}')

    def _announce(self, reason: str) -> None:
        """The source starts again: a new run (now, or with its next sample that goes back)."""
        status = self.monitor.announce_restart()
        if self.monitor.restart_pending:
            self._restart_since = time.monotonic()
            self.get_logger().info(f'{reason}: its next sample going back starts a new run')
            return
        self._restart_since = None
        self.get_logger().info(f'{reason}: run {status.run} from {status.samples} sample(s)')
        self._publish_diagnostics()

    def _on_reset(self, _: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        status = self.monitor.reset()
        self._restart_since = None
        self.get_logger().warning(f'reset by ~/reset: run {status.run} starts with the next sample')
        self._gate.publish(self._safety, self._message(status, NO_FORCE))
        self._publish_diagnostics()
        response.success = True
        response.message = f'run {status.run}: starts with the next sample'
        return response

    def _watchdog(self) -> None:
        self._release()
        now = time.monotonic()
        if self._restart_since is not None and now - self._restart_since > self._grace:
            self._restart_since = None
            if self.monitor.restart_pending:
                self.monitor.cancel_restart()
                self.get_logger().warning(
                    f'{self._topic}: no restart announced within {self._grace:g} s: '
                    'the samples that went back stay rejected'
                )
        stamp = self.monitor.status.stamp
        if self._received_at is None or not np.isfinite(stamp):
            stream_now = np.inf  # nothing yet: stale from the start
        else:
            stream_now = stamp + (now - self._received_at)  # wall time, on the ride's clock
        was_stale = self.monitor.status.stale
        status = self.monitor.check(stream_now)
        if status.stale and not was_stale:
            self._gate.publish(self._safety, self._message(status, NO_FORCE))
            self._publish_diagnostics()

    def stop(self) -> None:
        """The node stops: unless its source finished, a last word, and time for it to arrive."""
        if self._finished:
            return
        self._gate.publish(self._safety, self._message(self.monitor.stop(), NO_FORCE))
        self._publish_diagnostics()
        timeout = Duration(seconds=STOP_ACK_TIMEOUT)
        for publisher in (self._safety, self._diagnostics):
            publisher.wait_for_all_acked(timeout)

    def _message(self, status: Status, force: FloatArray) -> RideSafety:
        margin = status.margin
        worst = int(np.argmin(np.where(np.isnan(margin), np.inf, margin)))
        allowed = status.level_g + margin  # each side's allowed level, positive g
        return RideSafety(
            header=header(0.0 if np.isnan(status.stamp) else status.stamp, 'passenger'),
            level=int(status.level),
            message=status.message,
            envelope=self.envelope.name,
            acceleration=force,
            margin=status.axis_margin(),
            side_margin=margin,
            exposure_level=status.level_g,
            exposure_duration=status.exposure,
            side_violated=status.violated.tolist(),
            envelope_upper=allowed[:3],
            envelope_lower=-allowed[3:],
            violation=bool(status.violated.any()),
            worst_margin=float(margin[worst]),
            worst_side=SIDES[worst],
            worst_exposure_level=float(status.level_g[worst]),
            worst_exposure_duration=float(status.exposure[worst]),
            violated_time=status.violated_seconds,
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
        self._level, self._run, self._foreign = status.level, status.run, status.foreign
        margin = status.axis_margin()
        values = {
            'envelope': self.envelope.name,
            'source': self._publisher(self._source_gid) if self._source_gid else 'none yet',
            'run': str(status.run),
            **{f'margin {axis} (g)': f'{m:.3f}' for axis, m in zip('xyz', margin, strict=True)},
            **{
                f'violated {side} (s)': f'{s:.3f}'
                for side, s in zip(SIDES, status.violated_seconds, strict=True)
            },
            'beyond the envelope (s)': f'{status.beyond_seconds:.3f}',
            'samples': str(status.samples),
            'unknown samples': str(status.unknown),
            'rejected samples': str(status.rejected),
            'samples of other publishers refused': str(status.foreign),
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
        self._gate.publish(
            self._diagnostics, DiagnosticArray(header=header(stamp, ''), status=[diagnostic])
        )

    def verdict(self) -> str:
        """The run's verdict and processing time, one line."""
        status = self.monitor.status
        return (
            f'run {status.run}: {status.samples} samples, {status.unknown} unknown, '
            f'{status.rejected} rejected ({status.foreign} of other publishers); '
            f'beyond the envelope {status.beyond_seconds:.2f} s (on some side); '
            f'processing p99 {self.processing_percentile() * 1e3:.3f} ms'
        )


def _finish(node: RideSafetyNode) -> int:
    """Say the run's verdict (on stderr: the ROS context may be gone by now)."""
    print(f'ride_safety: {node.verdict()}', file=sys.stderr)
    return 0


RUN = NodeRun(RideSafetyNode, RIDE_SAFETY.name, finish=_finish, stopping=RideSafetyNode.stop)


def main(args: list[str] | None = None) -> int:
    """Run the safety monitor until shut down; 1 on a bad parameter."""
    return run_nodes([RUN], args)


if __name__ == '__main__':
    sys.exit(main())
