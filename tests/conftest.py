"""Shared fixtures: the data directory, a private ROS domain, ROS contexts, and deadlines."""

from __future__ import annotations

import csv
import json
import os
import random
import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator

# One ROS domain for this test run, set before any node exists; the graph stays on this host.
# The suite runs on pytest-xdist's workers (pyproject.toml): each worker takes a domain of its
# own, the run's base one plus its number, so that no two workers' graphs meet.
if 'PYTEST_XDIST_WORKER' in os.environ:
    WORKER = int(os.environ['PYTEST_XDIST_WORKER'].removeprefix('gw'))
    BASE = random.Random(os.environ['PYTEST_XDIST_TESTRUNUID']).randrange(100)  # noqa: S311
    os.environ['ROS_DOMAIN_ID'] = str(1 + (BASE + WORKER) % 100)
else:
    os.environ.setdefault(
        'ROS_DOMAIN_ID',
        str(random.Random(os.getpid() ^ time.time_ns()).randrange(1, 100)),  # noqa: S311
    )
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

DATA = Path(
    os.environ.get('KINESTREAM_DATA', Path(__file__).parents[1] / '..' / 'shared' / 'data')
).resolve()
DEMO_C3D = DATA / 'custom' / 'ChgtDirection04.c3d'


@pytest.fixture(scope='session')
def data() -> Path:
    """The shared data directory (read-only)."""
    if not DATA.is_dir():
        pytest.fail(f'{DATA}: shared data directory not found (set KINESTREAM_DATA)')
    return DATA


@pytest.fixture(scope='session')
def winx(data: Path) -> object:
    """The WINX ride of ../shared/data/winx, in SI (kinestream.core.ride.parameters.Winx)."""
    from kinestream.core.ride.parameters import load_winx  # noqa: PLC0415

    return load_winx(data / 'winx' / 'winx_ride.json')


def csv_table(path: Path) -> tuple[list[str], np.ndarray]:
    """A reference table (CSV of floats under one header row): its header and (rows, columns)."""
    with path.open() as stream:
        rows = list(csv.reader(stream))
    return rows[0], np.array(rows[1:], dtype=np.float64)


def run_script(script: str, *args: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    """Run ``launch_scripts/<script>`` as a user does (``python -m kinestream.launch.X``)."""
    return subprocess.run(
        [sys.executable, '-m', f'kinestream.launch.{Path(script).stem}', *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def wait_for(condition: Callable[[], bool], timeout: float, what: str, poll: float = 0.005) -> None:
    """Wait until ``condition()`` holds, failing the test after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            pytest.fail(f'timed out after {timeout} s waiting for {what}')
        time.sleep(poll)


@pytest.fixture
def ros_context() -> Iterator[object]:
    """A private rclpy Context, shut down after the test."""
    import rclpy  # noqa: PLC0415 - core tests run without ROS
    from rclpy.context import Context  # noqa: PLC0415

    context = Context()
    rclpy.init(context=context)
    yield context
    rclpy.try_shutdown(context=context)


class Spinner:
    """An EventsExecutor spun on a thread of its own until ``stop()`` (nodes can be added live)."""

    def __init__(self, context: object, nodes: list[object]) -> None:
        import threading  # noqa: PLC0415

        from rclpy.experimental import EventsExecutor  # noqa: PLC0415

        self.executor = EventsExecutor(context=context)
        for node in nodes:
            self.executor.add_node(node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def add(self, node: object) -> None:
        self.executor.add_node(node)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(10)


# the full envelope's optimum found by differential evolution (bench/ride.py): within it
GENTLE = {
    'alpha_s': 0.2629,
    'omega_s': 1.7463,
    'omega_1': 1.416,
    'omega_5': 0.1463,
    'omega_6': 3.6377,
}


def gentle_ride(tmp_path: Path, *args: str) -> subprocess.Popen[str]:
    """``python -m kinestream.launch.ride`` along :data:`GENTLE`, started (stdout, stderr piped)."""
    params = tmp_path / 'gentle.json'
    params.write_text(json.dumps(GENTLE))
    command = [sys.executable, '-m', 'kinestream.launch.ride', '--params', str(params), *args]
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def decoded(bag: Path, topic: str) -> list[Any]:
    """Every message of ``topic`` in the bag, decoded by mcap-ros2 (not the project's reader)."""
    from mcap.reader import make_reader  # noqa: PLC0415
    from mcap_ros2.decoder import DecoderFactory  # noqa: PLC0415

    messages = []
    for path in sorted(bag.glob('*.mcap')):
        with path.open('rb') as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            messages += [m for _, _, _, m in reader.iter_decoded_messages(topics=[topic])]
    return messages
