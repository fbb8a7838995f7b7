"""Driven-coordinate trajectories: the source's analytic profiles, or samples (CSV, recording).

Either way the result is the jet (4, N, 4) of theta1, s, theta5, theta6
(:data:`kinestream.core.ride.mechanism.DRIVEN`): values and three time
derivatives at the requested instants. Profiles are differentiated
analytically; samples through the quintic spline that interpolates them (so
velocities, accelerations and jerks are continuous), which is exact for
polynomials up to degree five and converges as h^(6-k) for the k-th
derivative of smooth motion.
"""

from __future__ import annotations

import csv
from typing import TYPE_CHECKING

import numpy as np
from scipy.interpolate import make_interp_spline

from kinestream.core.errors import RideError
from kinestream.core.ride import jets
from kinestream.core.ride.mechanism import DRIVEN

if TYPE_CHECKING:
    from pathlib import Path

    import numpy.typing as npt

    from kinestream.core.ride.parameters import Profile

    FloatArray = npt.NDArray[np.float64]

SPLINE_DEGREE = 5
#: the profile parameters of each driven coordinate, in DRIVEN order
DRIVERS = (('omega_1',), ('alpha_s', 'omega_s'), ('omega_5',), ('alpha_6', 'omega_6'))


def times(duration: float, period: float, *, start: float | None = None) -> FloatArray:
    """(N,) instants ``start, start + period, ...`` up to ``duration`` s included (start = period).

    Raises:
        RideError: a duration or period that is not positive and finite.

    """
    if not (np.isfinite(duration) and duration > 0):
        msg = f'ride: duration {duration} s must be positive'
        raise RideError(msg)
    if not (np.isfinite(period) and period > 0):
        msg = f'ride: sample period {period} s must be positive'
        raise RideError(msg)
    first = period if start is None else start
    count = int(np.floor((duration - first) / period + 1e-9)) + 1
    return np.asarray(first + period * np.arange(count), dtype=np.float64)


def _sine(amplitude: float, omega: float, t: FloatArray) -> FloatArray:
    """(4, N) jet of amplitude sin(omega t)."""
    c, s = np.cos(omega * t), np.sin(omega * t)
    return amplitude * np.stack([s, omega * c, -(omega**2) * s, -(omega**3) * c])


def _linear(omega: float, t: FloatArray) -> FloatArray:
    """(4, N) jet of omega t."""
    return np.stack([omega * t, np.full_like(t, omega), 0 * t, 0 * t])


def profile_jets(profile: Profile, t: FloatArray) -> FloatArray:
    """(4, N, 4) jets of theta1, s, theta5, theta6 along the source's profiles at ``t`` (s).

    Raises:
        RideError: a coordinate that is not a number at some instant (an angular
            rate so high that omega t overflows); the parameters that drive it are named.

    """
    t = np.asarray(t, dtype=np.float64)
    omega = profile.omega_s
    with np.errstate(over='ignore', invalid='ignore'):
        c, s = np.cos(omega * t), np.sin(omega * t)
        stroke = profile.alpha_s * np.stack([1 - c, omega * s, omega**2 * c, -(omega**3) * s])
        driven = np.stack(
            [
                _linear(profile.omega_1, t),
                stroke,
                _linear(profile.omega_5, t),
                _sine(profile.alpha_6, profile.omega_6, t),
            ],
            axis=2,
        )
    bad = ~np.isfinite(driven)
    if bad.any():
        _, sample, coordinate = np.argwhere(bad)[0]
        drivers = ', '.join(f'{name} = {getattr(profile, name)}' for name in DRIVERS[coordinate])
        msg = (
            f'ride profile: {DRIVEN[coordinate]} is not a number at t = {t[sample]:g} s '
            f'({drivers}: too fast)'
        )
        raise RideError(msg)
    return driven


def sampled_jets(samples_t: FloatArray, samples: FloatArray, t: FloatArray) -> FloatArray:
    """(4, N, 4) jets at ``t`` of sampled theta1, s, theta5, theta6: the quintic spline's.

    Args:
        samples_t: (K,) strictly increasing sample times, s.
        samples: (K, 4) theta1 (rad), s (m), theta5, theta6 (rad) at those times.
        t: (N,) instants within the samples' span.

    Raises:
        RideError: too few samples, non-increasing times, NaN, or ``t`` outside the span.

    """
    samples_t = np.asarray(samples_t, dtype=np.float64)
    samples = np.asarray(samples, dtype=np.float64)
    if samples.shape != (samples_t.size, len(DRIVEN)) or samples_t.size <= SPLINE_DEGREE:
        msg = f'ride trajectory: need (K, 4) samples of {", ".join(DRIVEN)} with K > 5'
        raise RideError(msg)
    if not np.all(np.diff(samples_t) > 0):
        msg = 'ride trajectory: sample times must increase strictly'
        raise RideError(msg)
    bad = ~np.isfinite(samples) | ~np.isfinite(samples_t)[:, None]
    if bad.any():
        row, column = np.argwhere(bad)[0]
        msg = f'ride trajectory: {DRIVEN[column]} is not finite at sample {row}'
        raise RideError(msg)
    t = np.asarray(t, dtype=np.float64)
    if t.min() < samples_t[0] - 1e-12 or t.max() > samples_t[-1] + 1e-12:
        msg = (
            f'ride trajectory: instants {t.min():.3f}..{t.max():.3f} s outside the samples '
            f'{samples_t[0]:.3f}..{samples_t[-1]:.3f} s'
        )
        raise RideError(msg)
    spline = make_interp_spline(samples_t, samples, k=SPLINE_DEGREE)
    return np.stack([spline(t, nu=k) for k in range(jets.ORDER)])


def read_trajectory(path: Path) -> tuple[FloatArray, FloatArray]:
    """Sample times (K,) and driven coordinates (K, 4) from a CSV file.

    The header names the columns: ``time`` (s) and theta1, s, theta5, theta6
    (rad, m); other columns are ignored. ``s_cm`` may stand for s in cm.

    Raises:
        RideError: the file cannot be read, a column is missing or a value is not a number.

    """
    try:
        with path.open(newline='', encoding='utf-8') as stream:
            rows = list(csv.DictReader(stream))
    except OSError as err:
        msg = f'{path}: cannot read the ride trajectory: {err}'
        raise RideError(msg) from err
    if not rows:
        msg = f'{path}: no samples'
        raise RideError(msg)
    header = set(rows[0])
    scale = {'s': 1.0} if 's' in header else {'s_cm': 0.01}
    columns = ['time', 'theta1', *scale, 'theta5', 'theta6']
    missing = [name for name in columns if name not in header]
    if missing:
        msg = f'{path}: missing column(s) {", ".join(missing)} (need time, {", ".join(DRIVEN)})'
        raise RideError(msg)
    try:
        table = np.array([[float(row[name]) for name in columns] for row in rows])
    except (TypeError, ValueError) as err:
        msg = f'{path}: a value is not a number: {err}'
        raise RideError(msg) from err
    table[:, 2] *= next(iter(scale.values()))
    return table[:, 0], table[:, 1:]
