"""Compiled evaluation of OpenSim's SimmSplines (numba), many at once.

A frame of muscle paths or of coupled coordinates evaluates a few dozen
splines, each at one x: in Python each costs a few microseconds of
interpreter, here the whole set one call.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numba
import numpy as np

if TYPE_CHECKING:
    import numpy.typing as npt

    FloatArray = npt.NDArray[np.float64]
    IntArray = npt.NDArray[np.intp]


@numba.njit(cache=True)
def simm_values(  # noqa: PLR0917 - numba compiles positional parameters only
    x: FloatArray,
    knots: FloatArray,
    values: FloatArray,
    b: FloatArray,
    c: FloatArray,
    d: FloatArray,
    counts: IntArray,
) -> FloatArray:
    """(E, 3) value, first and second derivative of E splines, each at its own x (E,).

    Spline e is row e of the (E, K) tables: its ``counts[e]`` knots, values
    and coefficients (y + b dx + c dx^2 + d dx^3 from each knot); outside its
    knots, the straight line of the end slope.
    """
    out = np.empty((x.shape[0], 3))
    for e in range(x.shape[0]):
        n = counts[e]
        at = x[e]
        if at < knots[e, 0] or at > knots[e, n - 1]:
            end = 0 if at < knots[e, 0] else n - 1
            out[e, 0] = values[e, end] + (at - knots[e, end]) * b[e, end]
            out[e, 1] = b[e, end]
            out[e, 2] = 0.0
            continue
        i = np.searchsorted(knots[e, :n], at, side='right') - 1
        i = min(max(i, 0), n - 2)
        dx = at - knots[e, i]
        out[e, 0] = values[e, i] + dx * (b[e, i] + dx * (c[e, i] + dx * d[e, i]))
        out[e, 1] = b[e, i] + dx * (2.0 * c[e, i] + 3.0 * dx * d[e, i])
        out[e, 2] = 2.0 * c[e, i] + 6.0 * d[e, i] * dx
    return out


@numba.njit(cache=True)
def substituted(  # noqa: PLR0917 - numba compiles positional parameters only
    x: FloatArray,
    at: IntArray,
    knots: FloatArray,
    values: FloatArray,
    b: FloatArray,
    c: FloatArray,
    d: FloatArray,
    counts: IntArray,
) -> FloatArray:
    """(3, n): x (n,) with spline e applied to x[at[e]], and the first and second derivatives.

    Row 0 is x with those E entries replaced by their splines' values; rows 1
    and 2 are 1 and 0 elsewhere (the derivatives of the identity) and the
    splines' derivatives at those entries. The tables as :func:`simm_values`'.
    """
    out = np.empty((3, x.shape[0]))
    out[0] = x
    out[1] = 1.0
    out[2] = 0.0
    splines = simm_values(x[at], knots, values, b, c, d, counts)
    for e in range(at.shape[0]):
        out[0, at[e]] = splines[e, 0]
        out[1, at[e]] = splines[e, 1]
        out[2, at[e]] = splines[e, 2]
    return out
