"""Compiled kernel of the muscle paths' lengths and moment arms (numba).

:meth:`kinestream.core.muscles.paths.MusclePaths.frame` gets the path points
in ground and the joints' Jacobians from Pinocchio; what is left, a few
segments per muscle and a wrench per point on its joint, is a loop over
a few hundred points where numpy's cost per call (two dozen calls of 5-20 us
a frame) was most of the frame. Compiled on first use, cached on disk.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numba
import numpy as np

if TYPE_CHECKING:
    import numpy.typing as npt

    FloatArray = npt.NDArray[np.float64]
    IntArray = npt.NDArray[np.intp]
    BoolArray = npt.NDArray[np.bool_]


@numba.njit(cache=True)
def lengths_and_arms(  # noqa: PLR0917 - numba compiles positional parameters only
    positions: FloatArray,
    chosen: IntArray,
    muscle_of: IntArray,
    joint_of: IntArray,
    jacobian: FloatArray,
    masks: FloatArray,
    drivers: IntArray,
    slopes: FloatArray,
    n_muscles: int,
    n_coordinates: int,
) -> tuple[FloatArray, FloatArray, FloatArray, BoolArray]:
    """Path lengths, moment arms, each point's pull and the muscles with a zero-length segment.

    Args:
        positions: (P, 3) the path points in ground, m.
        chosen: (C,) the active points, in path order (a muscle's points together).
        muscle_of: (P,) each point's muscle.
        joint_of: (P,) each point's joint (row of ``masks``).
        jacobian: (6, nv) Pinocchio's joint Jacobians (``data.J``): linear then
            angular, ground axes about the ground origin.
        masks: (J, nv) 1 on the dofs that move each joint.
        drivers: (nv,) the coordinate driving each dof.
        slopes: (nv,) d q_pin / d q of each dof with respect to its coordinate.
        n_muscles: M.
        n_coordinates: n.

    Returns:
        (M,) lengths, m; (M, n) moment arms -dL/dq, m (m/m for translations);
        (P, 3) the unit vectors of the segments ending at each point less those
        starting there (dL = pull . dp); (M,) True for a muscle with a
        zero-length segment (its arms are then not computed).

    A segment from A to B, unit vector u, lengthens at u . (v_B - v_A); a point
    p on a joint moves at v_O + w x p, so pull . v_p = [pull, p x pull] . J v.

    """
    lengths = np.zeros(n_muscles)
    pulls = np.zeros(positions.shape)
    zero = np.zeros(n_muscles, dtype=np.bool_)
    for i in range(chosen.shape[0] - 1):
        a, b = chosen[i], chosen[i + 1]
        muscle = muscle_of[a]
        if muscle_of[b] != muscle:
            continue
        dx = positions[b, 0] - positions[a, 0]
        dy = positions[b, 1] - positions[a, 1]
        dz = positions[b, 2] - positions[a, 2]
        norm = np.sqrt(dx * dx + dy * dy + dz * dz)
        if norm == 0.0:
            zero[muscle] = True
            continue
        lengths[muscle] += norm
        pulls[b, 0] += dx / norm
        pulls[b, 1] += dy / norm
        pulls[b, 2] += dz / norm
        pulls[a, 0] -= dx / norm
        pulls[a, 1] -= dy / norm
        pulls[a, 2] -= dz / norm
    arms = np.zeros((n_muscles, n_coordinates))
    for p in range(positions.shape[0]):
        fx, fy, fz = pulls[p, 0], pulls[p, 1], pulls[p, 2]
        if fx == 0.0 and fy == 0.0 and fz == 0.0:
            continue
        x, y, z = positions[p, 0], positions[p, 1], positions[p, 2]
        # the moment of the pull about the ground origin
        mx, my, mz = y * fz - z * fy, z * fx - x * fz, x * fy - y * fx
        muscle, joint = muscle_of[p], joint_of[p]
        for k in range(jacobian.shape[1]):
            if masks[joint, k] == 0.0:
                continue
            rate = (
                fx * jacobian[0, k]
                + fy * jacobian[1, k]
                + fz * jacobian[2, k]
                + mx * jacobian[3, k]
                + my * jacobian[4, k]
                + mz * jacobian[5, k]
            )
            arms[muscle, drivers[k]] -= rate * slopes[k]
    return lengths, arms, pulls, zero
