"""Time jets: a quantity and its first three time derivatives, over many instants at once.

A jet of a quantity x(t) is an array of shape (4, N, ...): x, dx/dt, d2x/dt2
and d3x/dt3 at N instants (time is axis 1, after the derivative order). The
ride's kinematics are built from jets, so the seat's position, velocity,
acceleration and jerk come out of one analytic pass (no finite differences),
vectorised over the whole ride.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import numpy.typing as npt

    FloatArray = npt.NDArray[np.float64]

ORDER = 4  # value and three derivatives
_BINOMIAL = ((1,), (1, 1), (1, 2, 1), (1, 3, 3, 1))


def constant(value: FloatArray | float, count: int) -> FloatArray:
    """(4, N, ...) the jet of a constant."""
    value = np.asarray(value, dtype=np.float64)
    jet = np.zeros((ORDER, count, *value.shape))
    jet[0] = value
    return jet


def compose(derivatives: FloatArray, inner: FloatArray) -> FloatArray:
    """The jet of f(u(t)) from f and its first three derivatives at u, and u's jet (Faa di Bruno).

    Args:
        derivatives: (4, N) f(u), f'(u), f''(u), f'''(u).
        inner: (4, N) u's jet.

    """
    f0, f1, f2, f3 = derivatives
    _, u1, u2, u3 = inner
    return np.stack([f0, f1 * u1, f2 * u1**2 + f1 * u2, f3 * u1**3 + 3 * f2 * u1 * u2 + f1 * u3])


def rotate(axis: int, angle: FloatArray, vectors: FloatArray, *, sign: float = 1.0) -> FloatArray:
    """The jet of vectors rotated by ``sign * angle`` about a frame axis: y = R(angle) w.

    With K the axis' cross-product matrix, dR/dt = R K dtheta/dt, so every
    derivative of y is R applied to a combination of w's derivatives and
    their quarter-turns K w (K^2 = -1 in the plane of rotation). In that plane
    a vector is a complex number and K multiplies it by i:
    u1 = w1 + i t1 w0, u2 = w2 + 2 i t1 w1 + (i t2 - t1^2) w0,
    u3 = w3 + 3 i t1 w2 + 3 (i t2 - t1^2) w1 + (i (t3 - t1^3) - 3 t1 t2) w0,
    and y_k = e^(i theta) u_k.

    Args:
        axis: 0, 1 or 2 for x, y, z.
        angle: (4, N) the angle's jet, rad (or (4, 1) for a constant angle).
        vectors: (O, N, 3, K) jets of K vectors, their components on axis 2, up to
            order O - 1 (O <= 4: higher orders are not needed, or not wanted).
        sign: +1, or -1 for a rotation about the negative axis.

    """
    orders = vectors.shape[0]
    theta = sign * np.asarray(angle, dtype=np.float64)[:orders, :, None]
    i, j = ((1, 2), (2, 0), (0, 1))[axis]
    w = np.empty(vectors[:, :, i].shape, dtype=np.complex128)
    w.real, w.imag = vectors[:, :, i], vectors[:, :, j]
    u = [w[0]]
    if orders > 1:
        t1 = theta[1]
        u.append(w[1] + 1j * t1 * w[0])
    if orders > 2:  # noqa: PLR2004 - the second derivative
        t2 = theta[2]
        second = 1j * t2 - t1**2
        u.append(w[2] + 2j * t1 * w[1] + second * w[0])
    if orders > 3:  # noqa: PLR2004 - the third derivative
        third = 1j * (theta[3] - t1**3) - 3 * t1 * t2
        u.append(w[3] + 3j * t1 * w[2] + 3 * second * w[1] + third * w[0])
    y = np.exp(1j * theta[0]) * np.stack(u)
    rotated = vectors.copy()
    rotated[:, :, i] = y.real
    rotated[:, :, j] = y.imag
    return rotated
