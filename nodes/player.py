"""Player node: a recording back onto its original topics and types, with its original bytes.

Parameters
----------
    bag: the bag directory (rosbag2 layout, MCAP), or a single .mcap file.
    rate: 1.0 at the pace of the recording's log times, 2.0 twice as fast, 0
        as fast as the subscribers take it without loss.
    topics: topics to play (empty: every recorded topic).
    loop: play again from the start after the end.
    start_paused, wait_for_subscribers, wait_timeout, exit_on_finish: as for the replay node.

Messages are published as the serialized bytes recorded, so their header
stamps are the original ones. Reliability and durability are those the
original publishers offered. Status on ``player/status``; services ``~/pause``,
``~/resume``, ``~/seek`` (the index of the next message to play).

"""

from __future__ import annotations

import sys
from collections import Counter
from typing import TYPE_CHECKING, Any

from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy

from kinestream.core.bag.reader import bag_info, read_messages
from kinestream.core.errors import KinestreamError
from kinestream.core.graph import PLAYER, PLAYER_STATUS
from kinestream.nodes.bag_qos import qos_from_dict
from kinestream.nodes.interfaces import message_class
from kinestream.nodes.qos_profiles import stream_profile
from kinestream.nodes.spin import run_nodes
from kinestream.nodes.streamer import (
    Streamer,
    StreamingNode,
    stream_run,
)

if TYPE_CHECKING:
    from collections.abc import Iterator

    from rclpy.publisher import Publisher
    from rclpy.qos import QoSProfile

    from kinestream.core.bag.topics import TopicInfo


def playback_qos(topic: TopicInfo, rate: float, messages: int) -> QoSProfile:
    """QoS of a played topic: the recorded reliability and durability, the stream's history.

    A transient-local topic (a status) keeps its last message for late
    subscribers, as its publisher did; at rate 0, where nothing may be lost,
    it keeps all of its ``messages``, so that a subscriber slower than the
    player still gets each one (with a history of one, a status published
    before the last was taken replaces it).
    """
    qos = stream_profile(rate)
    if topic.offered_qos:
        offered = qos_from_dict(topic.offered_qos[0])
        qos.reliability = offered.reliability
        if offered.durability == DurabilityPolicy.TRANSIENT_LOCAL:
            qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
            qos.history = HistoryPolicy.KEEP_LAST
            qos.depth = 1 if rate > 0 else max(1, messages)
    return qos


class BagPlayer(StreamingNode):
    """Plays a recording; see the module docstring for its interface."""

    def __init__(self, **kwargs: Any) -> None:  # noqa: ANN401 - rclpy Node options
        super().__init__(PLAYER.name, **kwargs)
        bag = str(self.declare_parameter('bag', '').value)
        topics: list[str] = (
            self.declare_parameter('topics', Parameter.Type.STRING_ARRAY).value or []
        )
        options = self.declare_stream_options()
        if not bag:
            msg = 'parameter bag: empty; give a bag directory'
            raise KinestreamError(msg)
        info = bag_info(bag)
        wanted = {self.resolve_topic_name(t) for t in topics}
        unknown = wanted - {t.name for t in info.topics}
        if unknown:
            msg = f'parameter topics: {", ".join(sorted(unknown))} not recorded in {bag}'
            raise KinestreamError(msg)
        played = [t for t in info.topics if not wanted or t.name in wanted]
        self._messages = list(read_messages(bag, topics=[t.name for t in played]))
        counts = Counter(m.topic for m in self._messages)
        self._outputs: dict[str, Publisher[Any]] = {
            t.name: self.create_publisher(
                message_class(t.type), t.name, playback_qos(t, options.rate, counts[t.name])
            )
            for t in played
        }
        if not self._messages:
            msg = f'{bag}: no message to play on {", ".join(self._outputs) or "any topic"}'
            raise KinestreamError(msg)
        self.streamer = Streamer(
            self,
            source=str(bag),
            times=[m.log_time / 1e9 for m in self._messages],
            emit=self._message,
            publishers=list(self._outputs.values()),
            options=options,
            status_topic=PLAYER_STATUS.relative,
        )
        self.get_logger().info(
            f'{bag}: {len(self._messages)} messages on {len(played)} topics; rate {options.rate:g}'
        )
        self.streamer.start()

    def _message(self, index: int) -> Iterator[tuple[Publisher[Any], bytes]]:
        message = self._messages[index]
        yield self._outputs[message.topic], message.data


RUN = stream_run(BagPlayer, PLAYER.name)


def main(args: list[str] | None = None) -> int:
    """Play until shut down, or until the end with ``exit_on_finish``; 1 on a bad bag."""
    return run_nodes([RUN], args)


if __name__ == '__main__':
    sys.exit(main())
