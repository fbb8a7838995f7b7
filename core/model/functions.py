"""OpenSim's one-variable functions, vectorised, with first and second derivatives.

A joint's transform axes and moving path points are functions of one
coordinate: constants, linear functions, multiplier functions and splines.
:class:`SimmSpline` is the cubic spline of SIMM and OpenSim (Forsythe, Malcolm
and Moler's end conditions: the third derivative at each end matches that of
the cubic through the four end knots), extrapolated linearly outside its knots.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

import numpy as np
from scipy.interpolate import CubicSpline

from kinestream.core.model import spline_kernels

if TYPE_CHECKING:
    from collections.abc import Sequence

    import numpy.typing as npt

    FloatArray = npt.NDArray[np.float64]
    IntArray = npt.NDArray[np.intp]

#: Fewer knots than this make a SimmSpline a straight line between them.
SPLINE_MIN_KNOTS = 3
#: The FMM end conditions use the four end knots.
FMM_END_KNOTS = 4


class Function(Protocol):
    """f(x) with derivatives, elementwise over an array of x."""

    def __call__(self, x: FloatArray, derivative: int = 0) -> FloatArray:
        """F (derivative 0), f' (1) or f'' (2) at every x."""
        ...


@dataclass(frozen=True, slots=True)
class Constant:
    """f(x) = value."""

    value: float

    def __call__(self, x: FloatArray, derivative: int = 0) -> FloatArray:
        """Value (derivative 0), first (1) or second (2) derivative at every x."""
        return np.full(np.shape(x), self.value if derivative == 0 else 0.0)


@dataclass(frozen=True, slots=True)
class Linear:
    """f(x) = slope x + intercept."""

    slope: float
    intercept: float = 0.0

    def __call__(self, x: FloatArray, derivative: int = 0) -> FloatArray:
        """Value (derivative 0), first (1) or second (2) derivative at every x."""
        x = np.asarray(x, dtype=np.float64)
        if derivative == 0:
            return self.slope * x + self.intercept
        return np.full(x.shape, self.slope if derivative == 1 else 0.0)


@dataclass(frozen=True, slots=True)
class Multiplier:
    """f(x) = scale g(x)."""

    scale: float
    function: Function

    def __call__(self, x: FloatArray, derivative: int = 0) -> FloatArray:
        """Value (derivative 0), first (1) or second (2) derivative at every x."""
        return self.scale * self.function(x, derivative)


@dataclass(frozen=True, slots=True)
class Polynomial:
    """f(x) = c0 x^n + ... + cn (coefficients highest order first, as OpenSim writes them)."""

    coefficients: tuple[float, ...]

    def __call__(self, x: FloatArray, derivative: int = 0) -> FloatArray:
        """Value (derivative 0), first (1) or second (2) derivative at every x."""
        poly = np.polynomial.Polynomial(self.coefficients[::-1]).deriv(derivative)
        return np.asarray(poly(np.asarray(x, dtype=np.float64)), dtype=np.float64)


@dataclass(frozen=True, slots=True)
class PiecewiseLinear:
    """Straight lines between knots, continued with the end slopes."""

    x: tuple[float, ...]
    y: tuple[float, ...]

    def __call__(self, x: FloatArray, derivative: int = 0) -> FloatArray:
        """Value (derivative 0), first (1) or second (2) derivative at every x."""
        knots, values = np.asarray(self.x), np.asarray(self.y)
        slopes = np.diff(values) / np.diff(knots)
        segment = np.clip(np.searchsorted(knots, x, side='right') - 1, 0, len(slopes) - 1)
        if derivative == 0:
            return np.asarray(values[segment] + slopes[segment] * (x - knots[segment]))
        return np.asarray(slopes[segment] if derivative == 1 else np.zeros(np.shape(x)))


@dataclass(frozen=True, slots=True)
class NaturalSpline:
    """A natural cubic spline through the knots."""

    x: tuple[float, ...]
    y: tuple[float, ...]

    def __call__(self, x: FloatArray, derivative: int = 0) -> FloatArray:
        """Value (derivative 0), first (1) or second (2) derivative at every x."""
        spline = CubicSpline(self.x, self.y, bc_type='natural')
        return np.asarray(spline(np.asarray(x, dtype=np.float64), derivative))


@dataclass(frozen=True, slots=True)
class SimmSpline:
    """OpenSim's SimmSpline; coefficients per knot: y + b dx + c dx^2 + d dx^3."""

    x: tuple[float, ...]
    y: tuple[float, ...]
    _coefficients: tuple[FloatArray, FloatArray, FloatArray] = field(
        init=False, repr=False, compare=False
    )
    #: knots, values, b, c, d as (1, K) rows and the count (1,): :class:`FunctionBank`'s table
    table: tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, IntArray] = field(
        init=False, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        coefficients = fmm_coefficients(self.x, self.y)
        object.__setattr__(self, '_coefficients', coefficients)
        rows = (np.asarray(self.x), np.asarray(self.y), *coefficients)
        table = tuple(np.asarray(r, dtype=np.float64)[None, :] for r in rows)
        object.__setattr__(self, 'table', (*table, np.array([len(self.x)], dtype=np.intp)))

    def one(self, x: float) -> tuple[float, float, float]:
        """Value, first and second derivative at one x, as floats."""
        f, d1, d2 = spline_kernels.simm_values(np.array([x], dtype=np.float64), *self.table)[0]
        return float(f), float(d1), float(d2)

    def __call__(self, x: FloatArray, derivative: int = 0) -> FloatArray:
        """Value (derivative 0), first (1) or second (2) derivative at every x."""
        return self.all(x)[derivative]

    def all(self, x: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Value, first and second derivative at every x, from one search of the knots."""
        if np.size(x) == 1:  # one frame (streaming): the compiled evaluation of one point
            f, d1, d2 = self.one(float(np.asarray(x).reshape(-1)[0]))
            shape = np.shape(x)
            return np.full(shape, f), np.full(shape, d1), np.full(shape, d2)
        knots, values = np.asarray(self.x), np.asarray(self.y)
        b, c, d = self._coefficients
        x = np.asarray(x, dtype=np.float64)
        i = np.clip(np.searchsorted(knots, x, side='right') - 1, 0, len(knots) - 2)
        dx = x - knots[i]
        inside = (x >= knots[0]) & (x <= knots[-1])
        # outside the knots: the straight line of the end slope
        end = np.where(x < knots[0], 0, len(knots) - 1)
        value = np.where(
            inside,
            values[i] + dx * (b[i] + dx * (c[i] + dx * d[i])),
            values[end] + (x - knots[end]) * b[end],
        )
        first = np.where(inside, b[i] + dx * (2.0 * c[i] + 3.0 * dx * d[i]), b[end])
        second = np.where(inside, 2.0 * c[i] + 6.0 * d[i] * dx, 0.0)
        return value, first, second


def value_and_derivatives(
    function: Function, x: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """f, f' and f'' at every x, in one pass when the function can."""
    if isinstance(function, Multiplier):
        f, d1, d2 = value_and_derivatives(function.function, x)
        return function.scale * f, function.scale * d1, function.scale * d2
    if isinstance(function, SimmSpline):
        return function.all(x)
    return function(x), function(x, 1), function(x, 2)


class FunctionBank:
    """Functions of one variable, evaluated together, each at its own x.

    Splines (scaled by multipliers or not) go through one compiled call
    (:func:`kinestream.core.model.spline_kernels.simm_values`), linear functions
    and constants are vectorised, any other function is evaluated alone.

    Args:
        functions: the E functions.

    """

    def __init__(self, functions: Sequence[Function]) -> None:
        self.size = len(functions)
        unscaled = [_unscaled(f) for f in functions]
        # the scales folded into the splines' tables and the lines' coefficients
        self._splines = np.array(
            [isinstance(f, SimmSpline) for _, f in unscaled], dtype=np.intp
        ).nonzero()[0]
        splines = [(scale, f) for scale, f in unscaled if isinstance(f, SimmSpline)]
        width = max((len(f.x) for _, f in splines), default=1)

        def row(r: int) -> FloatArray:
            scaled = [
                (scale if r else 1.0) * np.pad(f.table[r][0], (0, width - len(f.x)), mode='edge')
                for scale, f in splines
            ]
            return np.stack(scaled) if scaled else np.zeros((0, width))

        counts = np.array([len(f.x) for _, f in splines], dtype=np.intp)
        self._table: tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, IntArray] = (
            row(0),
            row(1),
            row(2),
            row(3),
            row(4),
            counts,
        )
        self._slopes = np.array(
            [scale * f.slope if isinstance(f, Linear) else 0.0 for scale, f in unscaled]
        )
        self._intercepts = np.array(
            [
                scale * f.intercept
                if isinstance(f, Linear)
                else scale * f.value
                if isinstance(f, Constant)
                else 0.0
                for scale, f in unscaled
            ]
        )
        self._others = [
            (e, scale, f)
            for e, (scale, f) in enumerate(unscaled)
            if not isinstance(f, SimmSpline | Linear | Constant)
        ]
        if self._splines.size:  # the compiled kernels loaded now, not at a stream's first frame
            self(np.zeros(self.size))
            self.substituted(np.zeros(self.size), np.arange(self.size))

    def __call__(self, x: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """f, f' and f'' (E,) each of the functions, function e at x[e] (E,)."""
        if self._splines.size == self.size:  # splines only (paths, couplings): one call
            at = np.ascontiguousarray(x, dtype=np.float64)
            out = spline_kernels.simm_values(at, *self._table)
            return out[:, 0], out[:, 1], out[:, 2]
        value = self._slopes * x + self._intercepts  # the lines and constants; 0 elsewhere
        first = self._slopes.copy()
        second = np.zeros(self.size)
        if self._splines.size:
            out = spline_kernels.simm_values(x[self._splines], *self._table)
            value[self._splines], first[self._splines], second[self._splines] = out.T
        for e, scale, function in self._others:
            f, d1, d2 = value_and_derivatives(function, x[e : e + 1])
            value[e], first[e], second[e] = scale * f[0], scale * d1[0], scale * d2[0]
        return value, first, second

    def substituted(self, x: FloatArray, at: IntArray) -> FloatArray:
        """(3, n): x (n,) with function e applied to x[at[e]] (E,), and both derivatives.

        Row 0 is x with those entries replaced by the functions' values, rows 1
        and 2 the derivatives (1 and 0 at the other entries): a coupled
        model's configuration from its coordinates, in one compiled call when
        every function is a spline.
        """
        if self._splines.size == self.size:
            at = np.ascontiguousarray(at, dtype=np.intp)
            return np.asarray(
                spline_kernels.substituted(
                    np.ascontiguousarray(x, dtype=np.float64), at, *self._table
                )
            )
        out = np.stack([np.array(x, dtype=np.float64), np.ones(len(x)), np.zeros(len(x))])
        out[:, at] = np.stack(self(np.asarray(x, dtype=np.float64)[at]))
        return out


def _unscaled(function: Function) -> tuple[float, Function]:
    """(scale, g) with ``function`` = scale g and g not a Multiplier."""
    if isinstance(function, Multiplier):
        scale, inner = _unscaled(function.function)
        return function.scale * scale, inner
    return 1.0, function


def fmm_coefficients(
    x: tuple[float, ...], y: tuple[float, ...]
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """b, c, d of the Forsythe-Malcolm-Moler cubic spline through (x, y), shape (n,) each."""
    knots, values = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    n = len(knots)
    if n < 2 or knots.shape != values.shape or np.any(np.diff(knots) <= 0):  # noqa: PLR2004
        msg = f'spline knots {x}: need at least 2, strictly increasing, as many as values'
        raise ValueError(msg)
    if n < SPLINE_MIN_KNOTS:
        slope = (values[1] - values[0]) / (knots[1] - knots[0])
        return np.full(n, slope), np.zeros(n), np.zeros(n)
    h = np.diff(knots)
    slopes = np.diff(values) / h
    # tridiagonal system for sigma (c / 3 after scaling), FMM's formulation
    diag = np.empty(n)
    rhs = np.zeros(n)
    diag[1:-1] = 2.0 * (h[:-1] + h[1:])
    rhs[1:-1] = slopes[1:] - slopes[:-1]
    diag[0], diag[-1] = -h[0], -h[-1]
    if n >= FMM_END_KNOTS:
        first = rhs[2] / (knots[3] - knots[1]) - rhs[1] / (knots[2] - knots[0])
        last = rhs[-2] / (knots[-1] - knots[-3]) - rhs[-3] / (knots[-2] - knots[-4])
        rhs[0] = first * h[0] ** 2 / (knots[3] - knots[0])
        rhs[-1] = -last * h[-1] ** 2 / (knots[-1] - knots[-4])
    for i in range(1, n):  # forward elimination (off-diagonals are h)
        t = h[i - 1] / diag[i - 1]
        diag[i] -= t * h[i - 1]
        rhs[i] -= t * rhs[i - 1]
    sigma = np.empty(n)
    sigma[-1] = rhs[-1] / diag[-1]
    for i in range(n - 2, -1, -1):
        sigma[i] = (rhs[i] - h[i] * sigma[i + 1]) / diag[i]
    b = np.empty(n)
    d = np.empty(n)
    b[:-1] = slopes - h * (sigma[1:] + 2.0 * sigma[:-1])
    b[-1] = slopes[-1] + h[-1] * (sigma[-2] + 2.0 * sigma[-1])
    d[:-1] = (sigma[1:] - sigma[:-1]) / h
    d[-1] = d[-2]
    return b, 3.0 * sigma, d
