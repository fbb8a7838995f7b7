"""Foxglove bridge node: the graph's topics, live, on a Foxglove WebSocket server (foxglove-sdk).

Every topic (or those of ``topics``) is subscribed raw as it appears and
advertised on the server as a channel of CDR messages with its ros2msg schema
(the same definitions the recorder writes into a bag's MCAP schemas), so the
Foxglove app connected to ``ws://HOST:PORT`` decodes everything, and the
same layouts (``layouts/*.json``) open a recorded bag. Messages keep the
capture's timeline: the log time is the header stamp when the message has
one, else the last stamp forwarded (as in the recorder's bags; the time of
reception before any).

Parameters: ``host`` (127.0.0.1: this machine only unless asked otherwise),
``port`` (8765), ``topics`` (empty: every topic but ``exclude``), ``exclude``
(/rosout, /parameter_events), ``discovery_period`` (s, 0.5).
"""

from __future__ import annotations

import sys
import time
from typing import TYPE_CHECKING, Any

import foxglove
from rclpy.node import Node
from rclpy.parameter import Parameter

from kinestream.core.bag.msgdefs import has_leading_header, message_definition
from kinestream.core.bag.topics import header_stamp_ns
from kinestream.core.errors import KinestreamError
from kinestream.core.graph import FOXGLOVE_BRIDGE
from kinestream.nodes.discovery import DEFAULT_EXCLUDE, TopicDiscovery
from kinestream.nodes.interfaces import message_class
from kinestream.nodes.qos_profiles import recording_qos
from kinestream.nodes.spin import NodeRun, run_nodes

if TYPE_CHECKING:
    from collections.abc import Callable

SERVER_NAME = 'kinestream'


class FoxgloveBridge(Node):
    """Serves the graph's topics to Foxglove; see the module docstring."""

    def __init__(self, **kwargs: Any) -> None:  # noqa: ANN401 - rclpy Node options
        super().__init__(FOXGLOVE_BRIDGE.name, **kwargs)
        host = str(self.declare_parameter('host', '127.0.0.1').value)
        port = int(self.declare_parameter('port', 8765).value)
        topics: list[str] = (
            self.declare_parameter('topics', Parameter.Type.STRING_ARRAY).value or []
        )
        exclude: list[str] = self.declare_parameter('exclude', list(DEFAULT_EXCLUDE)).value or []
        discovery_period = float(self.declare_parameter('discovery_period', 0.5).value)
        self._foxglove = foxglove.Context()
        try:
            self.server = foxglove.start_server(
                name=SERVER_NAME, host=host, port=port, context=self._foxglove
            )
        except (RuntimeError, OSError) as err:
            msg = f'parameters host, port: cannot serve on {host}:{port}: {err}'
            raise KinestreamError(msg) from err
        self.channels: dict[str, foxglove.Channel] = {}
        self.counts: dict[str, int] = {}
        self._last_stamp: int | None = None  # the last header stamp forwarded, ns
        self._discovery = TopicDiscovery(
            self,
            wanted=topics,
            exclude={self.resolve_topic_name(t) for t in exclude},
            take=self._bridge,
            what='bridged',
        )
        self.create_timer(discovery_period, self._discovery.discover)
        self._discovery.discover()
        self.get_logger().info(f'Foxglove WebSocket server on ws://{host}:{self.server.port}')

    @property
    def port(self) -> int:
        """The server's port (the one asked for, or the one given for port 0)."""
        return int(self.server.port)

    def _bridge(self, name: str, type_name: str, publishers: list[Any]) -> None:
        schema = foxglove.Schema(
            name=type_name, encoding='ros2msg', data=message_definition(type_name).encode()
        )
        self.channels[name] = foxglove.Channel(
            name, schema=schema, message_encoding='cdr', context=self._foxglove
        )
        self.counts[name] = 0
        self.create_subscription(
            message_class(type_name),
            name,
            self._forward(name, type_name),
            recording_qos([p.qos_profile for p in publishers]),
            raw=True,
        )
        self.get_logger().info(f'bridging {name} ({type_name})')

    def _forward(self, name: str, type_name: str) -> Callable[[bytes], None]:
        channel = self.channels[name]
        stamped = has_leading_header(type_name)

        def forward(data: bytes) -> None:
            if stamped:
                self._last_stamp = header_stamp_ns(data)
            # headerless messages take the last stamp seen, as in the recorder's bags
            log_time = self._last_stamp if self._last_stamp is not None else time.time_ns()
            channel.log(bytes(data), log_time=log_time)
            self.counts[name] += 1

        return forward

    def destroy_node(self) -> None:
        """Stop the server, then destroy the node."""
        self.server.stop()
        super().destroy_node()


RUN = NodeRun(FoxgloveBridge, FOXGLOVE_BRIDGE.name)


def main(args: list[str] | None = None) -> int:
    """Run the bridge until shut down; 1 when it cannot serve."""
    return run_nodes([RUN], args)


if __name__ == '__main__':
    sys.exit(main())
