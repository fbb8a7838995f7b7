"""Start kinestream nodes as processes, watch them, and stop every one of them on the way out.

What ``ros2 launch`` does for a graph of Python nodes, without launch_ros
(not available as wheels): each node runs as ``python -m kinestream.nodes.X
--ros-args -p name:=value ...``; the graph stays on this host
(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) unless the environment or the
caller says otherwise; Ctrl-C (SIGINT) or SIGTERM stops every node started.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Self

import yaml

from kinestream.core.bag.summary import bag_summary
from kinestream.core.graph import DASHBOARD, FOXGLOVE_BRIDGE, RECORDER
from kinestream.nodes.network import DISCOVERY_RANGES, network_environment

if TYPE_CHECKING:
    from argparse import ArgumentParser, Namespace
    from collections.abc import Mapping, Sequence
    from types import TracebackType

    from kinestream.core.graph import Graph, GraphNode

STOP_TIMEOUT = 10.0  # s
GRAPH = 'graph'  # the process of a graph run in one process (--one-process)
PR_SET_PDEATHSIG = 1  # prctl option, <linux/prctl.h>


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
    """The environment of the nodes: this host only unless asked otherwise.

    ``discovery_range`` (else ROS_AUTOMATIC_DISCOVERY_RANGE, else LOCALHOST)
    decides whether the nodes get the loopback-only Fast DDS profile; an open
    graph (SUBNET, SYSTEM_DEFAULT, a Fast DDS profile of the user's) is
    warned about on stderr (:func:`kinestream.nodes.network.network_environment`).
    """
    env, warning = network_environment(os.environ, discovery_range=discovery_range)
    if warning is not None:
        print(f'{Path(sys.argv[0]).name}: warning: {warning}', file=sys.stderr)
    return env


def group_command(parameters_file: Path, nodes: Sequence[GraphNode]) -> list[str]:
    """The command line of ``nodes`` in one process, their parameters in ``parameters_file``."""
    return [
        sys.executable,
        '-m',
        'kinestream.nodes.group',
        *(node.process for node in nodes),
        '--ros-args',
        '--params-file',
        str(parameters_file),
    ]


class _Quoted(str):
    """A string parameter value: single-quoted in YAML, as ``-p`` values are (:func:`ros_value`).

    ROS reads a plain ``y``, ``n``, ``inf`` or ``1e5`` as a bool or a double.
    """

    __slots__ = ()


def _quoted(value: object) -> object:
    if isinstance(value, str):
        return _Quoted(value)
    if isinstance(value, (list, tuple)):
        return [_quoted(v) for v in value]
    return value


class _ParameterDumper(yaml.SafeDumper):  # type: ignore[misc]  # PyYAML has no stubs here
    pass


_ParameterDumper.add_representer(
    _Quoted,
    lambda dumper, value: dumper.represent_scalar('tag:yaml.org,2002:str', value, style="'"),
)


def write_parameters(path: Path, nodes: Sequence[tuple[GraphNode, Mapping[str, object]]]) -> None:
    """A ROS parameters file (``--params-file``) giving each node its parameters by node name."""
    parameters = {
        node.name: {'ros__parameters': {k: _quoted(v) for k, v in values.items()}}
        for node, values in nodes
    }
    with path.open('x') as file:
        yaml.dump(parameters, file, Dumper=_ParameterDumper, sort_keys=False)


class NodeProcesses:
    """The node processes of a graph; a context manager that stops them all on exit."""

    def __init__(self, *, discovery_range: str | None = None) -> None:
        self._env = graph_environment(discovery_range)
        self.processes: dict[str, subprocess.Popen[bytes]] = {}
        self._files: tempfile.TemporaryDirectory[str] | None = None

    def start(self, process: str, parameters: Mapping[str, object]) -> subprocess.Popen[bytes]:
        """Start node module ``kinestream.nodes.<process>``, known by that name here.

        On Linux the node gets SIGTERM if this process dies, even by SIGKILL:
        no node outlives the launch script.
        """
        return self._start(process, node_command(process, parameters))

    def start_group(
        self, name: str, nodes: Sequence[tuple[GraphNode, Mapping[str, object]]]
    ) -> subprocess.Popen[bytes]:
        """Start ``nodes`` (each with its parameters) in one process, known by ``name`` here.

        The parameters go to a ROS parameters file, one section per node name
        (:mod:`kinestream.nodes.group`), kept until the processes are stopped.
        """
        if self._files is None:
            self._files = tempfile.TemporaryDirectory(prefix='kinestream-')
        path = Path(self._files.name) / f'{name}.yaml'
        write_parameters(path, nodes)
        return self._start(name, group_command(path, [node for node, _ in nodes]))

    def _start(self, name: str, command: list[str]) -> subprocess.Popen[bytes]:
        child = subprocess.Popen(
            command,
            env=self._env,
            preexec_fn=_die_with_parent,  # noqa: PLW1509 - it only calls prctl
        )
        self.processes[name] = child
        return child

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
        """Stop one process: SIGTERM, then SIGKILL after a timeout; its exit code.

        A node that runs takes SIGTERM as it takes Ctrl-C (rclpy shuts it down and
        it closes what it holds); one still starting, whose Python has no handler
        yet, ends at once and quietly, where SIGINT would raise KeyboardInterrupt
        in its imports and print a traceback after the error that stopped the graph.
        """
        process = self.processes[name]
        if process.poll() is None:
            process.send_signal(signal.SIGTERM)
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
        if self._files is not None:
            self._files.cleanup()


def node_processes(parent: int) -> dict[int, str]:
    """The node module (``kinestream.nodes.X``) of each child process of ``parent``, by pid."""
    found = {}
    for stat in Path('/proc').glob('[0-9]*/stat'):
        try:
            ppid = int(stat.read_text().rsplit(')', 1)[1].split()[1])
            command = (stat.parent / 'cmdline').read_bytes().split(b'\0')
        except (OSError, IndexError):
            continue
        if ppid == parent and b'-m' in command:
            found[int(stat.parent.name)] = command[command.index(b'-m') + 1].decode()
    return found


def _die_with_parent() -> None:
    """In the child, before exec: ask Linux to send SIGTERM when the parent dies."""
    if sys.platform.startswith('linux'):
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


def _raise_interrupt(*_: object) -> None:
    raise KeyboardInterrupt


def _port_option(parser: ArgumentParser, flag: str, port: int, text: str) -> None:
    """An option that starts a server: off by default, ``port`` when given bare."""
    parser.add_argument(flag, type=int, nargs='?', const=port, default=0, metavar='PORT', help=text)


def add_stream_arguments(parser: ArgumentParser, *, rate_help: str) -> None:
    """The options every streaming launch script shares: rate, loop, record, summary, range."""
    parser.add_argument('--rate', type=float, default=1.0, help=rate_help)
    parser.add_argument('--loop', action='store_true', help='again and again (no --record)')
    parser.add_argument('--record', default='', help='record into this new bag directory')
    parser.add_argument(
        '--max-bag-size', type=int, default=0, help='bytes per MCAP file (0: one file)'
    )
    parser.add_argument('--summary', action='store_true', help='print what was recorded')
    _port_option(
        parser,
        '--foxglove',
        8765,
        'serve every topic live to Foxglove on ws://HOST:PORT (8765; layouts/*.json)',
    )
    parser.add_argument(
        '--foxglove-host', default='127.0.0.1', help='the Foxglove server address (this host)'
    )
    _port_option(
        parser, '--dashboard', 8080, 'live plots in any browser on http://127.0.0.1:PORT/ (8080)'
    )
    parser.add_argument(
        '--one-process',
        action='store_true',
        help="the graph's nodes and recorder in one process, one executor (the servers apart)",
    )
    parser.add_argument(
        '--discovery-range',
        choices=DISCOVERY_RANGES,
        default=None,
        help='ROS_AUTOMATIC_DISCOVERY_RANGE (default: the environment, else LOCALHOST)',
    )


def parse_stream_arguments(parser: ArgumentParser, argv: list[str] | None) -> Namespace:
    """Parse the command line; --loop with --record is refused."""
    args = parser.parse_args(argv)
    if args.loop and args.record:
        parser.error('--loop and --record: a loop never finishes its recording')
    return args


def run_stream_graph(
    args: Namespace,
    *,
    graph: Graph,
    parameters: Mapping[str, object],
    nodes: Mapping[str, Mapping[str, object]] | None = None,
) -> int:
    """Run the streamer of ``graph`` (``replay``, ``player``) and its nodes, and a recorder.

    The recorder, with ``args.record``, takes what :meth:`Graph.recorded` says,
    on the streamer's status and :meth:`Graph.finish_derived`: the graph is done
    when it has every message the streamer reports and has closed the bag;
    without a recording, when the streamer finishes. ``parameters``: the
    streamer's; ``nodes``: those of the graph's other nodes (process: parameters).
    Each node waits, before it publishes, for the nodes of the graph that take
    its topics, by name (:meth:`Graph.wait_nodes`); the streamer for those of
    every node too (:meth:`Graph.wait_graph`), and for their gates to have
    opened (:meth:`Graph.wait_ready`). With ``args.one_process``
    the recorder, the nodes and the streamer share one process and one
    executor (:mod:`kinestream.nodes.group`); the dashboard and the Foxglove
    bridge keep their own. Returns the exit code (130 on Ctrl-C) and prints
    the bag summary when asked.

    Raises:
        ValueError: ``nodes`` names a process the graph does not have.

    """
    members = graph_members(args, graph=graph, parameters=parameters, nodes=nodes)
    with NodeProcesses(discovery_range=args.discovery_range) as processes:
        try:
            code = processes.finish(main=_start_graph(processes, args, members))
        except KeyboardInterrupt:
            return 130
    if code == 0 and args.record and args.summary:
        print(bag_summary(args.record))
    return code


def graph_members(
    args: Namespace,
    *,
    graph: Graph,
    parameters: Mapping[str, object],
    nodes: Mapping[str, Mapping[str, object]] | None = None,
) -> list[tuple[GraphNode, Mapping[str, object]]]:
    """The nodes of ``graph`` with their parameters: the recorder first, the streamer last.

    Raises:
        ValueError: ``nodes`` names a process the graph does not have.

    """
    given = dict(nodes or {})
    unknown = set(given) - {n.process for n in graph.nodes}
    if unknown:
        msg = f'parameters of {", ".join(sorted(unknown))}: no such node in the graph'
        raise ValueError(msg)
    recorded = graph.with_recorder() if args.record else graph

    def waits(process: str) -> dict[str, object]:
        entries = recorded.wait_nodes(process)
        return {'wait_nodes': entries} if entries else {}

    members: list[tuple[GraphNode, Mapping[str, object]]] = []
    if args.record:
        derived = graph.finish_derived()
        recorder = {
            'output': args.record,
            'finish_on_status': graph.status.name,
            'max_bag_size': args.max_bag_size,
            'topics': [t.name for t in graph.recorded()],
            **({'finish_derived': derived} if derived else {}),
        }
        members.append((RECORDER, recorder))
    members += [
        (node, {**given.get(node.process, {}), **waits(node.process)}) for node in graph.nodes
    ]
    downstream, gated = recorded.wait_graph(), recorded.wait_ready()
    streamer = {
        **parameters,
        **waits(graph.streamer.process),
        **({'wait_graph': downstream} if downstream else {}),
        **({'wait_ready': gated} if gated else {}),
        'rate': args.rate,
        'loop': args.loop,
        'exit_on_finish': not args.record and not args.loop,
    }
    members.append((graph.streamer, streamer))
    return members


def _start_graph(
    processes: NodeProcesses,
    args: Namespace,
    members: list[tuple[GraphNode, Mapping[str, object]]],
) -> str:
    """Start the graph's processes, the streamer last; the one whose end is the graph's."""
    if args.dashboard:
        processes.start(DASHBOARD.process, {'port': args.dashboard})
    if args.foxglove:
        processes.start(
            FOXGLOVE_BRIDGE.process, {'host': args.foxglove_host, 'port': args.foxglove}
        )
    if args.one_process:
        processes.start_group(GRAPH, members)
        return GRAPH
    for node, values in members[:-1]:
        processes.start(node.process, values)
    streamer, values = members[-1]
    processes.start(streamer.process, values)
    return RECORDER.process if args.record else streamer.process
