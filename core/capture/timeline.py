"""The capture timeline: replay pacing on the wall clock, ROS stamps to and from seconds."""

from __future__ import annotations

import math
from typing import Protocol


class Schedule:
    """Map timeline time (s) to monotonic wall-clock time (s) at a replay rate.

    ``rate`` 1.0 replays in real time, 2.0 twice as fast; 0.0 means as fast as
    possible, so every item is due at once. ``restart`` anchors the schedule,
    at the start and after a pause or a seek.
    """

    def __init__(self, rate: float) -> None:
        if not (math.isfinite(rate) and rate >= 0.0):
            msg = f'rate {rate}: must be a finite number >= 0 (0 as fast as possible)'
            raise ValueError(msg)
        self.rate = rate
        self._timeline_origin = 0.0
        self._wall_origin = 0.0

    def restart(self, timeline_time: float, wall_time: float) -> None:
        """Make ``timeline_time`` due at ``wall_time``."""
        self._timeline_origin = timeline_time
        self._wall_origin = wall_time

    def due(self, timeline_time: float) -> float:
        """Wall-clock time at which ``timeline_time`` is due (-inf at rate 0)."""
        if self.rate == 0.0:
            return -math.inf
        return self._wall_origin + (timeline_time - self._timeline_origin) / self.rate


NS = 1_000_000_000


def to_ns(seconds: float) -> int:
    """Seconds on a timeline as integer nanoseconds (rounded)."""
    return round(seconds * NS)


def sec_nanosec(seconds: float) -> tuple[int, int]:
    """(sec, nanosec) of a ROS time at ``seconds``, nanosec in [0, 1e9)."""
    return divmod(to_ns(seconds), NS)


class _Time(Protocol):
    """A builtin_interfaces/Time: ``sec`` s and ``nanosec`` ns after it."""

    @property
    def sec(self) -> int: ...

    @property
    def nanosec(self) -> int: ...


class Stamped(Protocol):
    """A std_msgs/Header, as rclpy builds it or a bag reader decodes it: its ``stamp``."""

    @property
    def stamp(self) -> _Time:
        """The time the header stamps."""


def stamp_seconds(header: Stamped) -> float:
    """Seconds of a header's stamp (the reader of every stamp: nodes, bags, reports)."""
    return float(header.stamp.sec + header.stamp.nanosec * 1e-9)
