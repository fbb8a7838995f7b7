"""The WINX source's fitness of a motion profile, and the same with the full safety envelope.

The source (``Optimization/calculateFitness_FUN_offspring.m``, summarised in
``winx_ride.md``) samples a 180 s ride every 0.2 s (t = 0.2 .. 180) and adds:

- fun: minus the samples whose seat velocity on the seat's x axis is above
  +11.11 m/s (40 km/h; weight 1) or below -11.11 m/s (1.2), and on z above
  (1.1) or below (1); counts of samples, not seconds;
- safety: 1000 times the unsafe samples, those beyond the 1.5 s limits
  (x, z in [-1.5, 5] g, y in [-2.5, 2.5] g) past the first 1.5 s of a run:
  a run of n samples counts n - 7.5, and a run still going at the end of the
  ride is not counted;
- comfort: 1e-4 times the mean |jerk| over the 3 axes at t = 1 .. 179 s, the
  derivative of the not-a-knot cubic spline through each acceleration
  component in cm/s^2.

Its acceleration is R^T (a + g) with g = (0, 0, -9.8) m/s^2, the seat-point
acceleration *plus* the gravity vector: it reads -1 g on z at rest, the
opposite of the specific force a - g a passenger feels (+1 g,
:mod:`kinestream.core.ride.seat`). :func:`source_fitness` reproduces all of
that, counting the unsafe samples with the same envelope code as the monitor
(a ``STEP`` envelope of one 1.5 s row; the monitor marks a run beyond it as
violated from its 8th sample on, which is n - 7 samples, and the source's
n - 7.5 is that minus one half per finished run). :func:`envelope_fitness`
keeps the fun and comfort terms and judges safety as the monitor does: the
specific force (standard gravity) against the full duration-dependent
envelope (by default :data:`EAGER_2016`), 1000 per sample beyond it on some
side, a sample counted once however many of its sides are beyond.

The source's own constants are kept in its criterion only: g = 9.8 m/s^2
(:data:`SOURCE_G`) for its signal, its limits and its comfort term, where the
ride's physics elsewhere uses standard gravity
(:data:`kinestream.core.ride.parameters.STANDARD_GRAVITY`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.interpolate import CubicSpline

from kinestream.core.errors import RideError
from kinestream.core.ride.envelope import EAGER_2016, Envelope, Rule, evaluate
from kinestream.core.ride.parameters import Profile, ground_gravity
from kinestream.core.ride.profiles import times
from kinestream.core.ride.seat import profile_motion

if TYPE_CHECKING:
    from collections.abc import Sequence

    import numpy.typing as npt

    from kinestream.core.ride.parameters import Geometry

    FloatArray = npt.NDArray[np.float64]

DURATION = 180.0  # s
PERIOD = 0.2  # s
SPEED = 11.11  # m/s, 40 km/h
SPEED_WEIGHTS = (-1.0, -1.2, -1.1, -1.0)  # x above, x below, z above, z below
UNSAFE_WEIGHT = 1000.0
JERK_WEIGHT = 1e-4
SOURCE_G = 9.8  # m/s^2, the source's gravity and g
SOURCE_ENVELOPE = Envelope(
    durations=np.array([1.5]),
    upper=np.array([[5.0], [2.5], [5.0]]),
    lower=np.array([[-1.5], [-2.5], [-1.5]]),
    rule=Rule.STEP,
    name='WINX source: 1.5 s limits',
)


@dataclass(frozen=True, slots=True)
class Fitness:
    """One profile's fitness and its terms (the source's units: samples of 0.2 s).

    Attributes:
        total: the fitness (smaller is better).
        speed: (4,) samples above +11.11 m/s on x, below -11.11 on x, above on z, below on z.
        unsafe: unsafe samples (the criterion's count; may be fractional). The
            source's criterion counts a sample once per limit it is beyond;
            the envelope's, once.
        jerk: mean |jerk| of the source's comfort term, cm/s^3.

    """

    total: float
    speed: FloatArray
    unsafe: float
    jerk: float

    @property
    def fun_seconds(self) -> FloatArray:
        """(4,) the speed counts in seconds."""
        return self.speed * PERIOD

    @property
    def unsafe_seconds(self) -> float:
        """The unsafe count in seconds."""
        return self.unsafe * PERIOD


class RideFitness:
    """The fitness of profiles (alpha_s m, omega_s, omega_1, omega_5, omega_6 rad/s) on one ride.

    Picklable, so differential evolution can evaluate it in worker processes.

    Args:
        geometry: the ride.
        envelope: None for the source's criterion, else the envelope the
            specific force is judged against (the monitor's rule).
        gravity: (3,) for the specific force (ground frame), m/s^2; standard
            gravity by default (not used by the source's criterion).
        alpha_6: the seat swing amplitude, rad (the source's pi/4, not optimised).

    """

    def __init__(
        self,
        geometry: Geometry,
        *,
        envelope: Envelope | None = None,
        gravity: Sequence[float] | FloatArray | None = None,
        alpha_6: float = np.pi / 4,
    ) -> None:
        self.geometry = geometry
        self.envelope = envelope
        self.gravity = ground_gravity() if gravity is None else np.asarray(gravity, np.float64)
        self.alpha_6 = float(alpha_6)
        self.times = times(DURATION, PERIOD)
        self._jerk_times = np.arange(1.0, DURATION)  # 1 .. 179 s

    def __call__(self, vector: FloatArray) -> float:
        """The fitness of one parameter vector; a profile through the singularity is +inf."""
        try:
            return self.terms(Profile.of(vector, alpha_6=self.alpha_6)).total
        except RideError:
            return np.inf

    def terms(self, profile: Profile) -> Fitness:
        """The fitness of ``profile`` with its terms.

        Raises:
            RideError: the profile reaches the loop's singularity.

        """
        motion = profile_motion(self.geometry, profile, self.times, frame_orders=1)
        speed = speed_counts(motion.velocity())
        # the source's signal: R^T (a + g), g = (0, 0, -9.8): "gravity" +9.8 up in a - gravity
        source = motion.specific_force(np.array([0.0, 0.0, SOURCE_G]), unit=SOURCE_G)
        if self.envelope is None:
            unsafe = _source_unsafe(evaluate(SOURCE_ENVELOPE, source, PERIOD).violated)
        else:
            felt = motion.specific_force(self.gravity)
            unsafe = float(evaluate(self.envelope, felt, PERIOD).beyond.sum())
        spline = CubicSpline(self.times, source * SOURCE_G * 100, axis=0, bc_type='not-a-knot')
        jerk = float(np.abs(spline(self._jerk_times, 1)).sum() / (DURATION * 3))
        total = float(SPEED_WEIGHTS @ speed) + UNSAFE_WEIGHT * unsafe + JERK_WEIGHT * jerk
        return Fitness(total=total, speed=speed, unsafe=unsafe, jerk=jerk)


def speed_counts(velocity: FloatArray) -> FloatArray:
    """(4,) samples of seat velocity (N, 3), m/s, above +SPEED and below -SPEED on x, then on z."""
    return np.array(
        [
            np.count_nonzero(velocity[:, 0] > SPEED),
            np.count_nonzero(velocity[:, 0] < -SPEED),
            np.count_nonzero(velocity[:, 2] > SPEED),
            np.count_nonzero(velocity[:, 2] < -SPEED),
        ],
        dtype=np.float64,
    )


def _source_unsafe(violated: npt.NDArray[np.bool_]) -> float:
    """The source's unsafe count from the monitor's (N, 6) mask under the 1.5 s STEP envelope.

    Each finished run of violated samples (the tail of a run beyond a limit,
    from its 8th sample) counts its length minus one half (the source's
    n - 7.5); a run still going at the last sample is dropped, as the source does.
    """
    padded = np.zeros((violated.shape[0] + 2, violated.shape[1]), dtype=np.int8)
    padded[1:-1] = violated
    edges = np.diff(padded, axis=0).T  # (6, N + 1): +1 where a run starts, -1 after it ends
    _, begin = np.nonzero(edges == 1)
    _, end = np.nonzero(edges == -1)  # the same runs, in the same order
    finished = end < violated.shape[0]  # a run through the last sample is still going
    return float(np.sum(end[finished] - begin[finished] - 0.5))


def envelope_fitness(geometry: Geometry, envelope: Envelope = EAGER_2016) -> RideFitness:
    """The fitness with safety judged on the specific force against ``envelope``."""
    return RideFitness(geometry, envelope=envelope)


def source_fitness(geometry: Geometry) -> RideFitness:
    """The source's fitness (its signal, limits and counting)."""
    return RideFitness(geometry)
