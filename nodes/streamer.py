"""Paced publishing of a recorded timeline, shared by the capture replay and the bag player.

A :class:`Streamer` owns a thread that publishes the steps of a timeline (the
point frames of a capture, the messages of a bag) when they are due at the
chosen rate, and the services and status topic that control it:

- ``~/pause`` and ``~/resume`` (std_srvs/Trigger);
- ``~/seek`` (kinestream_msgs/Seek): the next step to publish;
- the status topic (kinestream_msgs/ReplayStatus, :data:`kinestream.core.graph.STATUS`:
  reliable, transient local, depth 1): on every change of state and once a second.

Data publishers (:func:`kinestream.core.graph.stream_qos`) are reliable; at
rate 0 they keep every message until all subscribers have acknowledged it
(KEEP_ALL), and the streamer never runs more than ``WINDOW * MAX_WINDOWS``
messages of a topic ahead of the slowest subscriber, so that it goes as fast
as its subscribers take the messages, without loss. At other rates they keep
the last 100 (a subscriber that falls behind real time misses messages rather
than delaying the replay).
"""

from __future__ import annotations

import math
import threading
import time
from array import array
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from builtin_interfaces.msg import Time
from rclpy._rclpy_pybind11 import RCLError
from rclpy.duration import Duration
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String
from std_srvs.srv import Trigger

from kinestream.core.capture.timeline import Schedule, sec_nanosec
from kinestream.core.graph import READY, STATUS
from kinestream.nodes.gate import (
    WAIT_GRAPH,
    WAIT_NODES,
    WAIT_READY,
    known_as,
    parse_wait_nodes,
    published_only,
    unready,
    unsubscribed,
)
from kinestream.nodes.qos_profiles import qos_profile
from kinestream.nodes.spin import NodeRun
from kinestream_msgs.msg import ReplayStatus
from kinestream_msgs.srv import Seek

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable, Sequence

    from rclpy.publisher import Publisher

#: Flow control at rate 0: every WINDOW messages of a topic, wait up to
#: WINDOW_WAIT for the subscribers' acknowledgements; after MAX_WINDOWS
#: windows without them, wait as long as it takes. Acknowledgements come
#: with the writer's heartbeats, which may lag; KEEP_ALL keeps every
#: unacknowledged message meanwhile, so nothing is lost.
WINDOW = 100
WINDOW_WAIT = Duration(nanoseconds=1_000_000)
MAX_WINDOWS = 20
ACK_TIMEOUT = Duration(seconds=1)
EXIT_ACK_TIMEOUT = 10.0  # s
STATUS_PERIOD = 1.0  # s


@dataclass(frozen=True, slots=True, kw_only=True)
class StreamOptions:
    """How a timeline is streamed.

    Attributes:
        rate: 1.0 real time, 2.0 twice as fast, 0.0 as fast as the subscribers
            take it without loss.
        loop: start again at ``first`` after ``last``, forever.
        repeat: without ``loop``, play ``first`` to ``last`` this many times, then finish.
        first: first step published (index into the timeline).
        last: last step published, inclusive.
        start_paused: wait for ``~/resume`` before the first step.
        wait_for_subscribers: before the first step, wait until every data
            publisher has this many subscribers (0: do not wait).
        wait_topics: the topics whose subscribers are waited for (empty: every data
            topic); ``topic=N`` waits for N subscribers on that topic instead.
        wait_nodes: ``topic=node,...``: before the first step, wait until those
            nodes of the graph, by name, have subscribed to the topic, whoever
            else has (:func:`kinestream.nodes.gate.absent_subscribers`).
        wait_graph: ``topic=node,...`` on the topics of the graph downstream:
            before the first step, wait until those nodes have subscribed to
            them (:func:`kinestream.nodes.gate.unsubscribed`): no node of the
            graph is still starting when the stream begins.
        wait_ready: the nodes (by name) whose gates must have opened, as each
            announces on ``graph/ready`` (:mod:`kinestream.nodes.gate`): their own
            view of the graph has caught up with its takers.
        wait_timeout: how long to wait for them, s; then publish anyway, with a warning.

    """

    rate: float = 1.0
    loop: bool = False
    repeat: int = 1
    first: int = 0
    last: int = -1
    start_paused: bool = False
    wait_for_subscribers: int = 0
    wait_topics: tuple[str, ...] = ()
    wait_nodes: tuple[str, ...] = ()
    wait_graph: tuple[str, ...] = ()
    wait_ready: tuple[str, ...] = ()
    wait_timeout: float = 30.0


def step_range(n_steps: int, first: int, last: int) -> tuple[int, int]:
    """First and last (inclusive) step of a timeline of ``n_steps``; ``last`` -1 is the end."""
    end = n_steps - 1 if last < 0 else last
    if not 0 <= first <= end < n_steps:
        msg = f'first {first} and last {last}: expected 0 <= first <= last < {n_steps} (or last -1)'
        raise ValueError(msg)
    return first, end


class Streamer:
    """Publishes the steps of a timeline on a thread of its own.

    Args:
        node: the node whose services and status topic control the stream.
        source: what is streamed (a file or bag path), for the status.
        times: timeline time of every step, s, non-decreasing; shape (n_steps,).
        emit: the messages of a step, as (publisher, message) pairs.
        publishers: every data publisher ``emit`` uses.
        options: rate, loop, range, pause and subscriber wait.
        status_topic: name of the status topic.

    """

    def __init__(
        self,
        node: Node,
        *,
        source: str,
        times: Sequence[float],
        emit: Callable[[int], Iterable[tuple[Publisher[Any], Any]]],
        publishers: Sequence[Publisher[Any]],
        options: StreamOptions,
        status_topic: str = '~/status',
    ) -> None:
        self._node = node
        self._source = source
        self._times = times
        self._emit = emit
        self._publishers = tuple(publishers)
        self._options = options
        self._first, self._last = step_range(len(times), options.first, options.last)
        self._schedule = Schedule(options.rate)
        self._wait_topics = {
            node.resolve_topic_name(topic): int(count) if count else options.wait_for_subscribers
            for topic, _, count in (entry.partition('=') for entry in options.wait_topics)
        }
        self._waited_nodes = published_only(
            node, parse_wait_nodes(node, options.wait_nodes), self._publishers
        )
        self._downstream = parse_wait_nodes(node, options.wait_graph, parameter=WAIT_GRAPH)
        self._topics = [p.topic_name for p in self._publishers]
        self._counts = dict.fromkeys(self._topics, 0)
        self._unacked = dict.fromkeys(self._topics, 0)
        self._wake = threading.Condition()
        self._state = ReplayStatus.PAUSED if options.start_paused else ReplayStatus.PLAYING
        self._next = self._first
        self._seek_to: int | None = None
        self._frames = 0
        self._loops = 0
        self._stopping = False
        self._finished = threading.Event()
        self._status = node.create_publisher(ReplayStatus, status_topic, qos_profile(STATUS))
        self._ready: set[str] = set()
        if options.wait_ready:
            # every gate's announcement: transient local, each kept until taken
            ready = qos_profile(READY.qos._replace(history='keep_all'))
            node.create_subscription(String, READY.relative, self._on_ready, ready)
        node.create_service(Trigger, '~/pause', self._on_pause)
        node.create_service(Trigger, '~/resume', self._on_resume)
        node.create_service(Seek, '~/seek', self._on_seek)
        node.create_timer(STATUS_PERIOD, self.publish_status)
        self._thread = threading.Thread(target=self._run, name=f'{node.get_name()}-stream')

    @property
    def finished(self) -> threading.Event:
        """Set once the last step is published (never, when looping)."""
        return self._finished

    @property
    def counts(self) -> dict[str, int]:
        """Messages published so far, per topic."""
        with self._wake:
            return dict(self._counts)

    def start(self) -> None:
        """Start the streaming thread."""
        self._thread.start()

    def stop(self) -> None:
        """Stop the streaming thread and wait for it."""
        with self._wake:
            self._stopping = True
            self._wake.notify_all()
        if self._thread.is_alive():
            self._thread.join()

    def publish_status(self) -> None:
        """Publish the current status."""
        with self._wake:
            status = ReplayStatus(
                source=self._source,
                state=self._state,
                first_frame=self._first,
                last_frame=self._last,
                next_frame=self._next,
                frames_published=self._frames,
                rate=self._options.rate,
                loop=self._options.loop,
                loops_completed=self._loops,
                topics=list(self._topics),
                message_counts=array('Q', self._counts.values()),
            )
            # stamped on the timeline: the time of the last step published
            sec, nanosec = sec_nanosec(float(self._times[max(self._next - 1, self._first)]))
            status.header.stamp = Time(sec=sec, nanosec=nanosec)
        self._status.publish(status)

    def _set_state(self, state: int) -> None:
        with self._wake:
            changed = state != self._state
            self._state = state
            self._wake.notify_all()
        if changed:
            self.publish_status()

    def _on_pause(self, _: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        with self._wake:
            playing = self._state == ReplayStatus.PLAYING
        if playing:
            self._set_state(ReplayStatus.PAUSED)
        response.success = playing
        response.message = 'paused' if playing else 'not playing'
        return response

    def _on_resume(self, _: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        with self._wake:
            paused = self._state == ReplayStatus.PAUSED
            if paused:
                self._restart_at(self._next)
        if paused:
            self._set_state(ReplayStatus.PLAYING)
        response.success = paused
        response.message = 'playing' if paused else 'not paused'
        return response

    def _on_seek(self, request: Seek.Request, response: Seek.Response) -> Seek.Response:
        frame = int(request.frame)
        with self._wake:
            ok = self._first <= frame <= self._last
            if ok:
                self._seek_to = frame
                if self._state == ReplayStatus.FINISHED:
                    self._state = ReplayStatus.PAUSED
                    self._finished.clear()
                self._next = frame
                self._wake.notify_all()
            response.next_frame = self._next
        response.success = ok
        response.message = (
            f'next frame {frame}' if ok else f'frame {frame} outside [{self._first}, {self._last}]'
        )
        if ok:
            self.publish_status()
        return response

    def _on_ready(self, message: String) -> None:
        with self._wake:
            self._ready.update(known_as(message.data))  # a gate's fully qualified name
            self._wake.notify_all()

    def _restart_at(self, step: int) -> None:
        self._schedule.restart(float(self._times[step]), time.monotonic())

    def _wait_for_subscribers(self) -> None:
        wanted = self._options.wait_for_subscribers
        if (
            wanted <= 0
            and not any(self._wait_topics.values())
            and not self._waited_nodes
            and not self._downstream
            and not self._options.wait_ready
        ):
            return
        deadline = time.monotonic() + self._options.wait_timeout
        with self._wake:
            while not self._stopping:
                missing = [
                    f'{p.topic_name}: fewer than {self._wait_topics.get(p.topic_name, wanted)}'
                    for p in self._publishers
                    if (not self._wait_topics or p.topic_name in self._wait_topics)
                    and p.get_subscription_count() < self._wait_topics.get(p.topic_name, wanted)
                ]
                missing += unready(self._node, self._publishers, self._waited_nodes)
                missing += unsubscribed(self._node, self._downstream)
                missing += [
                    f'{READY.relative}: {name} (its gate not open yet)'
                    for name in self._options.wait_ready
                    if name not in self._ready
                ]
                if not missing:
                    return
                if time.monotonic() >= deadline:
                    self._node.get_logger().warning(
                        f'subscribers waited for after {self._options.wait_timeout} s: '
                        f'{"; ".join(missing)}; publishing anyway'
                    )
                    return
                self._wake.wait(0.01)

    def acknowledged(self, timeout: float) -> bool:
        """Wait until every subscriber has every message published; False after ``timeout`` s."""
        deadline = Duration(nanoseconds=round(timeout * 1e9))
        return all(p.wait_for_all_acked(deadline) for p in self._publishers)

    def _wait_acked(self, publisher: Publisher[Any]) -> None:
        while not publisher.wait_for_all_acked(ACK_TIMEOUT):
            with self._wake:
                if self._stopping:
                    return
            self._node.get_logger().info(
                f'{publisher.topic_name}: waiting for subscribers to acknowledge',
                throttle_duration_sec=5.0,
            )

    def _flow_control(self, publisher: Publisher[Any]) -> None:
        topic = publisher.topic_name
        self._unacked[topic] += 1
        if self._unacked[topic] % WINDOW:
            return
        if publisher.wait_for_all_acked(WINDOW_WAIT):
            self._unacked[topic] = 0
        elif self._unacked[topic] >= WINDOW * MAX_WINDOWS:
            self._wait_acked(publisher)
            self._unacked[topic] = 0

    def _publish_step(self, step: int) -> None:
        published = []
        for publisher, message in self._emit(step):
            publisher.publish(message)
            published.append(publisher)
        with self._wake:
            for publisher in published:
                self._counts[publisher.topic_name] += 1
        if self._options.rate == 0.0:
            for publisher in published:
                self._flow_control(publisher)

    def _next_step(self) -> int | None:
        """The step to publish once due, after pauses, seeks and loops; None to stop."""
        with self._wake:
            while True:
                if self._stopping:
                    return None
                if self._seek_to is not None:
                    self._next, self._seek_to = self._seek_to, None
                    self._restart_at(self._next)
                if self._state != ReplayStatus.PLAYING:
                    self._wake.wait()
                    continue
                if self._next > self._last:
                    if not self._options.loop and self._loops + 1 >= self._options.repeat:
                        return None
                    self._next = self._first
                    self._loops += 1
                    self._restart_at(self._next)
                step = self._next
                delay = self._schedule.due(float(self._times[step])) - time.monotonic()
                if delay <= 0.0 or not math.isfinite(delay):
                    self._next = step + 1
                    self._frames += 1
                    return step
                self._wake.wait(delay)

    def _run(self) -> None:
        try:
            self._stream()
        except RCLError:
            if self._node.context.ok():
                raise
            # the context was shut down (SIGINT, SIGTERM) under the streaming thread: stop

    def _stream(self) -> None:
        self._wait_for_subscribers()
        with self._wake:
            self._restart_at(self._next)
        self.publish_status()
        while (step := self._next_step()) is not None:
            self._publish_step(step)
            last_pass = self._loops + 1 >= self._options.repeat
            if step == self._last and not self._options.loop and last_pass:
                self._finish()

    def _finish(self) -> None:
        self._set_state(ReplayStatus.FINISHED)
        self._finished.set()


class StreamingNode(Node):
    """A node that streams a timeline (the replays and the player): stream parameters, cleanup."""

    streamer: Streamer
    exit_on_finish: bool

    def declare_stream_options(self) -> StreamOptions:
        """Declare the stream parameters (and ``exit_on_finish``) and read them."""
        self.exit_on_finish = bool(self.declare_parameter('exit_on_finish', False).value)
        return StreamOptions(
            rate=float(self.declare_parameter('rate', 1.0).value),
            loop=bool(self.declare_parameter('loop', False).value),
            repeat=max(1, int(self.declare_parameter('repeat', 1).value)),
            first=int(self.declare_parameter('first_frame', 0).value),
            last=int(self.declare_parameter('last_frame', -1).value),
            start_paused=bool(self.declare_parameter('start_paused', False).value),
            wait_for_subscribers=int(self.declare_parameter('wait_for_subscribers', 0).value),
            wait_topics=tuple(
                self.declare_parameter('wait_topics', Parameter.Type.STRING_ARRAY).value or ()
            ),
            wait_nodes=tuple(
                self.declare_parameter(WAIT_NODES, Parameter.Type.STRING_ARRAY).value or ()
            ),
            wait_graph=tuple(
                self.declare_parameter(WAIT_GRAPH, Parameter.Type.STRING_ARRAY).value or ()
            ),
            wait_ready=tuple(
                self.declare_parameter(WAIT_READY, Parameter.Type.STRING_ARRAY).value or ()
            ),
            wait_timeout=float(self.declare_parameter('wait_timeout', 30.0).value),
        )

    def destroy_node(self) -> None:
        """Stop streaming, then destroy the node."""
        streamer = getattr(self, 'streamer', None)  # absent when construction failed
        if streamer is not None:
            streamer.stop()
        super().destroy_node()


def _finished(node: StreamingNode) -> bool:
    return node.exit_on_finish and node.streamer.finished.is_set()


def _drain(node: StreamingNode) -> int:
    # a stream that finished waits for its subscribers' acknowledgements; one stopped by a
    # signal does not (its subscribers are stopping too)
    if _finished(node) and node.context.ok() and not node.streamer.acknowledged(EXIT_ACK_TIMEOUT):
        node.get_logger().warning('exiting before every subscriber acknowledged every message')
    return 0


def stream_run(factory: Callable[[], StreamingNode], name: str) -> NodeRun:
    """How a streaming node runs: until shut down, or finished with ``exit_on_finish``."""
    return NodeRun(
        factory,
        name,
        executor=lambda: MultiThreadedExecutor(num_threads=2),
        done=_finished,
        finish=_drain,
    )
