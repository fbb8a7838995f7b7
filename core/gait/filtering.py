"""Smoothing and differentiation of coordinate trajectories (time is axis 0).

Offline (whole trials): OpenSim's procedure for inverse dynamics, reproduced
step by step: pad each column by half its length with its reflection about the
end points (value and slope kept), low-pass it with a third-order Butterworth
filter run forward then backward (zero phase; 6 Hz by default), then
differentiate an interpolating quintic spline through the filtered samples.

Streaming: :class:`CausalDifferentiator`, a Savitzky-Golay fit over a sliding
window, estimated at the window centre: a fixed lag of half a window.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from scipy.interpolate import make_interp_spline
from scipy.linalg import hankel
from scipy.signal import butter, lfilter, savgol_coeffs

if TYPE_CHECKING:
    import numpy.typing as npt

    FloatArray = npt.NDArray[np.float64]

#: OpenSim's inverse dynamics tool low-passes coordinates at 6 Hz.
DEFAULT_CUTOFF = 6.0  # Hz
BUTTERWORTH_ORDER = 3
SPLINE_DEGREE = 5


def reflect_pad(times: FloatArray, values: FloatArray, count: int) -> tuple[FloatArray, FloatArray]:
    """Extend (N,) times and (N, ...) values by ``count`` samples at each end.

    The extension is the signal reflected about its end point and negated
    (x[-k] = 2 x[0] - x[k]), which keeps the value and the slope at the ends.
    """
    if not 0 <= count < len(times):
        msg = f'pad of {count} samples: expected 0 to {len(times) - 1} for {len(times)} samples'
        raise ValueError(msg)
    if count == 0:
        return times, values
    head = slice(count, 0, -1)
    tail = slice(-2, -count - 2, -1)
    padded_times = np.concatenate([2 * times[0] - times[head], times, 2 * times[-1] - times[tail]])
    padded = np.concatenate([2 * values[0] - values[head], values, 2 * values[-1] - values[tail]])
    return padded_times, padded


def butterworth_zero_phase(
    values: FloatArray, rate: float, cutoff: float = DEFAULT_CUTOFF
) -> FloatArray:
    """Third-order Butterworth low-pass of (N, ...) samples at ``rate`` Hz, forward then backward.

    As OpenSim's Signal::LowpassIIR: each pass starts from its first three
    samples taken as already filtered. A cutoff at or above Nyquist is lowered
    to 0.49 of the sampling rate.
    """
    cutoff = min(cutoff, 0.49 * rate)
    b, a = butter(BUTTERWORTH_ORDER, cutoff, fs=rate)
    return _one_pass(_one_pass(values, b, a)[::-1], b, a)[::-1]


def _one_pass(values: FloatArray, b: FloatArray, a: FloatArray) -> FloatArray:
    """One forward pass over (N, ...) samples, every column at once, its first samples kept.

    The filter's state before sample ``head`` is the one its past inputs and
    outputs would leave, both taken as those first samples (scipy's lfiltic
    with y = x): for the transposed direct form that state is the Hankel
    matrix of b - a applied to them, newest first.
    """
    head = BUTTERWORTH_ORDER
    out = np.array(values, dtype=np.float64, copy=True)
    if len(values) <= head:
        return out
    flat = out.reshape(len(values), -1)
    state = hankel((b - a)[1:] / a[0]) @ flat[head - 1 :: -1]
    flat[head:], _ = lfilter(b, a, flat[head:], axis=0, zi=state)
    return out


def spline_derivatives(
    times: FloatArray, values: FloatArray, at: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Value, first and second derivatives at ``at`` of the quintic spline through the samples."""
    spline = make_interp_spline(times, values, k=SPLINE_DEGREE, axis=0)
    return spline(at), spline(at, 1), spline(at, 2)


def smooth_and_differentiate(
    times: FloatArray, values: FloatArray, *, cutoff: float | None = DEFAULT_CUTOFF
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """OpenSim's offline route: pad, zero-phase low-pass, quintic spline derivatives.

    Args:
        times: (N,) sample times, s, uniform.
        values: (N, C) samples.
        cutoff: low-pass cutoff, Hz; None or <= 0 for no filtering (and no padding).

    Returns:
        times (M,), values, first and second derivatives (M, C) at the padded
        sample times (M = N + 2 floor(N / 2) when filtered).

    """
    times = np.asarray(times, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    steps = np.diff(times)
    if len(times) < SPLINE_DEGREE + 1 or np.any(steps <= 0):
        msg = f'{len(times)} samples: need at least {SPLINE_DEGREE + 1}, at increasing times'
        raise ValueError(msg)
    if cutoff is not None and cutoff > 0:
        rate = 1.0 / float(np.min(steps))
        times, values = reflect_pad(times, values, len(times) // 2)
        values = butterworth_zero_phase(values, rate, cutoff)
    q, qd, qdd = spline_derivatives(times, values, times)
    return times, q, qd, qdd


class CausalDifferentiator:
    """Streaming smoothing and differentiation with a fixed lag (Savitzky-Golay).

    Each new sample completes a window of ``window`` samples; a polynomial of
    degree ``degree`` fitted to it by least squares gives value, velocity and
    acceleration at the window's centre. The estimate is thus for the sample
    ``(window - 1) / 2`` periods back: a fixed lag of ``lag`` s at a uniform
    ``rate``, and the output stamp is that sample's time.

    Args:
        rate: sampling rate, Hz.
        window: odd number of samples, at least ``degree + 2``.
        degree: polynomial degree (2: accelerations are the fit's curvature).

    """

    def __init__(self, rate: float, *, window: int = 9, degree: int = 2) -> None:
        if window % 2 == 0 or window < degree + 2 or degree < 2:  # noqa: PLR2004
            msg = f'window {window}, degree {degree}: need an odd window >= degree + 2, degree >= 2'
            raise ValueError(msg)
        self.rate = rate
        self.window = window
        self.lag = (window - 1) / 2 / rate
        center = (window - 1) // 2
        step = 1.0 / rate
        self._coefficients = np.stack(
            [
                savgol_coeffs(window, degree, deriv=d, delta=step, pos=center, use='dot')
                for d in range(3)
            ]
        )  # (3, window): value, first, second derivative
        self._times: list[float] = []
        self._values: list[FloatArray] = []

    def push(
        self, time: float, value: FloatArray
    ) -> tuple[float, FloatArray, FloatArray, FloatArray] | None:
        """Add a sample at ``time`` s; once the window is full, the centred (time, q, qd, qdd)."""
        self._times.append(time)
        self._values.append(np.asarray(value, dtype=np.float64))
        if len(self._times) > self.window:
            del self._times[0], self._values[0]
        if len(self._times) < self.window:
            return None
        stacked = np.stack(self._values)  # (window, n)
        q, qd, qdd = self._coefficients @ stacked
        return self._times[(self.window - 1) // 2], q, qd, qdd

    def reset(self) -> None:
        """Forget the samples (after a gap or a seek)."""
        self._times.clear()
        self._values.clear()
