"""Offline report of a whole ride: the envelope's verdict, time above each level, fun, jerk.

Time beyond the envelope is given for the ride, a sample counting once
however many of its sides are beyond
(:attr:`kinestream.core.ride.envelope.Verdict.beyond_seconds`), and
for each side.

The fun measure is the source's: seconds with the seat's velocity on its own
x axis above 40 km/h (11.11 m/s) forward or backward, and likewise along z.
Jerk is the felt jerk, the rate of the specific force on the passenger axes
(:meth:`kinestream.core.ride.seat.SeatMotion.felt_jerk`), in g/s.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from kinestream.core.ride.envelope import EAGER_2016, Envelope, evaluate, sides
from kinestream.core.ride.fitness import speed_counts
from kinestream.core.ride.monitor import SIDES

if TYPE_CHECKING:
    import numpy.typing as npt

    from kinestream.core.ride.envelope import Verdict
    from kinestream.core.ride.seat import SeatMotion, Workspace

    FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class RideAssessment:
    """A ride against an envelope (sides in :data:`SIDES` order).

    Attributes:
        duration: the ride's span, s.
        period: sample period, s.
        envelope: the envelope's name.
        verdict: the envelope's verdict on the whole ride.
        levels: (6, D) each side's allowed levels (the envelope's rows), g.
        time_above: (6, D) seconds each side spends at or beyond each of those levels.
        peak: (6,) each side's largest value, g (positive beyond zero on that side).
        fun: (4,) seconds above +11.11 m/s and below -11.11 m/s on the seat's x, then z.
        jerk_rms: (3,) RMS felt jerk per axis, g/s.
        jerk_p95: (3,) its 95th percentile of |jerk|, g/s.
        jerk_max: (3,) its largest |jerk|, g/s.
        workspace: the seat point's extent.

    """

    duration: float
    period: float
    envelope: str
    verdict: Verdict
    levels: FloatArray
    time_above: FloatArray
    peak: FloatArray
    fun: FloatArray
    jerk_rms: FloatArray
    jerk_p95: FloatArray
    jerk_max: FloatArray
    workspace: Workspace

    def summary(self) -> str:
        """The report as text, one fact per line."""
        verdict = self.verdict
        state = 'SAFE' if verdict.safe else 'UNSAFE'
        lines = [
            (
                f'ride safety: {state} over {self.duration:.1f} s at {1 / self.period:g} Hz '
                f'against {self.envelope}'
            ),
            (
                f'  beyond the envelope on some side {verdict.beyond_seconds:.2f} s of '
                f'{self.duration:.1f} s (a sample counts once; each side on its line)'
            ),
        ]
        for k, side in enumerate(SIDES):
            sign = 1.0 if k < len(SIDES) // 2 else -1.0  # the negative sides, shown as negative g
            relation = '>=' if sign > 0 else '<='
            shown = dict(zip(self.levels[k], self.time_above[k], strict=True))
            above = ', '.join(
                f'{relation} {sign * level:+g} g {seconds:.2f} s'
                for level, seconds in sorted(shown.items(), reverse=True)
            )
            lines.append(
                f'  {side}: peak {sign * self.peak[k]:+.2f} g, margin {verdict.margin[k]:+.2f} g '
                f'({sign * verdict.level[k]:+.2f} g for {verdict.exposure[k]:.2f} s), '
                f'beyond the envelope {verdict.violated_seconds[k]:.2f} s; {above}'
            )
        if verdict.invalid.any():
            lines.append(f'  {int(verdict.invalid.sum())} non-finite samples: safety unknown there')
        lines.append(
            f'fun: x above +40 km/h {self.fun[0]:.1f} s, below -40 km/h {self.fun[1]:.1f} s; '
            f'z above {self.fun[2]:.1f} s, below {self.fun[3]:.1f} s'
        )
        lines.append(
            'felt jerk (x, y, z), g/s: RMS '
            + ', '.join(f'{v:.2f}' for v in self.jerk_rms)
            + '; p95 '
            + ', '.join(f'{v:.2f}' for v in self.jerk_p95)
            + '; max '
            + ', '.join(f'{v:.2f}' for v in self.jerk_max)
        )
        space = self.workspace
        lines.append(
            f'workspace: x {space.lower[0]:.2f}..{space.upper[0]:.2f} m, '
            f'y {space.lower[1]:.2f}..{space.upper[1]:.2f} m, '
            f'z {space.lower[2]:.2f}..{space.upper[2]:.2f} m; '
            f'radius {space.radius[0]:.2f}..{space.radius[1]:.2f} m'
        )
        return '\n'.join(lines)


def assess_ride(
    motion: SeatMotion,
    gravity: FloatArray,
    *,
    envelope: Envelope = EAGER_2016,
) -> RideAssessment:
    """The report of a ride sampled evenly (``motion.times``), its felt jerk included.

    ``motion`` must keep the seat frame's rate (``frame_orders`` of at least 2).
    """
    period = float(np.median(np.diff(motion.times)))
    force = motion.specific_force(gravity)
    signal = sides(force)
    levels = envelope.levels
    time_above = (signal[:, None, :] >= levels[:, :, None]).sum(axis=2) * period
    fun = speed_counts(motion.velocity()) * period
    jerk = np.abs(motion.felt_jerk(gravity))
    return RideAssessment(
        duration=float(motion.times[-1] - motion.times[0]),
        period=period,
        envelope=envelope.name,
        verdict=evaluate(envelope, force, period),
        levels=levels,
        time_above=np.asarray(time_above, dtype=np.float64),
        peak=np.nanmax(signal, axis=1),
        fun=np.asarray(fun, dtype=np.float64),
        jerk_rms=np.sqrt(np.mean(jerk**2, axis=0)),
        jerk_p95=np.percentile(jerk, 95, axis=0),
        jerk_max=jerk.max(axis=0),
        workspace=motion.workspace(),
    )
