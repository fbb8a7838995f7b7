"""The WINX mechanism, recursive formulation: the loop solved in closed form, then the chain.

Coordinates (:data:`COORDINATES`), with the ground frame's z up:

- theta1: the column turns about the ground's z (driven);
- theta2: elevation of the actuator cylinder, hinged at height L1 on the
  column, positive up: the cylinder's frame is the column's rotated by
  -theta2 about its y axis, so its x axis points along (cos theta2, 0, sin theta2);
- s: the rod's stroke along the cylinder's x axis (driven); the rod end is at
  L3 + s + L4 from the cylinder pivot;
- theta4: elevation of the main arm, hinged at height L2 (same convention);
  the rod end is joined to the arm at L5 from its pivot, which closes the
  loop (two equations in the column's x-z plane);
- theta5: the rotor turns about the arm's z axis at the hub, which is
  (L5 + L6 cos phi1, 0, L6 sin phi1) along the arm (driven);
- theta6: the seat swings about its y axis, at (L7 + L8 cos phi2, L8 sin phi2, 0)
  in the rotor's frame, turned by phi2 about z (driven).

The seat point is at (L10, 0, -L9) in the seat's frame, whose axes are the
passenger's (:mod:`kinestream.core.ride.seat`).

The loop has the closed form, with d = L3 + s + L4 and h = L2 - L1::

    sin theta4 = (d^2 - L5^2 - h^2) / (2 L5 h)
    sin theta2 = (d^2 + h^2 - L5^2) / (2 h d)

on the branch cos theta4 > 0 (the arm points outward). Its Jacobian with
respect to (theta2, theta4) has determinant d L5 sin(theta2 - theta4): it is
singular when cylinder and arm align, which happens at the end of the
stroke, s = L5 + h - L3 - L4 (85.05 cm), both vertical.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from kinestream.core.errors import RideError
from kinestream.core.ride import jets

if TYPE_CHECKING:
    import numpy.typing as npt

    from kinestream.core.ride.parameters import Geometry

    FloatArray = npt.NDArray[np.float64]

COORDINATES = ('theta1', 'theta2', 's', 'theta4', 'theta5', 'theta6')
DRIVEN = ('theta1', 's', 'theta5', 'theta6')
DRIVEN_INDEX = tuple(COORDINATES.index(name) for name in DRIVEN)
# |sin(theta2 - theta4)| below this: the loop's Jacobian has lost rank (0.06 degree from aligned)
SINGULAR = 1e-3
X, Y, Z = 0, 1, 2


def _arcsine(u: FloatArray) -> FloatArray:
    """The jet of arcsin(u(t)) from u's jet (4, N), |u| < 1."""
    root = np.sqrt(1.0 - u[0] ** 2)
    derivatives = np.stack(
        [np.arcsin(u[0]), 1 / root, u[0] / root**3, (1 + 2 * u[0] ** 2) / root**5]
    )
    return jets.compose(derivatives, u)


def solve_loop(geometry: Geometry, stroke: FloatArray, times: FloatArray) -> FloatArray:
    """(4, N, 2) jets of theta2 and theta4 from the stroke's jet, in closed form.

    Args:
        geometry: the ride's lengths.
        stroke: (4, N) jet of s, m.
        times: (N,) the instants, s (to name the first singular one).

    Raises:
        RideError: at some instant the loop does not close or is singular
            (cylinder and arm aligned); the message gives the first such time.

    """
    g = geometry
    h = g.pivots
    d = stroke.copy()
    d[0] += g.closed_rod
    # sin theta4 = (d^2 - L5^2 - h^2) / (2 L5 h), sin theta2 = (d + (h^2 - L5^2) / d) / (2 h)
    squared = jets.compose(np.stack([d[0] ** 2, 2 * d[0], np.full_like(d[0], 2.0), 0 * d[0]]), d)
    sin4 = squared / (2 * g.L5 * h)
    sin4[0] -= (g.L5**2 + h**2) / (2 * g.L5 * h)
    c = h**2 - g.L5**2
    inverse = np.stack([1 / d[0], -1 / d[0] ** 2, 2 / d[0] ** 3, -6 / d[0] ** 4])
    sin2 = (d + c * jets.compose(inverse, d)) / (2 * h)
    with np.errstate(invalid='ignore'):
        theta4, theta2 = _arcsine(sin4), _arcsine(sin2)
        alignment = np.abs(np.sin(theta2[0] - theta4[0]))
    bad = ~(np.abs(sin4[0]) < 1) | ~(np.abs(sin2[0]) < 1) | ~(alignment >= SINGULAR)
    if bad.any():
        first = int(np.argmax(bad))
        msg = (
            f'ride: at t = {times[first]:.3f} s the stroke s = {stroke[0, first]:.4f} m '
            f'reaches the loop singularity (cylinder and arm aligned at '
            f's = {g.singular_stroke:.4f} m) or beyond it; refusing the trajectory'
        )
        raise RideError(msg)
    return np.stack([theta2, theta4], axis=2)


def coordinates(geometry: Geometry, driven: FloatArray, times: FloatArray) -> FloatArray:
    """(4, N, 6) jets of every coordinate, in :data:`COORDINATES` order, from the driven ones.

    Args:
        geometry: the ride's lengths.
        driven: (4, N, 4) jets of theta1, s, theta5, theta6 (:data:`DRIVEN`).
        times: (N,) instants, s.

    """
    q = np.zeros((jets.ORDER, driven.shape[1], len(COORDINATES)))
    q[:, :, list(DRIVEN_INDEX)] = driven
    q[:, :, [1, 3]] = solve_loop(geometry, driven[:, :, 1], times)
    return q


def seat_chain(
    geometry: Geometry, q: FloatArray, *, frame_orders: int = 2
) -> tuple[FloatArray, FloatArray]:
    """Jets of the seat point's position (4, N, 3) and of the seat frame's rotation (O, N, 3, 3).

    Both in the ground frame; the rotation's columns are the seat axes
    (ground_R_seat = R_z(theta1) R_y(-theta4) R_z(theta5) R_z(phi2) R_y(theta6)).
    ``q`` is (4, N, 6), :data:`COORDINATES` order. The rotation's jet stops
    at order ``frame_orders - 1`` (the rotation and its rate by default).
    """
    g = geometry
    count = q.shape[1]
    # the seat point and the seat's three axes, each in the seat frame...
    point = jets.constant(np.array([[g.L10], [0.0], [-g.L9]]), count)
    axes = jets.constant(np.eye(3), count)[:frame_orders]
    phi2 = jets.constant(np.float64(g.phi2), 1)
    # ...then carried out to the ground frame, joint by joint; offsets move the point only
    steps = (
        (Y, q[:, :, 5], 1.0, None),
        (Z, phi2, 1.0, (g.L7 + g.L8 * np.cos(g.phi2), g.L8 * np.sin(g.phi2), 0.0)),
        (Z, q[:, :, 4], 1.0, (g.L5 + g.L6 * np.cos(g.phi1), 0.0, g.L6 * np.sin(g.phi1))),
        (Y, q[:, :, 3], -1.0, (0.0, 0.0, g.L2)),
        (Z, q[:, :, 0], 1.0, None),
    )
    for axis, angle, sign, offset in steps:
        point = jets.rotate(axis, angle, point, sign=sign)
        axes = jets.rotate(axis, angle, axes, sign=sign)
        if offset is not None:
            point[0, :, :, 0] += offset
    return point[:, :, :, 0], axes
