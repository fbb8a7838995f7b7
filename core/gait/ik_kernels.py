"""Compiled kernels of the inverse kinematics' iteration (numba).

Each Gauss-Newton step of :class:`kinestream.core.gait.kinematics.InverseKinematics`
needs the Jacobian of the weighted marker residual with respect to the
coordinates, its normal equations and a damped solve. Pinocchio computes the
joint Jacobians (``computeJointJacobians``: ``data.J``, ground axes about the
ground origin); what is left is a few hundred multiply-adds on arrays of tens
of rows, where numpy's cost per call (some 5-20 us each, a dozen calls a
step) was most of the frame. These loops do the same arithmetic in one call
each. Compiled on first use and cached on disk (``cache=True``).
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
def weighted_jacobian(  # noqa: PLR0917 - numba compiles positional parameters only
    jacobian: FloatArray,
    masks: FloatArray,
    joint_of: IntArray,
    positions: FloatArray,
    drivers: IntArray,
    slopes: FloatArray,
    rows: IntArray,
    sqrt_w: FloatArray,
    n_coordinates: int,
) -> FloatArray:
    """(R, n) rows ``rows`` of the marker-position Jacobian, each times its ``sqrt_w``.

    Args:
        jacobian: (6, nv) Pinocchio's joint Jacobians (``data.J``): linear then
            angular, ground axes about the ground origin.
        masks: (J, nv) 1 on the dofs that move each joint.
        joint_of: (M,) each marker's joint (row of ``masks``).
        positions: (M, 3) the markers in ground, m.
        drivers: (nv,) the coordinate driving each dof.
        slopes: (nv,) d q_pin / d q of each dof with respect to its coordinate.
        rows: (R,) the rows to take, 3 m + axis (x, y, z) of marker m.
        sqrt_w: (R,) their square-root weights.
        n_coordinates: n, the coordinates.

    A point p fixed on a joint moves at v_O + w x p, that is linear - p x angular.

    """
    out = np.zeros((rows.shape[0], n_coordinates))
    for r in range(rows.shape[0]):
        marker = rows[r] // 3
        axis = rows[r] - 3 * marker
        x, y, z = positions[marker, 0], positions[marker, 1], positions[marker, 2]
        joint = joint_of[marker]
        for k in range(jacobian.shape[1]):
            if masks[joint, k] == 0.0:
                continue
            wx, wy, wz = jacobian[3, k], jacobian[4, k], jacobian[5, k]
            if axis == 0:
                moment = y * wz - z * wy
            elif axis == 1:
                moment = z * wx - x * wz
            else:
                moment = x * wy - y * wx
            out[r, drivers[k]] += (jacobian[axis, k] - moment) * slopes[k]
        for c in range(n_coordinates):
            out[r, c] *= sqrt_w[r]
    return out


@numba.njit(cache=True)
def normal_equations(
    weighted: FloatArray,
    observed: IntArray,
    residual: FloatArray,
    pull: float,
    offset: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Gauss-Newton's (k, k) matrix J^T J + pull I and (k,) gradient J^T r + pull offset.

    ``weighted``: (R, n) the weighted residual's Jacobian, of which the
    columns ``observed`` (k,) are solved for; ``residual`` (R,); ``offset``
    (n,) each coordinate from where the faint ``pull`` holds it.
    """
    k = observed.shape[0]
    hessian = np.zeros((k, k))
    gradient = np.zeros(k)
    columns = np.empty(k, dtype=np.intp)
    values = np.empty(k)
    for r in range(weighted.shape[0]):
        # a marker depends on the coordinates of its chain only: its row's nonzeros
        nonzero = 0
        for i in range(k):
            value = weighted[r, observed[i]]
            if value != 0.0:
                columns[nonzero] = i
                values[nonzero] = value
                nonzero += 1
        for a in range(nonzero):
            gradient[columns[a]] += values[a] * residual[r]
            for b in range(a, nonzero):
                hessian[columns[a], columns[b]] += values[a] * values[b]
    for i in range(k):
        hessian[i, i] += pull
        gradient[i] += pull * offset[observed[i]]
        for j in range(i):
            hessian[i, j] = hessian[j, i]
    return hessian, gradient


@numba.njit(cache=True)
def damped_step(
    hessian: FloatArray, gradient: FloatArray, moving: BoolArray, damping: float, floor: float
) -> FloatArray:
    """The Levenberg-Marquardt step (k,) of the ``moving`` coordinates, the others 0.

    Solves (H + damping diag(H) + floor I) step = -gradient on the moving ones.
    """
    index = np.flatnonzero(moving)
    sub = np.ascontiguousarray(hessian[index][:, index])
    for i in range(index.shape[0]):
        sub[i, i] = sub[i, i] * (1.0 + damping) + floor
    step = np.zeros(gradient.shape[0])
    if not (np.isfinite(sub).all() and np.isfinite(gradient).all()):
        step[index] = np.nan  # as LAPACK gives it: the caller's trial is then refused
        return step
    step[index] = np.linalg.solve(sub, -gradient[index])
    return step
