"""Running nodes until shut down or done, with a clear error for bad parameters.

Before rclpy starts, the process's environment decides who can reach the
graph (:mod:`kinestream.nodes.network`): a node run alone stays on this host
(the loopback-only Fast DDS profile) unless ROS_AUTOMATIC_DISCOVERY_RANGE
says otherwise, which is warned about; the node processes of a launch
script inherit its decision.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import rclpy
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.signals import SignalHandlerOptions

from kinestream.core.errors import KinestreamError
from kinestream.nodes.network import network_environment

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from rclpy.node import Node

SPIN_PERIOD = 0.1  # s between looks at ``done``
DRAIN = 0.5  # s the nodes of one process spin on once one is done, and after their last words


@dataclass(frozen=True)
class NodeRun:
    """How a node module's node runs: what makes it, and what it does at the end.

    Attributes:
        factory: makes the node (its parameters from the process's arguments).
        name: its ROS node name, also the prefix of its errors on stderr.
        executor: what spins it when it runs alone in its process.
        done: whether it has done its job (the process may end).
        finish: runs before it is destroyed; its exit code.
        stopping: its last word, while it can still publish, when it is asked to stop.

    """

    factory: Callable[[], Any]
    name: str
    executor: Callable[[], Executor] = EventsExecutor
    done: Callable[[Any], bool] | None = None
    finish: Callable[[Any], int] | None = None
    stopping: Callable[[Any], None] | None = None


def run_nodes(runs: Sequence[NodeRun], args: list[str] | None) -> int:
    """Create the nodes and spin them in this process until SIGINT, SIGTERM or one is done.

    One node is spun by its own executor; several share one EventsExecutor,
    rclpy's fastest: it hands each message to its callback as it comes,
    several times faster than the wait-set executors, and the nodes of one
    process exchange messages without leaving it (Fast DDS's intra-process
    delivery).

    SIGINT and SIGTERM only ask the spinning loop to stop (within
    :data:`SPIN_PERIOD`): rclpy's own signal handlers, which shut the context
    down at once, are not installed, so no callback is cut short and the
    executor never waits on a context shut down under it (an RCLError, exit
    1, when the signal came between its check and its wait).
    Each node not done then says its last word (``stopping``), as it does when
    a launch script stops it once the graph's main node is done;
    ``finish`` runs for each before the nodes are destroyed and gives the exit
    code (the largest; 0 without any). The exit code is 1 when a node cannot
    be created (the message names the node and the parameter or file at fault).
    """
    label = '+'.join(run.name for run in runs)
    environment, warning = network_environment(os.environ)
    os.environ.update(environment)
    if warning is not None:
        print(f'{label}: warning: {warning}', file=sys.stderr)
    asked = threading.Event()  # a signal asked the nodes to stop
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    for number in (signal.SIGINT, signal.SIGTERM):
        signal.signal(number, lambda *_: asked.set())
    nodes: list[Node] = []
    try:
        nodes.extend(run.factory() for run in runs)
    except (KinestreamError, ValueError) as err:
        print(f'{runs[len(nodes)].name}: {err}', file=sys.stderr)
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
        return 1
    members = list(zip(runs, nodes, strict=True))
    code = 0
    try:
        _spin(members, asked)
    except ExternalShutdownException:
        pass
    finally:
        for run, node in members:
            if run.finish is not None:
                code = max(code, run.finish(node))
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


def _done(run: NodeRun, node: Node) -> bool:
    return run.done is not None and run.done(node)


def _spin(members: list[tuple[NodeRun, Node]], asked: threading.Event) -> None:
    """Spin until asked, shut down or one node done; then the last word of those not done."""
    spinner = members[0][0].executor() if len(members) == 1 else EventsExecutor()
    for _, node in members:
        spinner.add_node(node)
    try:
        _spin_until_asked(spinner, members, asked)
    finally:
        # before the nodes are destroyed, also when _spin fails (rclpy's own tests' order)
        spinner.shutdown()


def _spin_until_asked(
    spinner: Executor, members: list[tuple[NodeRun, Node]], asked: threading.Event
) -> None:
    while rclpy.ok() and not asked.is_set() and not any(_done(*m) for m in members):
        spinner.spin_once(timeout_sec=SPIN_PERIOD)
    if rclpy.ok():
        several = len(members) > 1
        if several:  # the others take what is on its way (a last status, the last samples)
            _drain(spinner)
        for run, node in members:
            if run.stopping is not None and (asked.is_set() or not _done(run, node)):
                run.stopping(node)
        if several:  # and the last words (a recorder in the process records them)
            _drain(spinner)


def _drain(spinner: Executor) -> None:
    """Spin :data:`DRAIN` s more, for what the nodes of one process send each other."""
    deadline = time.monotonic() + DRAIN
    while rclpy.ok() and time.monotonic() < deadline:
        spinner.spin_once(timeout_sec=DRAIN / 10)
