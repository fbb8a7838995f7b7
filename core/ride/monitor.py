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
t0) / period). A missing index (a dropped message, a stamp that skips ahead)
or a non-finite value is unknown: runs go on through it on its sides, the
sample is counted as unknown, and the status is ERROR at it. A stamp that is
not a time, or at or before the last one, is rejected (counted, ERROR).

**Runs.** The monitor's state changes only by these rules: a stamp going
back never starts a new run (a new ride) by itself. A new run starts on
:meth:`SafetyMonitor.reset` (an explicit reset) or when the stream's source
announces that it starts again (:meth:`SafetyMonitor.announce_restart`: a
replay looping, seeking back, started anew). The announcement may come just
before the first sample of the new run or just after it: samples refused
for going back are judged meanwhile as the start of a possible next run,
which the announcement adopts and :meth:`SafetyMonitor.cancel_restart` (no
announcement in time) forgets, its samples staying rejected.

The watchdog, :meth:`SafetyMonitor.check`, turns the status to ERROR when
nothing has come for more than ``stale_after`` seconds, so a sensor dropout
never reads as safe; :meth:`SafetyMonitor.stop` says the same when the
monitor itself goes while the stream may go on.
"""

from __future__ import annotations

import math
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
STALE_AFTER = 0.25  # s: the watchdog's default, well above a 1 kHz stream's jitter


class Level(IntEnum):
    """Status levels, as diagnostic_msgs/DiagnosticStatus's (OK 0, WARN 1, ERROR 2)."""

    OK = 0
    WARN = 1
    ERROR = 2


@dataclass(frozen=True, slots=True)
class Status:
    """The monitor's verdict after a sample (or a watchdog check).

    Attributes:
        stamp: time of the last sample of the run, s (NaN before the first).
        level: OK, WARN (within ``warn_margin`` of the envelope, violated
            earlier, or samples of another publisher refused earlier) or ERROR
            (beyond it now, unknown or refused sample, stale stream).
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
        rejected: samples refused: a stamp that is not a time or not after
            the last one, or a sample of another publisher (``foreign``).
        foreign: of those, samples refused as another publisher's (:meth:`SafetyMonitor.refuse`).
        stale: nothing has come for more than ``stale_after`` s (or the monitor stopped).
        run: the run the status is of: 1 from the start, one more after
            each reset or announced restart.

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
    foreign: int
    stale: bool
    run: int

    def axis_margin(self) -> FloatArray:
        """(3,) margin of each axis now, the smaller of its two sides, g."""
        return np.minimum(self.margin[:3], self.margin[3:])


class _Queue:
    """One side's monotone queue of (sample index, value), values increasing from the oldest.

    Each entry also keeps ``prev``, the index its run starts after: the entry
    before it in the queue, or the last one dropped from the head before it
    came. An entry's run is ``now - prev`` samples.
    """

    def __init__(self, capacity: int) -> None:
        size = 2 * capacity + 2
        self.index: IntArray = np.zeros(size, dtype=np.int64)
        self.prev: IntArray = np.zeros(size, dtype=np.int64)
        self.value: FloatArray = np.zeros(size)
        self.head = self.tail = 0
        self.before = -1  # the last index dropped from the head (-1: the stream's start)

    def push(self, index: int, value: float, window: int) -> None:
        """Add sample ``index``; keep only the last ``window`` samples' entries."""
        head, tail, values = self.head, self.tail, self.value
        while tail > head and values[tail - 1] >= value:
            tail -= 1
        if tail == values.size:  # compact: live entries back to the start
            live = tail - head
            self.index[:live] = self.index[head:tail]
            self.prev[:live] = self.prev[head:tail]
            values[:live] = values[head:tail]
            self.head, head, tail = 0, 0, live
        self.prev[tail] = self.index[tail - 1] if tail > head else self.before
        self.index[tail], values[tail] = index, value
        self.tail = tail + 1
        self.drop(index, window)

    def drop(self, now: int, window: int) -> None:
        """Forget entries older than the last ``window`` samples ending at ``now``."""
        oldest = now - window
        while self.head < self.tail and self.index[self.head] <= oldest:
            self.before = int(self.index[self.head])
            self.head += 1

    def margin(self, now: int, allowed: FloatArray) -> tuple[float, float, int]:
        """Smallest allowed(run) - value over the entries, with that entry's value and run."""
        head, tail = self.head, self.tail
        if head == tail:
            return math.inf, math.nan, 0
        runs = now - self.prev[head:tail]
        longest = allowed.size - 1  # only the oldest entry's run can be longer (window)
        runs[0] = min(runs[0], longest)
        margins = allowed[runs]
        margins -= self.value[head:tail]
        worst = int(margins.argmin())
        return float(margins[worst]), float(self.value[head + worst]), int(runs[worst])


class _Run:
    """The state of one run of the stream: its grid, queues and counts, and its last status."""

    def __init__(self, window: int, number: int, status: Status) -> None:
        self.number = number
        self.queues = [_Queue(window) for _ in SIDES]
        self.origin: float | None = None
        self.last = -1  # index of the last sample placed
        self.stamp = math.nan
        self.violated_samples = np.zeros(len(SIDES), dtype=np.int64)
        self.beyond_samples = 0  # samples with some side beyond the envelope
        self.unknown = self.rejected = self.foreign = 0
        self.status = status

    def behind(self, stamp: float, period: float) -> bool:
        """Whether a sample at ``stamp`` s falls at or before the last one on the grid."""
        return self.origin is not None and round((stamp - self.origin) / period) <= self.last


class SafetyMonitor:
    """Evaluates a stream of specific forces (g, passenger axes) against an envelope.

    Args:
        envelope: the admissible levels and rule.
        period: the stream's sample period, s.
        warn_margin: WARN when a margin is below this, g.
        stale_after: the watchdog's limit, s without a sample.

    Raises:
        RideError: a period, margin or watchdog limit that is not positive.

    """

    def __init__(
        self,
        envelope: Envelope,
        *,
        period: float,
        warn_margin: float = 0.5,
        stale_after: float = STALE_AFTER,
    ) -> None:
        for name, value, unit in (('period', period, 's'), ('stale_after', stale_after, 's')):
            if not (np.isfinite(value) and value > 0):
                msg = f'ride safety monitor: {name} = {value} {unit} must be positive'
                raise RideError(msg)
        if not (np.isfinite(warn_margin) and warn_margin >= 0):
            msg = f'ride safety monitor: warn_margin = {warn_margin} g must not be negative'
            raise RideError(msg)
        self.envelope = envelope
        self.period = float(period)
        self.warn_margin = float(warn_margin)
        self.stale_after = float(stale_after)
        self._allowed = allowed_by_samples(envelope, self.period)  # (6, W + 1)
        self._window = self._allowed.shape[1] - 1
        self._run = self._new_run(1, 'no acceleration sample yet')
        self._next: _Run | None = None  # the possible next run (samples refused for going back)
        self._armed = False  # a restart announced before its first sample

    @property
    def status(self) -> Status:
        """The last status."""
        return self._run.status

    @property
    def runs(self) -> int:
        """The current run's number: 1, then one more per reset or announced restart."""
        return self._run.number

    @property
    def restart_pending(self) -> bool:
        """A restart is announced and not yet under way, or samples wait for its announcement."""
        return self._armed or self._next is not None

    def reset(self) -> Status:
        """Forget the run: the next sample starts a new one (an explicit reset)."""
        self._run = self._new_run(self._run.number + 1, 'reset: no sample of the new run yet')
        self._next, self._armed = None, False
        return self.status

    def announce_restart(self) -> Status:
        """The stream's source starts again: a new run, with the samples refused meanwhile.

        The samples refused for going back since the announcement was due
        become the new run's first ones; without any, the next sample that
        goes back starts it (until :meth:`cancel_restart`).
        """
        if self._next is not None:
            self._next.number = self._run.number + 1
            self._run, self._next = self._next, None
        else:
            self._armed = True
        return self.status

    def cancel_restart(self) -> None:
        """No restart after all: forget the announcement, or the samples that waited for one."""
        self._next, self._armed = None, False

    def update(self, stamp: float, force: FloatArray) -> Status:
        """Take one sample: ``force`` (3,) in g on the passenger axes at ``stamp`` s."""
        stamp = float(stamp)
        run = self._run
        if not math.isfinite(stamp):
            return self._refuse(run, f'sample at {stamp} s rejected: not a time')
        if run.behind(stamp, self.period):
            if self._armed:
                self._armed = False
                run = self._run = self._new_run(run.number + 1, '')
            else:
                following = self._next or self._new_run(run.number + 1, '')
                if following.behind(stamp, self.period):
                    following.rejected += 1
                else:
                    self._judge(following, stamp, force)
                self._next = following
                return self._refuse(
                    run,
                    f'sample at {stamp:.3f} s rejected: not after the last one, '
                    f"{run.stamp:.3f} s (a new run needs a reset or the source's restart)",
                )
        else:
            self._next = None  # the stream goes on: what went back was a stray sample
        return self._judge(run, stamp, force)

    def refuse(self, message: str) -> Status:
        """Refuse a sample of another publisher than the stream's source: ERROR, counted."""
        self._run.foreign += 1
        return self._refuse(self._run, message)

    def check(self, now: float) -> Status:
        """The watchdog: ERROR when no sample has come for more than ``stale_after`` s.

        Args:
            now: the current time on the stream's clock, s.

        """
        run = self._run
        silent = now - run.stamp if math.isfinite(run.stamp) else math.inf
        if silent > self.stale_after:
            since = 'no sample yet' if math.isinf(silent) else f'no sample for {silent:.3f} s'
            run.status = self._with(run, Level.ERROR, f'acceleration stream stale: {since}')
            run.status = replace(run.status, stale=True)
        return run.status

    def stop(self) -> Status:
        """The monitor goes: ERROR and stale, since no later sample will be judged."""
        run = self._run
        last = 'no sample' if math.isnan(run.stamp) else f'last sample at {run.stamp:.3f} s'
        message = f'acceleration stream no longer judged: the monitor stopped ({last})'
        run.status = replace(self._with(run, Level.ERROR, message), stale=True)
        return run.status

    def _judge(self, run: _Run, stamp: float, force: FloatArray) -> Status:
        """Place a sample after the run's last one on its grid and judge it."""
        if run.origin is None:
            run.origin = stamp
        index = round((stamp - run.origin) / self.period)
        missing = index - run.last - 1
        fx, fy, fz = np.asarray(force, dtype=np.float64).reshape(len(AXES)).tolist()
        signal = (fx, fy, fz, -fx, -fy, -fz)
        finite = math.isfinite(fx) and math.isfinite(fy) and math.isfinite(fz)
        run.unknown += missing + (not finite)
        margins, levels, runs = [], [], []
        allowed, window = self._allowed, self._window
        for side, queue in enumerate(run.queues):
            value = signal[side]
            if math.isfinite(value):
                queue.push(index, value, window)
            else:
                queue.drop(index, window)
            least, level, length = queue.margin(index, allowed[side])
            margins.append(least)
            levels.append(level)
            runs.append(length)
        run.last, run.stamp = index, stamp
        margin = np.array(margins)
        violated = margin < 0
        if violated.any():
            run.violated_samples += violated
            run.beyond_samples += 1
        run.status = self._assess(
            run,
            margin,
            np.array(levels),
            np.array(runs, dtype=np.float64) * self.period,
            violated,
            finite=finite,
            missing=missing,
        )
        return run.status

    def _assess(
        self,
        run: _Run,
        margins: FloatArray,
        levels: FloatArray,
        exposures: FloatArray,
        violated: npt.NDArray[np.bool_],
        *,
        finite: bool,
        missing: int,
    ) -> Status:
        """The status after a sample."""
        worst = int(margins.argmin())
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
            level, message = Level.ERROR, f'{what} at {run.stamp:.3f} s: safety unknown'
        elif run.beyond_samples:
            seconds = run.beyond_samples * self.period
            level, message = (
                Level.WARN,
                f'within the envelope; violated for {seconds:.2f} s earlier',
            )
        elif run.foreign:
            level, message = (
                Level.WARN,
                f'within the envelope; {run.foreign} sample(s) of another publisher refused',
            )
        elif margins[worst] < self.warn_margin:
            level, message = (
                Level.WARN,
                (f'near the envelope on {SIDES[worst]}: margin {margins[worst]:.2f} g'),
            )
        else:
            level, message = Level.OK, f'within the envelope (margin {margins[worst]:.2f} g)'
        return Status(
            stamp=run.stamp,
            level=level,
            message=message,
            margin=margins,
            level_g=levels,
            exposure=exposures,
            violated=violated,
            violated_seconds=np.asarray(run.violated_samples * self.period, dtype=np.float64),
            beyond_seconds=run.beyond_samples * self.period,
            samples=run.last + 1,
            unknown=run.unknown,
            rejected=run.rejected,
            foreign=run.foreign,
            stale=False,
            run=run.number,
        )

    def _new_run(self, number: int, message: str) -> _Run:
        """A run before any sample: ERROR, nothing known yet."""
        count = len(SIDES)
        idle = Status(
            stamp=math.nan,
            level=Level.ERROR,
            message=message,
            margin=np.full(count, np.nan),
            level_g=np.full(count, np.nan),
            exposure=np.zeros(count),
            violated=np.zeros(count, dtype=bool),
            violated_seconds=np.zeros(count),
            beyond_seconds=0.0,
            samples=0,
            unknown=0,
            rejected=0,
            foreign=0,
            stale=False,
            run=number,
        )
        return _Run(self._window, number, idle)

    def _refuse(self, run: _Run, message: str) -> Status:
        """Count a refused sample of the run: ERROR, the rest of its status as it was."""
        run.rejected += 1
        run.status = self._with(run, Level.ERROR, message)
        return run.status

    @staticmethod
    def _with(run: _Run, level: Level, message: str) -> Status:
        """The run's last status with another level and message, and its current counts."""
        return replace(
            run.status,
            level=level,
            message=message,
            unknown=run.unknown,
            rejected=run.rejected,
            foreign=run.foreign,
            stale=False,
        )
