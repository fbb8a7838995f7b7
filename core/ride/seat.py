"""The seat's motion and what the passenger feels, in the passenger frame.

**Passenger frame.** Origin at the seat point; axes those of the seat body
(the frame after theta6): x forward (the seat point's L10 offset points
there), z along the spine toward the head (the seat hangs L9 below its swing
axis, so z points from the seat up to the axis), y = z x x to the
passenger's left. The passenger feels the specific force f = a - g, with g
the gravitational acceleration (0, 0, -9.80665) m/s^2 in the ground frame,
expressed on these axes: seated upright at rest, f = (0, 0, +1 g). So +f_z
presses the passenger into the seat (eyes down), +f_x pushes them back into
the backrest (eyes back), +f_y pushes them toward their right side.
Accelerations are given in g, the same standard gravity, 9.80665 m/s^2
(:data:`kinestream.core.ride.parameters.STANDARD_GRAVITY`): at rest |f| is
exactly 1 g.

The felt jerk is the time derivative of f on the passenger axes,
d/dt (R^T f) = R^T da/dt + (dR/dt)^T f, what a seat-mounted accelerometer's
rate would read.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from kinestream.core.ride import mechanism
from kinestream.core.ride.parameters import STANDARD_GRAVITY
from kinestream.core.ride.profiles import profile_jets

if TYPE_CHECKING:
    import numpy.typing as npt

    from kinestream.core.ride.parameters import Geometry, Profile

    FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class SeatMotion:
    """The seat along a ride: coordinates and seat-point jets, ground frame (z up).

    Attributes:
        times: (N,) s.
        q: (4, N, 6) jets of the coordinates (:data:`mechanism.COORDINATES`).
        position: (4, N, 3) jet of the seat point: position (m), velocity,
            acceleration and jerk, ground frame.
        rotation: (O, N, 3, 3) jet of ground_R_seat (columns: the passenger axes),
            O = 2 (rotation and rate) or 1 (rotation only).

    """

    times: FloatArray
    q: FloatArray
    position: FloatArray
    rotation: FloatArray

    def velocity(self) -> FloatArray:
        """(N, 3) the seat point's velocity on the passenger axes, m/s."""
        return _on_seat_axes(self.rotation[0], self.position[1])

    def specific_force(self, gravity: FloatArray, *, unit: float = STANDARD_GRAVITY) -> FloatArray:
        """(N, 3) f = a - g on the passenger axes, in units of ``unit`` m/s^2 (g by default).

        Args:
            gravity: (3,) gravitational acceleration, ground frame, m/s^2.
            unit: the unit of the result, m/s^2.

        """
        force = self.position[2] - np.asarray(gravity, dtype=np.float64)
        return _on_seat_axes(self.rotation[0], force) / unit

    def felt_jerk(self, gravity: FloatArray, *, unit: float = STANDARD_GRAVITY) -> FloatArray:
        """(N, 3) d/dt (R^T f) on the passenger axes, in ``unit`` per s (g/s by default)."""
        force = self.position[2] - np.asarray(gravity, dtype=np.float64)
        rate = _on_seat_axes(self.rotation[1], force)
        return (rate + _on_seat_axes(self.rotation[0], self.position[3])) / unit

    def workspace(self) -> Workspace:
        """The space the seat point sweeps over the ride."""
        point = self.position[0]
        radius = np.hypot(point[:, 0], point[:, 1])
        return Workspace(
            lower=point.min(axis=0),
            upper=point.max(axis=0),
            radius=(float(radius.min()), float(radius.max())),
        )


def _on_seat_axes(rotation: FloatArray, vectors: FloatArray) -> FloatArray:
    """(N, 3) ground-frame vectors (N, 3) on the axes of ``rotation`` (N, 3, 3): R^T w."""
    return np.asarray(np.einsum('nji,nj->ni', rotation, vectors), dtype=np.float64)


@dataclass(frozen=True, slots=True)
class Workspace:
    """Extent of the seat point's path, ground frame.

    Attributes:
        lower: (3,) smallest x, y, z, m.
        upper: (3,) largest x, y, z, m.
        radius: smallest and largest distance from the column's axis, m.

    """

    lower: FloatArray
    upper: FloatArray
    radius: tuple[float, float]


def seat_motion(
    geometry: Geometry, driven: FloatArray, times: FloatArray, *, frame_orders: int = 2
) -> SeatMotion:
    """The seat's motion from the driven coordinates' jets (4, N, 4) at ``times`` (N,).

    ``frame_orders``: 2 keeps the seat frame's rotation and its rate (for
    :meth:`SeatMotion.felt_jerk`), 1 the rotation only (enough for velocities
    and specific forces).

    Raises:
        RideError: the trajectory reaches the loop's singularity.

    """
    q = mechanism.coordinates(geometry, driven, times)
    position, rotation = mechanism.seat_chain(geometry, q, frame_orders=frame_orders)
    return SeatMotion(
        times=np.asarray(times, dtype=np.float64), q=q, position=position, rotation=rotation
    )


def profile_motion(
    geometry: Geometry, profile: Profile, times: FloatArray, *, frame_orders: int = 2
) -> SeatMotion:
    """The seat's motion along the source's analytic profiles at ``times`` (s)."""
    return seat_motion(geometry, profile_jets(profile, times), times, frame_orders=frame_orders)
