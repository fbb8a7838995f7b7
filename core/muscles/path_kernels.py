"""Compiled kernel of the muscle paths' lengths and moment arms (numba).

:meth:`kinestream.core.muscles.paths.MusclePaths.frame` gets the joints'
placements and Jacobians from Pinocchio; what is left, a few points and
segments per muscle and a wrench per point on its joint, is a loop over a
few hundred points where numpy's cost per call (two dozen calls of 5-20 us a
frame) was most of the frame. Compiled on first use, cached on disk.

The arguments come in four tuples:

- ``frames``: (J, 3, 3) rotations and (J, 3) origins of the joints in ground
  (``oMi``); (P,) each point's joint; (P, 3, 3) and (P, 3) its body's frame in
  its joint's.
- ``path``: (P, 3) each point in its body, m; (C,) the active points, in path
  order (a muscle's points together); (P,) each point's muscle.
- ``dofs``: (6, nv) Pinocchio's joint Jacobians (``data.J``: linear then
  angular, ground axes about the ground origin); (J, nv) 1 on the dofs that
  move each joint; (nv,) the coordinate driving each dof; (nv,) d q_pin / d q
  of each dof with respect to it.
- ``slides``: the body-frame coordinates of points that slide with a
  coordinate: (S,) their point, axis (0-2) and coordinate, and (S,) the slope
  of the location along that axis, m/rad (m/m).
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
    Frames = tuple[FloatArray, FloatArray, IntArray, FloatArray, FloatArray]
    Path = tuple[FloatArray, IntArray, IntArray]
    Dofs = tuple[FloatArray, FloatArray, IntArray, FloatArray]
    Slides = tuple[IntArray, IntArray, IntArray, FloatArray]


@numba.njit(cache=True)
def ground_points(frames: Frames, local: FloatArray) -> FloatArray:
    """(P, 3) the points ``local`` (P, 3, in their bodies) in ground, m."""
    rotations, origins, joint_of, rotation_in_joint, translation_in_joint = frames
    positions = np.empty(local.shape)
    for p in range(local.shape[0]):
        joint = joint_of[p]
        for i in range(3):
            in_joint = translation_in_joint[p, i]
            for k in range(3):
                in_joint += rotation_in_joint[p, i, k] * local[p, k]
            positions[p, i] = in_joint
        x, y, z = positions[p, 0], positions[p, 1], positions[p, 2]
        for i in range(3):
            positions[p, i] = (
                origins[joint, i]
                + rotations[joint, i, 0] * x
                + rotations[joint, i, 1] * y
                + rotations[joint, i, 2] * z
            )
    return positions


@numba.njit(cache=True)
def segment_pulls(
    positions: FloatArray, chosen: IntArray, muscle_of: IntArray, n_muscles: int
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Path lengths (M,), m; each point's pull (P, 3); the muscles with a zero-length segment.

    A point's pull is the unit vectors of the segments ending at it less those
    starting there: the path lengthens at pull . v_p summed over its points.
    """
    lengths = np.zeros(n_muscles)
    pulls = np.zeros(positions.shape)
    zero = np.zeros(n_muscles, dtype=np.bool_)
    for i in range(chosen.shape[0] - 1):
        a, b = chosen[i], chosen[i + 1]
        muscle = muscle_of[a]
        if muscle_of[b] != muscle:
            continue
        norm = 0.0
        for k in range(3):
            norm += (positions[b, k] - positions[a, k]) ** 2
        norm = np.sqrt(norm)
        if norm == 0.0:
            zero[muscle] = True
            continue
        lengths[muscle] += norm
        for k in range(3):
            unit = (positions[b, k] - positions[a, k]) / norm
            pulls[b, k] += unit
            pulls[a, k] -= unit
    return lengths, pulls, zero


@numba.njit(cache=True)
def lengths_and_arms(  # noqa: PLR0917 - numba compiles positional parameters only
    frames: Frames, path: Path, dofs: Dofs, slides: Slides, n_muscles: int, n_coordinates: int
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Path lengths (M,), m, moment arms -dL/dq (M, n), m (m/m), and the zero-length muscles.

    A point p on a joint moves at v_O + w x p, so pull . v_p = [pull, p x pull] . J v;
    a sliding point also moves on its body, along its body's axis. A muscle
    with a zero-length segment (True in the third result) leaves that segment
    out of its length and arms: the caller refuses it.
    """
    rotations, _, joint_of, rotation_in_joint, _ = frames
    local, chosen, muscle_of = path
    jacobian, masks, drivers, slopes = dofs
    positions = ground_points(frames, local)
    lengths, pulls, zero = segment_pulls(positions, chosen, muscle_of, n_muscles)
    arms = np.zeros((n_muscles, n_coordinates))
    for p in range(positions.shape[0]):
        fx, fy, fz = pulls[p, 0], pulls[p, 1], pulls[p, 2]
        if fx == 0.0 and fy == 0.0 and fz == 0.0:
            continue
        x, y, z = positions[p, 0], positions[p, 1], positions[p, 2]
        # the moment of the pull about the ground origin
        mx, my, mz = y * fz - z * fy, z * fx - x * fz, x * fy - y * fx
        muscle, joint = muscle_of[p], joint_of[p]
        # the loop of kinestream.core.model.wrench_kernels.add_wrench, written out here:
        # numba's on-disk cache of this kernel follows this file only, so a callee of
        # another file's would stay stale in it when that file changes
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
    point, axis, coordinate, slide = slides
    for s in range(point.shape[0]):
        p = point[s]
        joint = joint_of[p]
        # the body's axis in ground: the joint's rotation of its column in the joint frame
        along = 0.0
        for i in range(3):
            direction = 0.0
            for k in range(3):
                direction += rotations[joint, i, k] * rotation_in_joint[p, k, axis[s]]
            along += pulls[p, i] * direction
        arms[muscle_of[p], coordinate[s]] -= along * slide[s]
    return lengths, arms, zero
