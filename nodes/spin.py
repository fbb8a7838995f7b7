"""Running a node until it is shut down or done, with a clear error for bad parameters."""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, TypeVar

import rclpy
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.experimental.events_executor import EventsExecutor

from kinestream.core.errors import KinestreamError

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
) -> int:
    """Create the node and spin it until SIGINT, SIGTERM or ``done(node)``.

    The default executor is rclpy's EventsExecutor: it hands each message to
    its callback as it comes, several times faster than the wait-set executors.

    ``finish(node)`` runs before the node is destroyed and gives the exit
    code (0 without it); 1 when the node cannot be created (the message names
    the parameter or file at fault).
    """
    rclpy.init(args=args)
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
        while rclpy.ok() and not (done is not None and done(node)):
            spinner.spin_once(timeout_sec=SPIN_PERIOD)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if finish is not None:
            code = finish(node)
        node.destroy_node()
        rclpy.try_shutdown()
    return code
