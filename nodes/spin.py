"""Running a node until it is shut down or done, with a clear error for bad parameters.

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
from typing import TYPE_CHECKING, TypeVar

import rclpy
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.signals import SignalHandlerOptions

from kinestream.core.errors import KinestreamError
from kinestream.nodes.network import network_environment

if TYPE_CHECKING:
    from collections.abc import Callable

    from rclpy.node import Node

N = TypeVar('N', bound='Node')
SPIN_PERIOD = 0.1  # s between looks at ``done``


def run_node(
    factory: Callable[[], N],
    name: str,
    args: list[str] | None,
    *,
    executor: Callable[[], Executor] = EventsExecutor,
    done: Callable[[N], bool] | None = None,
    finish: Callable[[N], int] | None = None,
    stopping: Callable[[N], None] | None = None,
) -> int:
    """Create the node and spin it until SIGINT, SIGTERM or ``done(node)``.

    The default executor is rclpy's EventsExecutor: it hands each message to
    its callback as it comes, several times faster than the wait-set executors.

    SIGINT and SIGTERM only ask the spinning loop to stop (within
    :data:`SPIN_PERIOD`): rclpy's own signal handlers, which shut the context
    down at once, are not installed, so no callback is cut short and the
    executor never waits on a context shut down under it (an RCLError, exit
    1, when the signal came between its check and its wait).
    ``stopping(node)`` then runs while the node can still publish: its last
    word, before it goes.
    ``finish(node)`` runs before the node is destroyed and gives the exit
    code (0 without it); 1 when the node cannot be created (the message names
    the parameter or file at fault).
    """
    environment, warning = network_environment(os.environ)
    os.environ.update(environment)
    if warning is not None:
        print(f'{name}: warning: {warning}', file=sys.stderr)
    asked = threading.Event()  # a signal asked the node to stop
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    for number in (signal.SIGINT, signal.SIGTERM):
        signal.signal(number, lambda *_: asked.set())
    try:
        node = factory()
    except (KinestreamError, ValueError) as err:
        print(f'{name}: {err}', file=sys.stderr)
        rclpy.try_shutdown()
        return 1
    spinner = executor()
    spinner.add_node(node)
    code = 0
    try:
        while rclpy.ok() and not asked.is_set() and not (done is not None and done(node)):
            spinner.spin_once(timeout_sec=SPIN_PERIOD)
        if stopping is not None and asked.is_set():
            stopping(node)
    except ExternalShutdownException:
        pass
    finally:
        if finish is not None:
            code = finish(node)
        node.destroy_node()
        rclpy.try_shutdown()
    return code
