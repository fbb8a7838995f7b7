"""Publishers that hold their messages until enough subscribers have matched.

A node in the middle of a graph (inverse kinematics, inverse dynamics) may
start publishing before the nodes downstream have subscribed; with
``wait_for_subscribers`` N, its messages are queued, in order, until its
primary publisher (the first) has N subscribers and each other one at least
one (or ``timeout`` s have passed, after which they go out anyway, with a warning).
"""

from __future__ import annotations

import time
from collections import deque
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rclpy.node import Node
    from rclpy.publisher import Publisher

POLL_PERIOD = 0.02  # s


class SubscriberGate:
    """Queue of (publisher, message) released once every publisher has ``wanted`` subscribers."""

    def __init__(
        self, node: Node, publishers: list[Publisher[Any]], *, wanted: int, timeout: float
    ) -> None:
        self._node = node
        self._publishers = publishers
        self._wanted = wanted
        self._deadline = time.monotonic() + timeout
        self._open = wanted <= 0
        self._queue: deque[tuple[Publisher[Any], Any]] = deque()
        if not self._open:
            self._timer = node.create_timer(POLL_PERIOD, self._check)

    def publish(self, publisher: Publisher[Any], message: Any) -> None:  # noqa: ANN401 - any message
        """Publish now if the gate is open, else queue."""
        if self._open:
            publisher.publish(message)
        else:
            self._queue.append((publisher, message))

    def _check(self) -> None:
        primary, *others = self._publishers
        ready = primary.get_subscription_count() >= self._wanted and all(
            p.get_subscription_count() >= 1 for p in others
        )
        if not ready and time.monotonic() < self._deadline:
            return
        if not ready:
            names = ', '.join(p.topic_name for p in self._publishers)
            self._node.get_logger().warning(
                f'{names}: fewer than {self._wanted} subscribers; publishing anyway'
            )
        self._open = True
        self._timer.cancel()
        while self._queue:
            publisher, message = self._queue.popleft()
            publisher.publish(message)
