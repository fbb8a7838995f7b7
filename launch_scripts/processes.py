"""Start kinestream nodes as processes, watch them, and stop every one of them on the way out.

What ``ros2 launch`` does for a graph of Python nodes, without launch_ros
(not available as wheels): each node runs as ``python -m kinestream.nodes.X
--ros-args -p name:=value ...``; the graph stays on this host
(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) unless the environment or the
caller says otherwise; Ctrl-C (SIGINT) or SIGTERM stops every node started.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Self

if TYPE_CHECKING:
    from collections.abc import Mapping
    from types import TracebackType

DISCOVERY_RANGES = ('LOCALHOST', 'SUBNET', 'OFF', 'SYSTEM_DEFAULT')
STOP_TIMEOUT = 10.0  # s


def ros_value(value: object) -> str:
    """A parameter value as ``--ros-args -p`` reads it (YAML; floats keep their point)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):  # YAML single-quoted: always a string, even '' or 'true'
        return "'" + value.replace("'", "''") + "'"
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(ros_value(v) for v in value) + ']'
    return str(value)


def node_command(module: str, parameters: Mapping[str, object]) -> list[str]:
    """The command line of node module ``kinestream.nodes.<module>`` with its parameters."""
    command = [sys.executable, '-m', f'kinestream.nodes.{module}', '--ros-args']
    for name, value in parameters.items():
        command += ['-p', f'{name}:={ros_value(value)}']
    return command


def graph_environment(discovery_range: str | None = None) -> dict[str, str]:
    """The environment of the nodes: this host only unless asked otherwise."""
    env = dict(os.environ)
    if discovery_range is not None:
        if discovery_range not in DISCOVERY_RANGES:
            known = ', '.join(DISCOVERY_RANGES)
            msg = f'discovery range {discovery_range!r}: expected one of {known}'
            raise ValueError(msg)
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = discovery_range
    else:
        env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return env


class NodeProcesses:
    """The node processes of a graph; a context manager that stops them all on exit."""

    def __init__(self, *, discovery_range: str | None = None) -> None:
        self._env = graph_environment(discovery_range)
        self.processes: dict[str, subprocess.Popen[bytes]] = {}

    def start(
        self, name: str, module: str, parameters: Mapping[str, object]
    ) -> subprocess.Popen[bytes]:
        """Start node module ``kinestream.nodes.<module>`` as process ``name``."""
        process = subprocess.Popen(node_command(module, parameters), env=self._env)
        self.processes[name] = process
        return process

    def wait_any(self, names: list[str] | None = None, *, poll: float = 0.05) -> tuple[str, int]:
        """Wait until one of the processes ``names`` (default all) exits: its name and exit code."""
        watched = names or list(self.processes)
        while True:
            for name in watched:
                code = self.processes[name].poll()
                if code is not None:
                    return name, code
            time.sleep(poll)

    def finish(self, *, main: str) -> int:
        """Wait until process ``main`` is done, then stop the others; 0 if all went well.

        Any other process exiting first is a failure: its exit code is returned
        (1 if it exited with 0) and every process is stopped.
        """
        name, code = self.wait_any()
        if name == main and code == 0:
            for other in self.processes:
                if other != main:
                    code = max(code, self.stop(other))
            return code
        print(f'{Path(sys.argv[0]).name}: {name} exited with {code}', file=sys.stderr)
        return code or 1

    def stop(self, name: str) -> int:
        """Stop one process: SIGINT, then SIGKILL after a timeout; its exit code."""
        process = self.processes[name]
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
            try:
                process.wait(STOP_TIMEOUT)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        return int(process.returncode)

    def stop_all(self) -> None:
        """Stop every process, the last started first."""
        for name in reversed(list(self.processes)):
            self.stop(name)

    def __enter__(self) -> Self:
        signal.signal(signal.SIGTERM, _raise_interrupt)
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        with contextlib.suppress(KeyboardInterrupt):
            self.stop_all()


def _raise_interrupt(*_: object) -> None:
    raise KeyboardInterrupt
