"""Admissible seat accelerations by duration of exposure, and their evaluation over a whole ride.

The signal is the specific force a - g felt by the passenger, in g, on the
axes of the passenger frame (see :mod:`kinestream.core.ride.seat`). Each axis
has two sides, positive and negative, and a level allowed for each duration
of exposure (Eager, Pendrill and Reistad 2016, Eur. J. Phys. 37:065008,
Table 1: 0.2 s, 1.5 s and more than 12 s).

**The rule between the table's durations.** ``LOG_LINEAR`` (the default):
the allowed level is piecewise linear in log duration between the rows; an
exposure of at most the first duration has the first row's level (the
table's shortest row covers every shorter exposure, a single sample
included); any exposure of at least the last duration has the last row's
level. ``STEP``: a row limits only exposures longer than its duration, up to
the next row's, and nothing limits an exposure of at most the first
duration. That is the criterion of the WINX source, which checks one row,
1.5 s: any exposure longer than 1.5 s beyond its levels is unsafe.

**How an exposure is timed.** Samples are taken every ``period`` seconds and
each one stands for its period (sample and hold): a run of n consecutive
samples at or beyond a level c on one side is an exposure of n * period
seconds at c. An exposure is only such a continuous run: a signal that swings
about a high mean and keeps falling below c makes short exposures at c,
however long the mean stays high. The signal violates the envelope at a sample when, for some
level c, the run beyond c that the sample ends has lasted longer than allowed
at c, that is, when c is beyond the level allowed for that run's duration.
The levels that matter are the samples' own values: the run at the level of
sample j is the longest stretch of samples around j that are all at or
beyond it.

Margins are in g, positive inside the envelope: the margin of a side at a
sample is the smallest, over every level the signal has stayed beyond since
some earlier sample, of (allowed level for that exposure - level), signed so
that it is negative beyond the envelope on either side.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import TYPE_CHECKING

import numpy as np

from kinestream.core.errors import RideError

if TYPE_CHECKING:
    import numpy.typing as npt

    FloatArray = npt.NDArray[np.float64]
    IntArray = npt.NDArray[np.intp]

AXES = ('x', 'y', 'z')


class Rule(Enum):
    """How the allowed level depends on the exposure between the table's durations."""

    LOG_LINEAR = 'log-linear'
    STEP = 'step'


@dataclass(frozen=True, slots=True)
class Envelope:
    """Allowed levels of the specific force on each axis, by duration of exposure.

    Attributes:
        durations: (D,) increasing exposure durations of the table's rows, s.
        upper: (3, D) allowed positive level on x, y, z for each duration, g.
        lower: (3, D) allowed negative level, g (values at most 0).
        rule: the rule between durations (module docstring).
        name: what the envelope is, for reports and diagnostics.

    """

    durations: FloatArray
    upper: FloatArray
    lower: FloatArray
    rule: Rule = Rule.LOG_LINEAR
    name: str = ''

    def __post_init__(self) -> None:
        durations = np.asarray(self.durations, dtype=np.float64)
        shape = (len(AXES), durations.size)
        upper = np.asarray(self.upper, dtype=np.float64)
        lower = np.asarray(self.lower, dtype=np.float64)
        if upper.shape != shape or lower.shape != shape:
            msg = f'envelope {self.name!r}: levels must be (3, {durations.size}), one row per axis'
            raise RideError(msg)
        if not (np.all(durations > 0) and np.all(np.diff(durations) > 0)):
            msg = f'envelope {self.name!r}: durations must be positive and increasing'
            raise RideError(msg)
        finite = np.isfinite(upper).all() and np.isfinite(lower).all()
        if not (finite and np.all(upper >= 0) and np.all(lower <= 0)):
            msg = f'envelope {self.name!r}: levels must be finite, upper >= 0 >= lower'
            raise RideError(msg)
        if np.any(np.diff(upper, axis=1) > 0) or np.any(np.diff(lower, axis=1) < 0):
            msg = f'envelope {self.name!r}: a longer exposure cannot allow a higher level'
            raise RideError(msg)
        object.__setattr__(self, 'durations', durations)
        object.__setattr__(self, 'upper', upper)
        object.__setattr__(self, 'lower', lower)

    @property
    def levels(self) -> FloatArray:
        """(6, D) the allowed level of each side as a positive number: x+, y+, z+, x-, y-, z-."""
        return np.concatenate([self.upper, -self.lower])

    @property
    def longest(self) -> float:
        """The exposure beyond which nothing changes, s (the last row's duration)."""
        return float(self.durations[-1])

    def allowed(self, exposure: FloatArray) -> FloatArray:
        """(6, ...) allowed level of each side for exposures ``exposure``, positive g.

        Args:
            exposure: durations, s, of shape (...) (the same for every side) or
                (6, ...) (one per side, in the order of :attr:`levels`).

        Under ``STEP`` a side that nothing limits for that exposure allows +inf.

        """
        sides = len(AXES) * 2
        exposure = np.asarray(exposure, dtype=np.float64)
        if exposure.ndim == 0 or exposure.shape[0] != sides:
            exposure = np.broadcast_to(exposure, (sides, *exposure.shape))
        levels = self.levels
        if self.rule is Rule.STEP:
            # a row limits exposures longer than its duration
            table = np.concatenate([np.full((sides, 1), np.inf), levels], axis=1)
            row = np.searchsorted(self.durations, exposure, side='left')
            return np.take_along_axis(table, row.reshape(sides, -1), axis=1).reshape(exposure.shape)
        # np.interp holds the end values: the first row below it, the last row beyond it
        logs, where = np.log(self.durations), np.log(np.maximum(exposure, self.durations[0]))
        return np.stack([np.interp(where[k], logs, levels[k]) for k in range(sides)])


EAGER_2016 = Envelope(
    durations=np.array([0.2, 1.5, 12.0]),
    upper=np.array([[6.0, 5.0, 2.5], [3.0, 2.5, 2.0], [6.0, 5.0, 2.0]]),
    lower=np.array([[-2.0, -1.5, -1.5], [-3.0, -2.5, -2.0], [-2.0, -1.5, -1.1]]),
    name='Eager, Pendrill and Reistad 2016, Table 1',
)


def sides(force: FloatArray) -> FloatArray:
    """(6, N) the signal of each side, positive beyond its level: x, y, z, then -x, -y, -z."""
    force = np.asarray(force, dtype=np.float64)
    return np.concatenate([force.T, -force.T])


def capacity(envelope: Envelope, period: float) -> int:
    """Samples in an exposure of the envelope's longest duration: nothing longer matters."""
    return max(1, int(np.ceil(envelope.longest / period - 1e-9)))


def allowed_by_samples(envelope: Envelope, period: float) -> FloatArray:
    """(6, W + 1) allowed level of each side for runs of n = 0..W samples (n = 0 as n = 1)."""
    count = np.arange(capacity(envelope, period) + 1)
    return envelope.allowed(np.maximum(count, 1) * period)


@dataclass(frozen=True, slots=True)
class Verdict:
    """A whole signal against an envelope, side by side (x+, y+, z+, x-, y-, z-).

    Attributes:
        period: sample period, s.
        violated: (N, 6) true where a side is beyond the envelope at a sample.
        margin: (6,) the smallest margin of each side over the signal, g
            (negative: beyond the envelope).
        level: (6,) the level of the exposure that sets it, as a positive g on its side.
        exposure: (6,) that exposure's duration, s.
        invalid: (N,) true at samples that are not finite on some axis.

    """

    period: float
    violated: npt.NDArray[np.bool_]
    margin: FloatArray
    level: FloatArray
    exposure: FloatArray
    invalid: npt.NDArray[np.bool_]

    @property
    def safe(self) -> bool:
        """No side is ever beyond the envelope and every sample is finite."""
        return not (self.violated.any() or self.invalid.any())

    @property
    def violated_seconds(self) -> FloatArray:
        """(6,) time each side spends beyond the envelope, s."""
        return np.asarray(self.violated.sum(axis=0) * self.period, dtype=np.float64)

    @property
    def beyond(self) -> npt.NDArray[np.bool_]:
        """(N,) true at samples where some side is beyond the envelope."""
        return np.asarray(self.violated.any(axis=1))

    @property
    def beyond_seconds(self) -> float:
        """Time beyond the envelope on some side, s: a sample counts once however many sides."""
        return float(self.beyond.sum() * self.period)

    def axis_margin(self) -> FloatArray:
        """(3,) the smallest margin of each axis, both sides, g."""
        return np.minimum(self.margin[:3], self.margin[3:])


def _extents(signal: FloatArray, reach: int) -> tuple[IntArray, IntArray]:
    """First and last index (6, N) of the run around each sample at or above its value.

    Each side of the run is followed for at least ``reach`` - 1 samples and
    then cut: an exposure of ``reach`` samples is the longest that matters,
    and a violation later in a longer run is also found from the samples near
    it (whose own runs reach it). Binary lifting over a sparse table of range
    minima, padded with -inf on both ends: log2(reach) vectorised steps.
    """
    sides, count = signal.shape
    levels = max(1, int(np.ceil(np.log2(max(reach, 2)))))  # sizes 1 .. 2^(levels - 1)
    pad = 2**levels
    width = count + 2 * pad
    table = np.full((sides, width), -np.inf)
    table[:, pad : pad + count] = signal
    tables = [table.ravel()]
    for level in range(1, levels):
        half, previous = 2 ** (level - 1), tables[-1].reshape(sides, width)
        table = np.full((sides, width), -np.inf)
        table[:, :-half] = np.minimum(previous[:, :-half], previous[:, half:])
        tables.append(table.ravel())
    base = (np.arange(sides) * width)[:, None]
    first = base + pad + np.arange(count)  # flat indices into the padded tables
    last = first.copy()
    for level in range(levels - 1, -1, -1):
        size, flat = 2**level, tables[level]  # flat[i] = min(signal[i : i + size]), padded
        start = first - size  # block [first - size, first)
        first = np.where(flat[start] >= signal, start, first)
        start = last + 1  # block [last + 1, last + 1 + size)
        last = np.where(flat[start] >= signal, last + size, last)
    return first - base - pad, last - base - pad


def evaluate(envelope: Envelope, force: FloatArray, period: float) -> Verdict:
    """The signal ``force`` (N, 3), g on the passenger axes every ``period`` s, judged.

    A sample that is not finite is unknown: runs beyond a level go on through
    it (it may have been beyond), it sets no level of its own, and it is
    flagged in ``invalid``. The verdict equals the online monitor's
    (:class:`kinestream.core.ride.monitor.SafetyMonitor`) on the same samples.

    Raises:
        RideError: a period that is not positive, or a signal that is not (N, 3).

    """
    force = np.asarray(force, dtype=np.float64)
    if force.ndim != 2 or force.shape[1] != len(AXES) or not force.shape[0]:  # noqa: PLR2004 - (N, 3)
        msg = f'ride safety: accelerations must be (N, 3), got {force.shape}'
        raise RideError(msg)
    if not (np.isfinite(period) and period > 0):
        msg = f'ride safety: sample period {period} s must be positive'
        raise RideError(msg)
    signal = sides(force)
    invalid = ~np.isfinite(signal)
    known = np.where(invalid, np.inf, signal)
    table = allowed_by_samples(envelope, period)
    longest = table.shape[1] - 1
    first, last = _extents(known, longest)
    length = last - first + 1
    capped = np.minimum(length, longest)
    allowed = np.take_along_axis(table, capped, axis=1)
    margins = np.where(invalid, np.inf, allowed - known)
    worst = np.argmin(margins, axis=1)
    pick = worst[:, None]
    # the n-th sample of a run at level v violates from the first n with allowed(n) < v on
    needed = np.stack(
        [np.searchsorted(-table[k, 1:], -known[k], side='right') + 1 for k in range(len(table))]
    )
    starts = first + needed - 1
    breaks = ~invalid & (needed <= length) & (needed <= longest)
    side_index, sample = np.nonzero(breaks)
    count = force.shape[0]
    steps = np.zeros((len(table), count + 1), dtype=np.intp)
    np.add.at(steps, (side_index, starts[side_index, sample]), 1)
    np.add.at(steps, (side_index, last[side_index, sample] + 1), -1)
    return Verdict(
        period=float(period),
        violated=(np.cumsum(steps[:, :count], axis=1) > 0).T,
        margin=np.take_along_axis(margins, pick, axis=1)[:, 0],
        level=np.take_along_axis(known, pick, axis=1)[:, 0],
        exposure=np.take_along_axis(capped, pick, axis=1)[:, 0] * period,
        invalid=np.asarray(invalid[: len(AXES)].any(axis=0)),
    )
