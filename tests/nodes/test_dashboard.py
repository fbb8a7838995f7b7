"""The web dashboard in a real browser (headless Chromium) while the ride graph runs."""

from __future__ import annotations

import base64
import json
import shutil
import socket
import subprocess
import time
import urllib.request
from typing import TYPE_CHECKING, Any

import pytest
from conftest import Spinner
from rclpy.parameter import Parameter
from websockets.sync.client import connect

from kinestream.nodes.dashboard import DashboardNode
from kinestream.nodes.ride_replay import RideReplay
from kinestream.nodes.ride_safety import RideSafetyNode

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator
    from pathlib import Path

TIMEOUT = 60.0  # s


def fetch(url: str) -> bytes:
    """The body at an http://127.0.0.1 URL."""
    with urllib.request.urlopen(url, timeout=5) as response:  # noqa: S310 - a local http URL
        return bytes(response.read())


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return int(probe.getsockname()[1])


class Browser:
    """Headless Chromium driven over the DevTools protocol."""

    def __init__(self, profile: Path) -> None:
        executable = shutil.which('chromium')
        if executable is None:
            pytest.fail("chromium not found (make test installs Debian's chromium package)")
        port = free_port()
        self.process = subprocess.Popen(
            [
                executable,
                '--headless=new',
                '--no-sandbox',
                '--disable-gpu',
                f'--remote-debugging-port={port}',
                f'--user-data-dir={profile}',
                '--window-size=1280,1400',
                'about:blank',
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        deadline = time.monotonic() + TIMEOUT
        while True:
            try:
                pages = [
                    t
                    for t in json.loads(fetch(f'http://127.0.0.1:{port}/json/list'))
                    if t['type'] == 'page'
                ]
                if pages:
                    break
            except OSError:
                pass
            if time.monotonic() > deadline:
                pytest.fail('chromium did not open its DevTools port')
            time.sleep(0.2)
        self.ws = connect(pages[0]['webSocketDebuggerUrl'], max_size=None)
        self._id = 0

    def call(self, method: str, **params: Any) -> dict[str, Any]:
        self._id += 1
        self.ws.send(json.dumps({'id': self._id, 'method': method, 'params': params}))
        while True:
            reply = json.loads(self.ws.recv(timeout=TIMEOUT))
            if reply.get('id') == self._id:
                if 'error' in reply:
                    pytest.fail(f'{method}: {reply["error"]}')
                return reply.get('result', {})

    def evaluate(self, expression: str) -> Any:
        result = self.call('Runtime.evaluate', expression=expression, returnByValue=True)
        return result['result'].get('value')

    def wait(self, condition: Callable[[], bool], what: str) -> None:
        deadline = time.monotonic() + TIMEOUT
        while not condition():
            if time.monotonic() > deadline:
                state = self.evaluate('JSON.stringify(document.body.dataset)')
                pytest.fail(f'the page: no {what} within {TIMEOUT} s ({state})')
            time.sleep(0.2)

    def close(self) -> None:
        self.ws.close()
        self.process.terminate()
        self.process.wait(10)


@pytest.fixture
def browser(tmp_path: Path) -> Iterator[Browser]:
    chromium = Browser(tmp_path / 'chromium')
    yield chromium
    chromium.close()


def replay_node(context: object, data: Path) -> RideReplay:
    return RideReplay(
        context=context,
        parameter_overrides=[
            Parameter('ride', value=str(data / 'winx' / 'winx_ride.json')),
            Parameter('duration', value=60.0),
            Parameter('rate', value=1.0),
        ],
    )


def ride_points(browser: Browser) -> int:
    value = browser.evaluate(
        "(document.getElementById('plot-ride') || {dataset: {}}).dataset.points"
    )
    return int(value or 0)


def test_dashboard_in_a_browser(ros_context, data: Path, browser: Browser, tmp_path: Path) -> None:
    dashboard = DashboardNode(context=ros_context, parameter_overrides=[Parameter('port', value=0)])
    safety = RideSafetyNode(context=ros_context, parameter_overrides=[])
    replay = replay_node(ros_context, data)
    spinner = Spinner(ros_context, [dashboard, safety, replay])
    url = f'http://127.0.0.1:{dashboard.port}/'
    try:
        browser.call('Page.enable')
        browser.call('Page.navigate', url=url)
        browser.wait(lambda: ride_points(browser) > 150, 'ride plot with data')
        # the source's optimum is beyond the envelope at times: the badge turns red, and changes
        browser.wait(lambda: browser.evaluate('document.body.dataset.worst') == '2', 'ERROR state')
        browser.wait(
            lambda: len(browser.evaluate('document.body.dataset.levels').split(',')) > 1,
            'a change of state',
        )
        badge = browser.evaluate("document.getElementById('safety').className")
        assert badge.startswith('level-')
        shot = base64.b64decode(browser.call('Page.captureScreenshot', format='png')['data'])
        (tmp_path / 'dashboard.png').write_bytes(shot)
        assert shot[:8] == b'\x89PNG\r\n\x1a\n'
        # a reload (a browser reconnecting) finds the history again at once
        browser.call('Page.reload')
        browser.wait(lambda: ride_points(browser) > 150, 'history after a reload')
        # the graph restarts: the ride plot starts a new run
        before = ride_points(browser)
        replay.destroy_node()
        replay = replay_node(ros_context, data)
        spinner.add(replay)
        browser.wait(lambda: 0 < ride_points(browser) < before, 'a new run after a restart')
        browser.wait(lambda: ride_points(browser) > 50, 'the new run growing')
    finally:
        spinner.stop()
        replay.destroy_node()
        safety.destroy_node()
        dashboard.destroy_node()


def test_dashboard_serves_only_its_files(ros_context) -> None:
    dashboard = DashboardNode(context=ros_context, parameter_overrides=[Parameter('port', value=0)])
    try:
        base = f'http://127.0.0.1:{dashboard.port}'
        html = fetch(base + '/').decode()
        assert 'http://' not in html  # nothing from the internet
        assert len(fetch(base + '/uPlot.iife.min.js')) > 10_000
        with pytest.raises(urllib.error.HTTPError):
            fetch(base + '/../pyproject.toml')
        assert json.loads(fetch(base + '/state.json'))['level'] is None
    finally:
        dashboard.destroy_node()


def test_dashboard_lets_a_stalled_browser_go(ros_context) -> None:
    dashboard = DashboardNode(context=ros_context, parameter_overrides=[Parameter('port', value=0)])
    try:
        client, _ = dashboard.connect()
        for _ in range(150):  # nobody reads: the node must never wait for this browser
            dashboard._push()
        assert not dashboard.is_connected(client)
    finally:
        dashboard.destroy_node()


def test_dashboard_snapshot_and_updates_never_repeat_a_row() -> None:
    from kinestream.nodes.dashboard import Stream  # noqa: PLC0415

    stream = Stream('ride', 100)
    for k in range(5):
        stream.add(0.01 * k, ['x'], [float(k)])
    first = stream.take()
    for k in range(5, 8):
        stream.add(0.01 * k, ['x'], [float(k)])
    snapshot = stream.snapshot()  # a browser connecting between two pushes
    update = stream.take()
    times = [row[0] for row in snapshot['rows'] + update['rows']]
    assert times == sorted(set(times))
    assert len(times) == 8
    assert first is not None
    stream.add(0.065, ['x'], [9.0])  # a small step back within the run: dropped
    assert stream.take() is None  # nothing new to push
