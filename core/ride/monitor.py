"""Online seat-acceleration safety monitor: one sample at a time, bounded memory, with a watchdog.

It applies :mod:`kinestream.core.ride.envelope`'s rule to a stream. Per
side of each axis it keeps the samples that are smaller than every later one
within the last W samples (W = the envelope's longest duration over the
period; nothing longer matters): a monotone queue. Entry k, with value v_k,
ends a run of the samples since the previous entry, all at or beyond v_k, so
the side's margin is the smallest allowed(run_k) - v_k over the queue, and
the side violates the envelope when it is negative. Memory is at most W + 1
entries per side (12,001 at 1 kHz for the 12 s row); each sample costs
amortised O(1) queue work plus one vectorised pass over the queue.

Samples are placed on the stream's grid by their stamps, index = round((t -
t0) / period). A missing index (a dropped message) or a non-finite value is
unknown: runs go on through it on its sides, the sample is counted as
unknown, and the status is ERROR at it. A stamp at or before the last one is
rejected (counted, ERROR). The watchdog, :meth:`SafetyMonitor.check`, turns
the status to ERROR when nothing has come for more than ``stale_periods``
periods, so a sensor dropout never reads as safe.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from enum import IntEnum
from typing import TYPE_CHECKING

import numpy as np

from kinestream.core.errors import RideError
from kinestream.core.ride.envelope import AXES, Envelope, allowed_by_samples

if TYPE_CHECKING:
    import numpy.typing as npt

    FloatArray = npt.NDArray[np.float64]
    IntArray = npt.NDArray[np.int64]

SIDES = ('x+', 'y+', 'z+', 'x-', 'y-', 'z-')


class Level(IntEnum):
    """Status levels, as diagnostic_msgs/DiagnosticStatus's (OK 0, WARN 1, ERROR 2)."""

    OK = 0
    WARN = 1
    ERROR = 2


@dataclass(frozen=True, slots=True)
class Status:
    """The monitor's verdict after a sample (or a watchdog check).

    Attributes:
        stamp: time of the last sample, s (NaN before the first).
        level: OK, WARN (within ``warn_margin`` of the envelope, or violated
            earlier) or ERROR (beyond it now, unknown sample, stale stream).
        message: what the level means, for people.
        margin: (6,) margin of each side now, g (positive inside; :data:`SIDES` order).
        level_g: (6,) the level of the exposure that sets each margin, positive g on its side.
        exposure: (6,) that exposure's duration, s.
        violated: (6,) true for each side beyond the envelope now.
        violated_seconds: (6,) time each side spent beyond the envelope so far, s.
        beyond_seconds: time beyond the envelope on some side so far, s (a
            sample counts once however many sides).
        samples: samples placed on the grid so far (missing ones included).
        unknown: samples that were missing or not finite.
        rejected: samples refused for a stamp at or before the last one.
        stale: nothing has come for more than ``stale_periods`` periods.

    """

    stamp: float
    level: Level
    message: str
    margin: FloatArray
    level_g: FloatArray
    exposure: FloatArray
    violated: npt.NDArray[np.bool_]
    violated_seconds: FloatArray
    beyond_seconds: float
    samples: int
    unknown: int
    rejected: int
    stale: bool

    def axis_margin(self) -> FloatArray:
        """(3,) margin of each axis now, the smaller of its two sides, g."""
        return np.minimum(self.margin[:3], self.margin[3:])


class _Queue:
    """One side's monotone queue of (sample index, value), values increasing from the oldest."""

    def __init__(self, capacity: int) -> None:
        self.index: IntArray = np.zeros(2 * capacity + 2, dtype=np.int64)
        self.value: FloatArray = np.zeros(2 * capacity + 2)
        self.head = self.tail = 0
        self.before = -1  # index just before the oldest entry's run (-1: the stream's start)

    def push(self, index: int, value: float, window: int) -> None:
        """Add sample ``index``; keep only the last ``window`` samples' entries."""
        tail = self.tail
        while tail > self.head and self.value[tail - 1] >= value:
            tail -= 1
        if tail == self.value.size:  # compact: live entries back to the start
            live = tail - self.head
            self.index[:live] = self.index[self.head : tail]
            self.value[:live] = self.value[self.head : tail]
            self.head, tail = 0, live
        self.index[tail], self.value[tail] = index, value
        self.tail = tail + 1
        self.drop(index, window)

    def drop(self, now: int, window: int) -> None:
        """Forget entries older than the last ``window`` samples ending at ``now``."""
        while self.head < self.tail and self.index[self.head] <= now - window:
            self.before = int(self.index[self.head])
            self.head += 1

    def margin(self, now: int, allowed: FloatArray) -> tuple[float, float, int]:
        """Smallest allowed(run) - value over the entries, with that entry's value and run."""
        if self.head == self.tail:
            return np.inf, np.nan, 0
        index = self.index[self.head : self.tail]
        previous = np.concatenate([[self.before], index[:-1]])
        runs = np.minimum(now - previous, allowed.size - 1)
        values = self.value[self.head : self.tail]
        margins = allowed[runs] - values
        worst = int(np.argmin(margins))
        return float(margins[worst]), float(values[worst]), int(runs[worst])


class SafetyMonitor:
    """Evaluates a stream of specific forces (g, passenger axes) against an envelope.

    Args:
        envelope: the admissible levels and rule.
        period: the stream's sample period, s.
        warn_margin: WARN when a margin is below this, g.
        stale_periods: the watchdog's limit, in periods without a sample.
        restart_after: a stamp this much earlier than the last one (s) starts a
            new run (a replay looping, a graph started again): the history is
            forgotten and the counts start again; a smaller step back is a
            rejected sample.

    Raises:
        RideError: a period, margin or watchdog limit that is not positive.

    """

    def __init__(
        self,
        envelope: Envelope,
        *,
        period: float,
        warn_margin: float = 0.5,
        stale_periods: float = 3.0,
        restart_after: float = 1.0,
    ) -> None:
        for name, value in (
            ('period', period),
            ('stale_periods', stale_periods),
            ('restart_after', restart_after),
        ):
            if not (np.isfinite(value) and value > 0):
                msg = f'ride safety monitor: {name} = {value} must be positive'
                raise RideError(msg)
        if not (np.isfinite(warn_margin) and warn_margin >= 0):
            msg = f'ride safety monitor: warn_margin = {warn_margin} g must not be negative'
            raise RideError(msg)
        self.envelope = envelope
        self.period = float(period)
        self.warn_margin = float(warn_margin)
        self.stale_periods = float(stale_periods)
        self._allowed = allowed_by_samples(envelope, self.period)  # (6, W + 1)
        self._window = self._allowed.shape[1] - 1
        self.restart_after = float(restart_after)
        self.runs = 0
        self._start_run()
        self._status = self._idle()

    def _start_run(self) -> None:
        """Forget the stream: the next sample starts a new run (a new ride)."""
        self._queues = [_Queue(self._window) for _ in SIDES]
        self._origin: float | None = None
        self._last = -1  # index of the last sample placed
        self._stamp = np.nan
        self._violated_samples = np.zeros(len(SIDES), dtype=np.int64)
        self._beyond_samples = 0  # samples with some side beyond the envelope
        self._unknown = self._rejected = 0
        self.runs += 1

    @property
    def status(self) -> Status:
        """The last status."""
        return self._status

    def update(self, stamp: float, force: FloatArray) -> Status:
        """Take one sample: ``force`` (3,) in g on the passenger axes at ``stamp`` s."""
        force = np.asarray(force, dtype=np.float64).reshape(len(AXES))
        if not np.isfinite(stamp):
            self._rejected += 1
            self._status = self._with(Level.ERROR, f'sample at {stamp} s rejected: not a time')
            return self._status
        if stamp < self._stamp - self.restart_after:
            self._start_run()
        if self._origin is None:
            self._origin = float(stamp)
        index = round((float(stamp) - self._origin) / self.period)
        if index <= self._last:
            self._rejected += 1
            self._status = self._with(
                Level.ERROR, f'sample at {stamp} s rejected: not after the last one'
            )
            return self._status
        missing = index - self._last - 1
        self._unknown += missing
        signal = np.concatenate([force, -force])
        known = np.isfinite(signal)
        finite = bool(known.all())
        self._unknown += not finite
        margins = np.empty(len(SIDES))
        levels = np.empty(len(SIDES))
        runs = np.empty(len(SIDES), dtype=np.int64)
        for side, queue in enumerate(self._queues):
            if known[side]:
                queue.push(index, float(signal[side]), self._window)
            else:
                queue.drop(index, self._window)
            margins[side], levels[side], runs[side] = queue.margin(index, self._allowed[side])
        self._last, self._stamp = index, float(stamp)
        violated = margins < 0
        self._violated_samples += violated
        self._beyond_samples += bool(violated.any())
        self._status = self._assess(
            margins,
            levels,
            np.asarray(runs * self.period, dtype=np.float64),
            violated,
            finite=finite,
            missing=missing,
        )
        return self._status

    def check(self, now: float) -> Status:
        """The watchdog: ERROR when no sample has come for more than ``stale_periods`` periods.

        Args:
            now: the current time on the stream's clock, s.

        """
        silent = now - self._stamp if np.isfinite(self._stamp) else np.inf
        if silent > self.stale_periods * self.period:
            since = 'no sample yet' if np.isinf(silent) else f'no sample for {silent:.3f} s'
            self._status = self._with(
                Level.ERROR, f'acceleration stream stale: {since}', stale=True
            )
        return self._status

    def _assess(
        self,
        margins: FloatArray,
        levels: FloatArray,
        exposures: FloatArray,
        violated: npt.NDArray[np.bool_],
        *,
        finite: bool,
        missing: int,
    ) -> Status:
        """The status after a sample."""
        worst = int(np.argmin(margins))
        if violated.any():
            names = ', '.join(s for s, v in zip(SIDES, violated, strict=True) if v)
            level, message = (
                Level.ERROR,
                (
                    f'envelope violated on {names}: {levels[worst]:.2f} g for '
                    f'{exposures[worst]:.2f} s (margin {margins[worst]:.2f} g)'
                ),
            )
        elif not finite or missing:
            what = 'non-finite acceleration' if not finite else f'{missing} missing sample(s)'
            level, message = Level.ERROR, f'{what} at {self._stamp:.3f} s: safety unknown'
        elif self._beyond_samples:
            seconds = self._beyond_samples * self.period
            level, message = (
                Level.WARN,
                f'within the envelope; violated for {seconds:.2f} s earlier',
            )
        elif margins[worst] < self.warn_margin:
            level, message = (
                Level.WARN,
                (f'near the envelope on {SIDES[worst]}: margin {margins[worst]:.2f} g'),
            )
        else:
            level, message = Level.OK, f'within the envelope (margin {margins[worst]:.2f} g)'
        return Status(
            stamp=self._stamp,
            level=level,
            message=message,
            margin=margins,
            level_g=levels,
            exposure=exposures,
            violated=violated,
            violated_seconds=np.asarray(self._violated_samples * self.period, dtype=np.float64),
            beyond_seconds=self._beyond_samples * self.period,
            samples=self._last + 1,
            unknown=self._unknown,
            rejected=self._rejected,
            stale=False,
        )

    def _idle(self) -> Status:
        """The status before any sample: ERROR, nothing known yet."""
        count = len(SIDES)
        return Status(
            stamp=np.nan,
            level=Level.ERROR,
            message='no acceleration sample yet',
            margin=np.full(count, np.nan),
            level_g=np.full(count, np.nan),
            exposure=np.zeros(count),
            violated=np.zeros(count, dtype=bool),
            violated_seconds=np.zeros(count),
            beyond_seconds=0.0,
            samples=0,
            unknown=0,
            rejected=0,
            stale=False,
        )

    def _with(self, level: Level, message: str, *, stale: bool = False) -> Status:
        """The last status with another level and message, and the current counts."""
        return replace(
            self._status,
            level=level,
            message=message,
            unknown=self._unknown,
            rejected=self._rejected,
            stale=stale,
        )
