"""Kinematic frames paired with their joint torques by stamp, as two streams bring them.

Both streams come in the replay's order, each stamp once per pass, the
torques of a frame after or before its kinematics. A frame is paired with
the oldest waiting frame of the other stream that has its stamp (in integer
nanoseconds); what came before that partner will never get its own:
kinematics are let go, torques dropped and counted (their kinematics never
came). A stamp the replay repeats (a loop, a seek back) pairs in order, pass
with pass. A consumer slower than a rate-0 replay only makes frames wait, it
loses none of them; at most :data:`PENDING` frames wait per stream (memory).
"""

from __future__ import annotations

from collections import deque
from typing import Generic, NamedTuple, TypeVar

from kinestream.core.capture.timeline import to_ns

PENDING = 100_000  # unpaired frames kept per stream at most (memory)
K = TypeVar('K')  # the caller's kinematic frame
T = TypeVar('T')  # the caller's torque frame
M = TypeVar('M')  # a frame of either stream


class Pair(NamedTuple, Generic[K, T]):
    """A kinematic frame and the torques of the same stamp, to solve together."""

    kinematics: K
    torques: T


class StampPairing(Generic[K, T]):
    """Pairs kinematic and torque frames of equal stamps (see the module docstring).

    Attributes:
        dropped: torque frames dropped so far: their kinematics never came (or
            they were refused, :meth:`refuse`).

    """

    def __init__(self) -> None:
        # each stream's frames still without their partner, oldest first, with their stamps (ns)
        self._kinematics: deque[tuple[int, K]] = deque()
        self._torques: deque[tuple[int, T]] = deque()
        self.dropped = 0

    @property
    def waiting(self) -> tuple[int, int]:
        """Kinematic and torque frames waiting for their partner."""
        return len(self._kinematics), len(self._torques)

    def add_kinematics(self, stamp: float, frame: K) -> Pair[K, T] | None:
        """A kinematic frame at ``stamp`` s; its pair if its torques came already."""
        ns = to_ns(stamp)
        torques = self._partner(self._torques, ns)
        if torques is None:
            self._kinematics.append((ns, frame))
            if len(self._kinematics) > PENDING:
                self._kinematics.popleft()
            return None
        self._kinematics.clear()  # older, and their torques never came: let go
        return Pair(frame, torques)

    def add_torques(self, stamp: float, frame: T) -> Pair[K, T] | None:
        """A torque frame at ``stamp`` s; its pair if its kinematics came already."""
        ns = to_ns(stamp)
        kinematics = self._partner(self._kinematics, ns)
        if kinematics is None:
            self._torques.append((ns, frame))
            if len(self._torques) > PENDING:
                self._drop(1)
            return None
        self._drop(len(self._torques))  # older, and their kinematics never came
        return Pair(kinematics, frame)

    def refuse(self) -> None:
        """Count a torque frame the caller refused (not of its model) as dropped."""
        self.dropped += 1

    def _partner(self, waiting: deque[tuple[int, M]], ns: int) -> M | None:
        """The oldest frame of ``waiting`` stamped ``ns``, taken, with those before it."""
        match = next((k for k, (s, _) in enumerate(waiting) if s == ns), None)
        if match is None:
            return None
        if waiting is self._torques:
            self._drop(match)
        else:
            for _ in range(match):
                waiting.popleft()
        return waiting.popleft()[1]

    def _drop(self, count: int) -> None:
        """Drop the ``count`` oldest torques still waiting: their kinematics never came."""
        for _ in range(count):
            self._torques.popleft()
            self.dropped += 1
