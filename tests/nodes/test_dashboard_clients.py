"""Dashboard clients that go away: let go with a debug line each, never a traceback.

Whether a client that closes at once is found gone by a failed read or write
(let go) or ends before the server asked anything of it (done) is a race of
the kernel's; either way its connection ends and nothing is held for it.
"""

from __future__ import annotations

import re
import socket
import struct
import urllib.request
from typing import TYPE_CHECKING

from conftest import Spinner, wait_for
from rclpy.logging import LoggingSeverity
from rclpy.parameter import Parameter

from kinestream.nodes.dashboard import DashboardNode

if TYPE_CHECKING:
    import pytest

TIMEOUT = 30.0  # s
CLIENTS = 8
ENDED = re.compile(r'client 127\.0\.0\.1:\d+ (let go: |done)')


def visit(port: int, path: str, *, reset: bool) -> None:
    """Ask for ``path``, then close at once: with a reset (RST), or a plain close (FIN)."""
    client = socket.create_connection(('127.0.0.1', port), timeout=5)
    client.sendall(f'GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n'.encode())
    if reset:
        client.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack('ii', 1, 0))
    client.close()


def test_dashboard_clients_that_go_away_are_let_go_quietly(
    ros_context: object, capfd: pytest.CaptureFixture[str]
) -> None:
    node = DashboardNode(
        context=ros_context,
        parameter_overrides=[Parameter('port', value=0), Parameter('push_period', value=0.02)],
    )
    node.get_logger().set_level(LoggingSeverity.DEBUG)
    spinner = Spinner(ros_context, [node])
    try:
        for k in range(CLIENTS):  # event streams closed before or after the first events
            visit(node.port, '/events', reset=k % 2 == 0)
        visit(node.port, '/uPlot.iife.min.js', reset=True)  # a page's file, half sent
        wait_for(lambda: node.connections_ended == CLIENTS + 1, TIMEOUT, 'every connection to end')
        assert node._browsers == []  # no event stream held for a client gone
        with urllib.request.urlopen(f'http://127.0.0.1:{node.port}/state.json', timeout=5) as r:
            assert r.status == 200  # still serving
    finally:
        spinner.stop()
        node.destroy_node()
    output = capfd.readouterr().err  # read once: reading while a thread logs can lose a line
    assert 'Traceback' not in output
    assert 'Exception occurred during processing' not in output  # socketserver's report
    assert len(ENDED.findall(output)) == CLIENTS + 2  # and the request for the state
    assert ' let go: ' in output
