"""Running a node until it is shut down, with a clear error for bad parameters."""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

from kinestream.core.errors import KinestreamError

if TYPE_CHECKING:
    from collections.abc import Callable

    from rclpy.node import Node


def run_node(factory: Callable[[], Node], name: str, args: list[str] | None) -> int:
    """Create the node and spin it until SIGINT or SIGTERM; 1 when it cannot be created."""
    rclpy.init(args=args)
    try:
        node = factory()
    except (KinestreamError, ValueError) as err:
        print(f'{name}: {err}', file=sys.stderr)
        rclpy.try_shutdown()
        return 1
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
