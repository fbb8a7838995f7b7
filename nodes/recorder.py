"""Recorder node: topics to a rosbag2-layout MCAP recording, as the serialized bytes received.

Parameters
----------
    output: the bag directory; must not exist.
    topics: topics to record (empty: every topic with a publisher, but ``exclude``).
    exclude: topics never recorded when recording all (default /rosout, /parameter_events).
    compression: chunk compression, zstd (default), lz4 or none.
    chunk_size: uncompressed bytes per MCAP chunk.
    max_bag_size: bytes after which a new MCAP file is started (0: never).
    max_bag_duration: seconds of log time after which a new MCAP file is started (0: never).
    flush_period: seconds between forced chunk completions: at most this much
        is lost when the recorder is killed.
    discovery_period: seconds between looks for new topics.
    log_time: ``header`` (default): the message's header stamp, the capture
        timeline; a message without a header of its own that starts with a
        sequence of stamped ones (visualization_msgs/MarkerArray) takes its
        first element's stamp; any other headerless one (or an empty array)
        takes the last stamp seen, or the first one when it comes before any;
        ``receive``: the wall-clock time of reception, as rosbag2 does.
    finish_on_status: a kinestream_msgs/ReplayStatus topic; once it reports
        FINISHED and every topic it lists has been recorded as many times as it
        says, the recorder closes the bag and exits (with code 2, the bag closed,
        when that has not happened ``finish_timeout`` s after FINISHED).
    finish_derived: ['derived=source', ...]: topics computed from a replayed one
        (one message per source message, or K fewer with ``source-K``) that
        must also be complete, e.g. '/dynamics/joint_torques=/kinematics/joint_kinematics'.
        Without K, the derived topic must also have reached the source's latest
        header stamp: it may carry more messages than its source (a watchdog's
        verdicts among them), so its count alone does not say it is complete.

Subscriptions are raw (no deserialisation), reliable when every publisher is,
KEEP_ALL; the offered QoS and type hash of the publishers go to the metadata.
The bag is created with the first message: a recorder closed before any
(its graph failed) leaves nothing, and the same output can be used again.
Split files never go back in log time (:mod:`kinestream.core.bag.writer`).

"""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rclpy.node import Node
from rclpy.parameter import Parameter

from kinestream.core.bag.msgdefs import has_leading_header, has_leading_stamped_sequence
from kinestream.core.bag.topics import TopicInfo, first_element_stamp_ns, header_stamp_ns
from kinestream.core.bag.writer import BagWriter
from kinestream.core.errors import KinestreamError
from kinestream.core.graph import RECORDER, STATUS
from kinestream.nodes.bag_qos import qos_to_dict
from kinestream.nodes.discovery import DEFAULT_EXCLUDE, TopicDiscovery
from kinestream.nodes.interfaces import message_class
from kinestream.nodes.qos_profiles import qos_profile, recording_qos
from kinestream.nodes.spin import NodeRun, run_nodes
from kinestream_msgs.msg import ReplayStatus

if TYPE_CHECKING:
    from collections.abc import Callable

LOG_TIMES = ('header', 'receive')


class Recorder(Node):
    """Records topics; see the module docstring for its parameters."""

    def __init__(self, **kwargs: Any) -> None:  # noqa: ANN401 - rclpy Node options
        super().__init__(RECORDER.name, **kwargs)
        output = str(self.declare_parameter('output', '').value)
        topics: list[str] = (
            self.declare_parameter('topics', Parameter.Type.STRING_ARRAY).value or []
        )
        exclude: list[str] = self.declare_parameter('exclude', list(DEFAULT_EXCLUDE)).value or []
        self._compression = str(self.declare_parameter('compression', 'zstd').value)
        self._chunk_size = int(self.declare_parameter('chunk_size', 1 << 20).value)
        self._max_size = int(self.declare_parameter('max_bag_size', 0).value)
        self._max_duration = float(self.declare_parameter('max_bag_duration', 0.0).value)
        flush_period = float(self.declare_parameter('flush_period', 1.0).value)
        discovery_period = float(self.declare_parameter('discovery_period', 0.1).value)
        self._log_time = str(self.declare_parameter('log_time', 'header').value)
        status_topic = str(self.declare_parameter('finish_on_status', '').value)
        self._finish_timeout = float(self.declare_parameter('finish_timeout', 30.0).value)
        self._finished_at: float | None = None
        self.incomplete = False
        derived: list[str] = (
            self.declare_parameter('finish_derived', Parameter.Type.STRING_ARRAY).value or []
        )
        if not output:
            msg = 'parameter output: empty; give the bag directory to create'
            raise KinestreamError(msg)
        self.output = Path(output)
        if self.output.exists():
            msg = (
                f'parameter output: {self.output} exists already; a recording is never overwritten'
            )
            raise KinestreamError(msg)
        if self._log_time not in LOG_TIMES:
            msg = f'parameter log_time: {self._log_time!r}, expected one of {", ".join(LOG_TIMES)}'
            raise KinestreamError(msg)
        self._discovery = TopicDiscovery(
            self,
            wanted=topics,
            exclude={self.resolve_topic_name(t) for t in exclude},
            take=self._subscribe,
            what='recorded',
        )
        self._writer: BagWriter | None = None
        self._lock = threading.Lock()
        self._last_stamp: int | None = None
        self._held: list[tuple[str, bytes]] = []
        self.counts: dict[str, int] = {}
        self._latest: dict[str, int] = {}  # latest header stamp of each stamped topic, ns
        self._target: dict[str, int] | None = None
        self._derived: dict[str, tuple[str, int]] = {}
        for entry in derived:
            result, sep, source = entry.partition('=')
            source, minus, fewer = source.partition('-')
            if not sep or (minus and not fewer.isdigit()):
                msg = f'parameter finish_derived: {entry!r}, expected derived=source[-K]'
                raise KinestreamError(msg)
            self._derived[self.resolve_topic_name(result)] = (
                self.resolve_topic_name(source),
                int(fewer or 0),
            )
        self.done = threading.Event()
        self._status_topic = self.resolve_topic_name(status_topic) if status_topic else ''
        if status_topic:
            self.create_subscription(
                ReplayStatus, status_topic, self._on_status, qos_profile(STATUS)
            )
        self.create_timer(flush_period, self.flush)
        self.create_timer(discovery_period, self.discover)
        self.discover()

    def discover(self) -> None:
        """Subscribe to the topics to record that have appeared since the last look."""
        self._discovery.discover()

    def _subscribe(self, name: str, type_name: str, publishers: list[Any]) -> None:
        offered = [p.qos_profile for p in publishers]
        info = TopicInfo(
            name=name,
            type=type_name,
            offered_qos=tuple(qos_to_dict(q) for q in offered),
            type_hash=str(publishers[0].topic_type_hash),
        )
        with self._lock:
            if self._writer is None:
                self._writer = BagWriter(
                    self.output,
                    compression=self._compression,
                    chunk_size=self._chunk_size,
                    max_file_size=self._max_size,
                    max_file_duration=round(self._max_duration * 1e9),
                )
            self._writer.add_topic(info)
            self.counts[name] = 0
        self.create_subscription(
            message_class(type_name),
            name,
            self._callback(name, type_name),
            recording_qos(offered),
            raw=True,
        )
        self.get_logger().info(f'recording {name} ({type_name})')

    def _stamp(self, type_name: str) -> Callable[[bytes], int | None] | None:
        """How a message of ``type_name`` gives its own stamp, ns; None when it has none."""
        if self._log_time != 'header':
            return None
        if has_leading_header(type_name):
            return header_stamp_ns
        if has_leading_stamped_sequence(type_name):
            return first_element_stamp_ns
        return None

    def _callback(self, topic: str, type_name: str) -> Callable[[bytes], None]:
        own_stamp = self._stamp(type_name)
        by_header = self._log_time == 'header'

        def write(data: bytes) -> None:
            with self._lock:
                if self._writer is None:
                    return
                stamp = own_stamp(data) if own_stamp is not None else None
                if stamp is not None:
                    self._last_stamp = stamp
                    self._latest[topic] = max(self._latest.get(topic, 0), stamp)
                    # headerless messages that came before any stamp take the first one
                    for held_topic, held in self._held:
                        self._writer.write(held_topic, held, log_time=stamp)
                        self.counts[held_topic] += 1
                    self._held.clear()
                elif by_header and self._last_stamp is None:
                    self._held.append((topic, data))
                    return
                log_time = (
                    self._last_stamp
                    if by_header and self._last_stamp is not None
                    else time.time_ns()
                )
                self._writer.write(topic, data, log_time=log_time)
                self.counts[topic] += 1
            if self._target is not None:
                self._check_finished()

        return write

    def _on_status(self, status: ReplayStatus) -> None:
        if status.state == ReplayStatus.FINISHED:
            if self._finished_at is None:
                self._finished_at = time.monotonic()
                self.create_timer(0.5, self._check_timeout)
            self._target = dict(zip(status.topics, status.message_counts, strict=True))
            for derived, (source, fewer) in self._derived.items():
                if source in self._target:
                    self._target[derived] = max(0, self._target[source] - fewer)
            # the status topic itself, when recorded, holds at least this FINISHED message
            self._target[self._status_topic] = 1
            self._check_finished()

    def _check_finished(self) -> None:
        target = self._target or {}
        with self._lock:
            reached = all(
                self.counts.get(t, -1) >= n for t, n in target.items() if self._discovery.selects(t)
            ) and all(
                self._latest.get(derived, -1) >= self._latest.get(source, -1)
                for derived, (source, fewer) in self._derived.items()
                if not fewer and self._discovery.selects(derived) and derived in target
            )
        if reached and not self.done.is_set():
            self.get_logger().info(f'{self.output}: every message of the replay recorded')
            self.done.set()

    def _check_timeout(self) -> None:
        if self.done.is_set() or self._finished_at is None:
            return
        if time.monotonic() - self._finished_at < self._finish_timeout:
            return
        target = self._target or {}
        with self._lock:
            missing = {
                t: f'{self.counts.get(t, 0)}/{n}'
                for t, n in target.items()
                if self._discovery.selects(t) and self.counts.get(t, 0) < n
            }
        self.get_logger().error(
            f'{self.output}: incomplete {self._finish_timeout} s after the end: {missing}'
        )
        self.incomplete = True
        self.done.set()

    def flush(self) -> None:
        """Complete the chunk in progress: it survives a kill of the recorder."""
        with self._lock:
            if self._writer is not None:
                self._writer.flush()

    def close(self) -> Path | None:
        """Close the bag, writing metadata.yaml; the bag directory, None if nothing was recorded."""
        with self._lock:
            writer, self._writer = self._writer, None
            held, self._held = self._held, []
        if writer is None:
            return None
        for topic, data in held:  # no stamp ever came: they keep the time of reception
            writer.write(topic, data, log_time=time.time_ns())
            self.counts[topic] += 1
        path = writer.close()
        if path is None:
            self.get_logger().warning(f'{self.output}: no message came; no bag written')
            return None
        total = sum(self.counts.values())
        self.get_logger().info(f'{path}: {total} messages on {len(self.counts)} topics')
        return path


def _close(node: Recorder) -> int:
    node.close()
    return 2 if node.incomplete else 0


RUN = NodeRun(Recorder, RECORDER.name, done=lambda n: n.done.is_set(), finish=_close)


def main(args: list[str] | None = None) -> int:
    """Record until shut down (SIGINT, SIGTERM) or until the replay reports it finished."""
    return run_nodes([RUN], args)


if __name__ == '__main__':
    sys.exit(main())
