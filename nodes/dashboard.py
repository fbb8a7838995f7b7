"""Web dashboard node: live plots of the graph's streams in any browser, no internet needed.

A small HTTP server (Python's own, on ``host``:``port``, 127.0.0.1:8080 by
default) serves one page and its vendored files (uPlot 1.6.32, MIT, in
``dashboard_static/``), and streams the data to it as Server-Sent Events on
``/events``: a snapshot of the last ``history`` samples of every stream when a
browser connects (so a reload or a reconnect finds everything again; the
browser's EventSource reconnects by itself), then new samples about ten
times a second. Streams:

- ride: ``/ride/safety`` (specific force per axis, g, against the
  envelope's allowed levels; the safety state, shown red, orange or green);
- gait: ``/kinematics/joint_states`` (angles), ``/dynamics/joint_torques``,
  ``/muscles/forces`` (forces and activations), ``/emg/envelopes`` (the live
  EMG envelopes, beside the activations).

When a stream's stamps go back (a replay started again, a new graph), its
history is cleared and the page told to start that plot afresh, so a
restarted graph shows as a new run, not as a tangle. ``/state.json`` gives
the current state (level, message, sample counts) for scripts.

Parameters: ``host``, ``port`` (0: any free port; the one taken is logged and
in ``port``), ``history`` (samples kept per stream, 2000), ``push_period``
(s, 0.1).
"""

from __future__ import annotations

import contextlib
import json
import math
import queue
import sys
import threading
from collections import deque
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import TYPE_CHECKING, Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import JointState

from kinestream.core.capture.timeline import stamp_seconds
from kinestream.core.errors import KinestreamError
from kinestream.core.graph import (
    DASHBOARD,
    DIAGNOSTICS,
    ENVELOPES,
    MUSCLES,
    SAFETY,
    STATES,
    TORQUES,
    VIEWER,
)
from kinestream.nodes.qos_profiles import qos_profile
from kinestream.nodes.spin import NodeRun, run_nodes
from kinestream_msgs.msg import AnalogFrame, MuscleForces, RideSafety

if TYPE_CHECKING:
    from collections.abc import Callable

STATIC = Path(__file__).parent / 'dashboard_static'
FILES = {
    '/': ('index.html', 'text/html; charset=utf-8'),
    '/dashboard.js': ('dashboard.js', 'text/javascript; charset=utf-8'),
    '/uPlot.iife.min.js': ('uPlot.iife.min.js', 'text/javascript; charset=utf-8'),
    '/uPlot.min.css': ('uPlot.min.css', 'text/css; charset=utf-8'),
}
RESTART = 1.0  # s: stamps going back by more than this start a new run
CLIENT_QUEUE = 100  # pushes a browser may fall behind before it is let go
CLIENT_TIMEOUT = 10.0  # s a browser's socket may take no data before it is let go


class Stream:
    """The recent samples of one plot: time and a row of values, plus the series' names."""

    def __init__(self, name: str, history: int) -> None:
        self.name = name
        self.labels: list[str] = []
        self.samples: deque[list[float | None]] = deque(maxlen=history)
        self.pending: list[list[float | None]] = []
        self.reset = False
        self.last = float('-inf')  # the last sample's time, s

    def add(self, t: float, labels: list[str], values: list[float]) -> None:
        """Append a sample; a new run when stamps go back or the series change."""
        if labels != self.labels or t < self.last - RESTART:
            self.labels = labels
            self.samples.clear()
            self.pending.clear()
            self.reset = True
        elif t <= self.last:
            return  # out of order within a run: the plot's time only goes forward
        self.last = t
        row = [t, *(v if math.isfinite(v) else None for v in values)]  # JSON has no NaN
        self.samples.append(row)
        self.pending.append(row)

    def snapshot(self) -> dict[str, Any]:
        """The rows pushed so far, for a browser that connects (the rest come next)."""
        rows = [] if self.reset else list(self.samples)[: len(self.samples) - len(self.pending)]
        history = self.samples.maxlen
        return {'stream': self.name, 'labels': self.labels, 'rows': rows, 'history': history}

    def take(self) -> dict[str, Any] | None:
        """What came since the last take (None if nothing)."""
        if not self.pending and not self.reset:
            return None
        update = {
            'stream': self.name,
            'labels': self.labels,
            'rows': self.pending,
            'reset': self.reset,
        }
        self.pending, self.reset = [], False
        return update


class DashboardNode(Node):
    """Serves the dashboard; see the module docstring."""

    def __init__(self, **kwargs: Any) -> None:  # noqa: ANN401 - rclpy Node options
        super().__init__(DASHBOARD.name, **kwargs)
        host = str(self.declare_parameter('host', '127.0.0.1').value)
        port = int(self.declare_parameter('port', 8080).value)
        history = int(self.declare_parameter('history', 2000).value)
        push_period = float(self.declare_parameter('push_period', 0.1).value)
        self._lock = threading.Lock()
        self.streams = {
            name: Stream(name, history)
            for name in ('ride', 'angles', 'torques', 'muscles', 'activations', 'emg')
        }
        self.state: dict[str, Any] = {'level': None, 'message': 'no verdict yet', 'samples': 0}
        self._browsers: list[queue.Queue[str | None]] = []
        self.connections_ended = 0  # browsers' connections that ended (served or let go)
        qos = qos_profile(VIEWER)
        self.create_subscription(RideSafety, SAFETY.name, self._on_safety, qos)
        self.create_subscription(DiagnosticArray, DIAGNOSTICS.name, self._on_diagnostics, qos)
        self.create_subscription(JointState, STATES.name, self._joints('angles', 'position'), qos)
        self.create_subscription(JointState, TORQUES.name, self._joints('torques', 'effort'), qos)
        self.create_subscription(MuscleForces, MUSCLES.name, self._on_muscles, qos)
        self.create_subscription(AnalogFrame, ENVELOPES.name, self._on_emg, qos)
        self.create_timer(push_period, self._push)
        try:
            handler = type('Handler', (_Handler,), {'node': self})
            self.server = ThreadingHTTPServer((host, port), handler)
        except OSError as err:
            msg = f'parameters host, port: cannot serve on {host}:{port}: {err}'
            raise KinestreamError(msg) from err
        self.server.daemon_threads = True
        self.port = int(self.server.server_address[1])
        self.serving = True
        self._thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self._thread.start()
        self.get_logger().info(f'dashboard on http://{host}:{self.port}/')

    def _on_safety(self, message: RideSafety) -> None:
        values = [*message.acceleration, *message.envelope_upper, *message.envelope_lower]
        labels = [
            *(f'{a} (g)' for a in 'xyz'),
            *(f'{a} allowed +' for a in 'xyz'),
            *(f'{a} allowed -' for a in 'xyz'),
        ]
        with self._lock:
            if not message.stale:
                self.streams['ride'].add(stamp_seconds(message.header), labels, values)
            self.state = {
                'level': int(message.level),
                'message': message.message,
                'samples': int(message.samples),
                'stale': bool(message.stale),
                'violated_time': [float(t) for t in message.violated_time],
            }

    def _on_diagnostics(self, message: DiagnosticArray) -> None:
        for status in message.status:
            if status.name == 'kinestream/ride_safety' and status.level == bytes([2]):
                with self._lock:  # a stale stream shows at once, before the next verdict
                    self.state = {**self.state, 'level': 2, 'message': status.message}

    def _joints(self, stream: str, field: str) -> Callable[[JointState], None]:
        def on_message(message: JointState) -> None:
            values = list(getattr(message, field))
            if values:
                with self._lock:
                    self.streams[stream].add(
                        stamp_seconds(message.header), list(message.name), values
                    )

        return on_message

    def _on_muscles(self, message: MuscleForces) -> None:
        t, names = stamp_seconds(message.header), list(message.name)
        with self._lock:
            self.streams['muscles'].add(t, names, list(message.force))
            self.streams['activations'].add(t, names, list(message.activation))

    def _on_emg(self, message: AnalogFrame) -> None:
        labels = list(message.labels)
        if not message.samples or not labels:
            return
        last = list(message.values[-len(labels) :])  # the frame's last sub-sample
        with self._lock:
            self.streams['emg'].add(stamp_seconds(message.header), labels, last)

    def _event(self, kind: str, content: object) -> str:
        return f'event: {kind}\ndata: {json.dumps(content)}\n\n'

    def connect(self) -> tuple[queue.Queue[str | None], str]:
        """A new browser's queue of events and what it gets first (every stream's history).

        Both at once, under the lock, so no push falls between them.
        """
        client: queue.Queue[str | None] = queue.Queue(maxsize=CLIENT_QUEUE)
        with self._lock:
            events = [self._event('snapshot', s.snapshot()) for s in self.streams.values()]
            events.append(self._event('state', self.state))
            self._browsers.append(client)
        return client, ''.join(events)

    def _push(self) -> None:
        with self._lock:
            updates = [u for u in (s.take() for s in self.streams.values()) if u is not None]
            events = ''.join(self._event('update', u) for u in updates)
            events += self._event('state', self.state)
            clients = list(self._browsers)
        for client in clients:
            try:
                client.put_nowait(events)
            except queue.Full:  # a browser that stopped reading: let it go, never wait for it
                self.unsubscribe(client)

    def current(self) -> dict[str, Any]:
        """The state now (level, message, sample counts)."""
        with self._lock:
            return dict(self.state)

    def connection_ended(self) -> None:
        """Count a browser's connection that ended, in order or not."""
        with self._lock:
            self.connections_ended += 1

    def unsubscribe(self, client: queue.Queue[str | None]) -> None:
        """Forget a browser that went away."""
        with self._lock:
            if client in self._browsers:
                self._browsers.remove(client)

    def is_connected(self, client: queue.Queue[str | None]) -> bool:
        """Whether the browser of ``client`` is still served."""
        with self._lock:
            return client in self._browsers

    def destroy_node(self) -> None:
        """Stop the server and every event stream, then destroy the node."""
        self.serving = False
        with self._lock:
            browsers, self._browsers = self._browsers, []
        for client in browsers:
            with contextlib.suppress(queue.Full):
                client.put_nowait(None)
        self.server.shutdown()
        self.server.server_close()
        super().destroy_node()


class _Handler(BaseHTTPRequestHandler):
    """The dashboard's HTTP requests: its files, the event stream and the state.

    A browser that goes away (a closed tab, a reset connection) or stops taking
    what is sent for :data:`CLIENT_TIMEOUT` s is let go with a debug line, never
    a traceback; a connection that ends in order (its requests answered, or
    closed before it asked anything) says so in a debug line too.
    """

    node: DashboardNode
    timeout = CLIENT_TIMEOUT  # s a socket may block reading the request or sending

    def log_message(self, *_: object) -> None:  # quiet: the node logs what matters
        return

    def handle(self) -> None:  # socketserver calls it for each connection
        host, port = self.client_address[:2]
        try:
            super().handle()
        except (ConnectionError, TimeoutError) as err:
            self.node.get_logger().debug(f'client {host}:{port} let go: {err!r}')
        else:
            self.node.get_logger().debug(f'client {host}:{port} done')
        finally:
            self.node.connection_ended()

    def do_GET(self) -> None:  # http.server calls it for a GET
        path = self.path.split('?')[0]
        if path == '/events':
            self._events()
        elif path == '/state.json':
            self._send(200, 'application/json', json.dumps(self.node.current()).encode())
        elif path in FILES:
            name, kind = FILES[path]
            self._send(200, kind, (STATIC / name).read_bytes())
        else:
            self._send(404, 'text/plain', b'not found')

    def _send(self, code: int, kind: str, body: bytes) -> None:
        self.send_response(code)
        self.send_header('Content-Type', kind)
        self.send_header('Content-Length', str(len(body)))
        self.send_header('Cache-Control', 'no-store')
        self.end_headers()
        self.wfile.write(body)

    def _events(self) -> None:
        self.send_response(200)
        self.send_header('Content-Type', 'text/event-stream')
        self.send_header('Cache-Control', 'no-store')
        self.end_headers()
        client, snapshot = self.node.connect()
        try:
            self.wfile.write(('retry: 1000\n\n' + snapshot).encode())
            self.wfile.flush()
            while self.node.serving:
                try:
                    events = client.get(timeout=5.0)
                except queue.Empty:
                    events = ': keep-alive\n\n'
                if events is None or not self.node.is_connected(client):
                    break  # let go (too slow) or the node is closing
                self.wfile.write(events.encode())
                self.wfile.flush()
        finally:
            self.node.unsubscribe(client)


RUN = NodeRun(DashboardNode, DASHBOARD.name)


def main(args: list[str] | None = None) -> int:
    """Run the dashboard until shut down; 1 when it cannot serve."""
    return run_nodes([RUN], args)


if __name__ == '__main__':
    sys.exit(main())
