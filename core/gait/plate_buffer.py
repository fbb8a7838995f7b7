"""Force-plate samples buffered for streamed kinematic frames: when a frame's plates are complete.

Kinematic frames and plate frames come on two streams. Each kinematic frame
is matched by stamp to the plate samples around it (linear interpolation:
the frame is ready as soon as the sample after it has come). A frame waits
for the plate data that covers its time, unless the plates have stopped: a
plate frame without samples more than :data:`STOPPED_PERIODS` sample periods
after the last sample says so (a gap that long in the data counts as their
end, where the offline tools interpolate across it). When the plate stream
is silent for ``timeout`` s while a frame has waited as long, the frame is
released without ground reactions (on the caller's ``stale`` check).

A replay that loops or seeks back starts a new pass: stamps that go back (on
either stream; a repeated one too) start the next pass of that stream, and
each pass of the kinematics gets the plates of the same pass, as the first
did. Plate samples are kept only for the passes and times frames still need
(:data:`PLATE_HISTORY` s at most), so memory stays bounded however long a
loop runs.

The buffer reads no clock: the wall-clock (monotonic) times, s, come with
the messages and checks.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Generic, NamedTuple, TypeVar

import numpy as np

from kinestream.core.gait.plates import PlateSamples

if TYPE_CHECKING:
    from collections.abc import Sequence

    import numpy.typing as npt

    FloatArray = npt.NDArray[np.float64]

PLATE_HISTORY = 120.0  # s of plate samples kept at most (all passes) ahead of the frames to solve
NEAR = 0.05  # s: plate frames this close to a kinematic frame are merged to interpolate at it
STOPPED_PERIODS = 1.5  # sample periods without a sample after which the plates stopped
F = TypeVar('F')  # the caller's kinematic frame


@dataclass(slots=True)
class PlatePass:
    """The plate frames of one pass over the replay's timeline (a loop or seek back: the next).

    Attributes:
        first: stamp of the pass's first plate frame, s.
        plates: each plate's frames of samples, oldest first, as far back as frames need them.
        last_stamp: stamp of its newest plate frame, s.
        last_sample: time of its newest sample, s.
        end: every sample of the pass up to this time has come, s (infinite once the
            next pass began: nothing more of this one will come).

    """

    first: float
    plates: dict[str, deque[PlateSamples]] = field(default_factory=dict)
    last_stamp: float = -np.inf
    last_sample: float = -np.inf
    end: float = -np.inf

    @property
    def frames(self) -> int:
        """Plate frames held (one per plate and message)."""
        return sum(len(history) for history in self.plates.values())

    @property
    def span(self) -> float:
        """Time from the oldest sample held to the newest, s (0 with none)."""
        held = [h for h in self.plates.values() if h]
        if not held:
            return 0.0
        return float(max(h[-1].times[-1] for h in held) - min(h[0].times[0] for h in held))

    def forget_before(self, t: float) -> None:
        """Let go of the plate frames that end before ``t`` s (the newest of each plate kept)."""
        for history in self.plates.values():
            while len(history) > 1 and history[0].times[-1] < t:
                history.popleft()

    def around(self, t: float) -> list[PlateSamples]:
        """Each plate's frames within :data:`NEAR` of ``t`` s merged: enough to interpolate at it.

        Plates without a frame that close are left out.
        """
        merged = []
        for name, history in self.plates.items():
            parts = [p for p in history if p.times[-1] >= t - NEAR and p.times[0] <= t + NEAR]
            if parts:
                merged.append(
                    PlateSamples(
                        name=name,
                        times=np.concatenate([p.times for p in parts]),
                        force=np.concatenate([p.force for p in parts]),
                        moment=np.concatenate([p.moment for p in parts]),
                        point=parts[-1].point,
                        cop=np.concatenate([p.cop for p in parts if p.cop is not None]),
                        free_moment=np.concatenate(
                            [p.free_moment for p in parts if p.free_moment is not None]
                        ),
                    )
                )
        return merged


class PassStart(NamedTuple):
    """A stream's stamps went back: its next pass began.

    Attributes:
        previous: the stamp before, s.
        stamp: the stamp that went back, s.
        number: the new pass's number, from 1.

    """

    previous: float
    stamp: float
    number: int


class Realigned(NamedTuple):
    """The kinematics and plates were counted a pass apart (a join of a running loop): set right.

    Attributes:
        stamp: the kinematic frame that showed it, s.

    """

    stamp: float


class Release(NamedTuple, Generic[F]):
    """A kinematic frame to solve now, with the plate samples around its time.

    Attributes:
        stamp: the frame's stamp, s.
        frame: the frame, as it was added.
        covered: its plates are complete (the plates' pass reached its time, or left it);
            false: released without plates, the plate stream having fallen silent.
        plates: each plate's samples within :data:`NEAR` of ``stamp`` (empty if not covered,
            or with no plates held for it).

    """

    stamp: float
    frame: F
    covered: bool
    plates: list[PlateSamples]


class _Waiting(NamedTuple, Generic[F]):
    stamp: float
    frame: F
    arrival: float  # wall clock, s
    kinematic_pass: int


class PlateBuffer(Generic[F]):
    """Kinematic frames held until the plate samples at their time have come (module docstring).

    Feed it with :meth:`add_plates` and :meth:`add_frame`, then take the frames
    to solve, in order, with :meth:`release` until it returns None.

    Args:
        timeout: s of plate-stream silence (and of a frame's wait) after which a stale
            check releases the frame without plates.
        plates: false: no plate stream at all; every frame is released at once.
        wall: wall clock at the start, s (plate silence counts from it until plates come).

    """

    def __init__(self, *, timeout: float, plates: bool = True, wall: float) -> None:
        self.timeout = float(timeout)
        self.use_plates = plates
        self._pending: deque[_Waiting[F]] = deque()
        self._last_kinematics = -np.inf  # the newest kinematic stamp: one not after it, a new pass
        self._kinematic_pass = 0
        self._passes: dict[int, PlatePass] = {}  # the plate passes held, by number
        self._plate_pass = -1  # the number of the plate stream's pass (-1: no plates yet)
        self._offset = 0  # kinematic pass k takes the plates of pass k + offset
        self._last_plate_wall = wall

    @property
    def plate_frames_held(self) -> int:
        """Plate frames held for the frames still to solve, over every pass (bounded)."""
        return sum(p.frames for p in self._passes.values())

    @property
    def waiting(self) -> int:
        """Kinematic frames held, not yet released."""
        return len(self._pending)

    def add_plates(
        self,
        stamp: float,
        times: FloatArray,
        plates: Sequence[PlateSamples],
        *,
        rate: float,
        wall: float,
    ) -> PassStart | None:
        """One plate frame, come at ``wall`` s; the pass it started, if its stamps went back.

        Args:
            stamp: the frame's stamp, s.
            times: (S,) its sample times, s (S = 0: a frame without samples).
            plates: the samples of each plate to keep (of ``times``).
            rate: the plates' sample rate, Hz.
            wall: wall clock, s.

        """
        self._last_plate_wall = wall
        current = self._passes.get(self._plate_pass)
        started = None
        # within a pass each sample comes once, in order, and each frame's stamp is later than
        # the last: a sample or a frame stamp not after those starts the next pass
        if current is None or (
            times[0] <= current.last_sample if times.size else stamp <= current.last_stamp
        ):
            if current is not None:
                current.end = np.inf  # nothing more of it will come
                started = PassStart(current.last_stamp, stamp, self._plate_pass + 2)
            self._plate_pass += 1
            current = PlatePass(first=stamp)
            self._passes[self._plate_pass] = current
        current.last_stamp = stamp
        if not times.size:
            # a frame without samples: between two samples of plates slower than the frames, or,
            # more than a sample period after the last one, the plates stopped recording: then
            # nothing is to come up to it
            if stamp - current.last_sample > STOPPED_PERIODS / rate:
                current.end = max(current.end, stamp)
            return started
        for samples in plates:
            current.plates.setdefault(samples.name, deque()).append(samples)
        current.last_sample = max(current.last_sample, float(times[-1]))
        current.end = max(current.end, current.last_sample)
        self._bound(current)
        return started

    def _bound(self, current: PlatePass) -> None:
        """At most PLATE_HISTORY s of samples: the oldest of the newest pass, then older passes.

        Frames that needed what went get no plates for it.
        """
        current.forget_before(current.last_sample - PLATE_HISTORY)
        while len(self._passes) > 1 and sum(p.span for p in self._passes.values()) > PLATE_HISTORY:
            del self._passes[min(self._passes)]

    def add_frame(self, stamp: float, frame: F, *, wall: float) -> PassStart | None:
        """A kinematic frame at ``stamp`` s, come at ``wall`` s; the pass it started, if any."""
        started = None
        if stamp <= self._last_kinematics:
            self._kinematic_pass += 1
            started = PassStart(self._last_kinematics, stamp, self._kinematic_pass + 1)
        self._last_kinematics = stamp
        self._pending.append(_Waiting(stamp, frame, wall, self._kinematic_pass))
        return started

    def release(self, *, wall: float, stale: bool) -> Release[F] | Realigned | None:
        """The oldest frame to solve now, a realignment of the pass counts, or None: wait.

        With ``stale`` (a periodic check), a frame the plates do not cover is
        released without them once both it has waited and the plate stream
        has been silent for ``timeout`` (at ``wall`` s): plates that merely lag
        behind the kinematics on a loaded machine, or that start a little after
        them, are waited for.
        """
        if not self._pending:
            return None
        stamp, frame, arrival, kinematic_pass = self._pending[0]
        number = kinematic_pass + self._offset
        if self._apart(number, stamp):
            self._offset += 1
            return Realigned(stamp)
        plates = self._passes.get(number)
        # a pass the plate stream has left is complete (or was let go: no samples)
        covered = (
            not self.use_plates
            or number < self._plate_pass
            or (number == self._plate_pass and plates is not None and stamp <= plates.end)
        )
        if not covered:
            silent = wall - max(self._last_plate_wall, arrival)
            if not (stale and silent > self.timeout):
                return None
        self._pending.popleft()
        for older in [n for n in self._passes if n < min(number, self._plate_pass)]:
            del self._passes[older]  # no frame to come needs them
        if not covered or plates is None:
            return Release(stamp, frame, covered, [])
        plates.forget_before(stamp - NEAR)  # frames come in order within a pass
        return Release(stamp, frame, covered, plates.around(stamp))

    def _apart(self, number: int, stamp: float) -> bool:
        """Whether a frame at ``stamp`` s shows the plates a pass ahead of ``number``.

        The passes of the two streams are counted alike, each from its first
        message. A consumer that joined a running loop between the plates'
        last frame of a pass and the kinematics' first of the next counts one
        more plate pass: it shows as a frame earlier than the whole of its
        plate pass while the next one began before it.
        """
        return (
            (plates := self._passes.get(number)) is not None
            and stamp < plates.first
            and (following := self._passes.get(number + 1)) is not None
            and following.first <= stamp
        )
