"""Generalized forces of wrenches on a model's joints, compiled (numba).

A wrench on joint j, a force f through the ground origin and a moment m
(ground frame), does the work f . v_O + m . w at the joint's velocity
J_j v (Pinocchio's ``data.J`` after ``computeJointJacobians``: linear then
angular rows, ground axes about the ground origin; a column per dof, nonzero
on the dofs that move the joint). Its generalized force on a coordinate is the
sum, over the dofs k it drives, of (f . J[:3, k] + m . J[3:, k]) dq_pin_k/dq.
A force f at a point p is the wrench (f, p x f).

The actuators' generalized forces (:class:`kinestream.core.model.actuators.ActuatorMap`)
are sums of such wrenches, and so are the muscle paths' moment arms, whose
kernel (:mod:`kinestream.core.muscles.path_kernels`) writes the same loop out:
numba's on-disk cache of a kernel follows the kernel's own file only.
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
    #: (6, nv) data.J; (nv,) each dof's driving coordinate; (nv,) dq_pin/dq of each dof
    Dofs = tuple[FloatArray, IntArray, FloatArray]


@numba.njit(cache=True)
def add_wrench(
    out: FloatArray,
    force: tuple[float, float, float],
    moment: tuple[float, float, float],
    mask: FloatArray,
    dofs: Dofs,
) -> None:
    """Add to out (n,) the generalized force of the wrench (force, moment) on a joint.

    ``mask`` (nv,): 1 on the dofs that move the joint.
    """
    jacobian, drivers, slopes = dofs
    fx, fy, fz = force
    mx, my, mz = moment
    for k in range(jacobian.shape[1]):
        if mask[k] == 0.0:
            continue
        rate = (
            fx * jacobian[0, k]
            + fy * jacobian[1, k]
            + fz * jacobian[2, k]
            + mx * jacobian[3, k]
            + my * jacobian[4, k]
            + mz * jacobian[5, k]
        )
        out[drivers[k]] += rate * slopes[k]


@numba.njit(cache=True)
def actuator_columns(
    frames: tuple[FloatArray, FloatArray, FloatArray, IntArray, IntArray, FloatArray, FloatArray],
    actuators: tuple[FloatArray, BoolArray, FloatArray, BoolArray, BoolArray],
    dofs: Dofs,
    n_coordinates: int,
) -> FloatArray:
    """(A, n) generalized force of each spatial actuator at unit force.

    Args:
        frames: (J, 3, 3) rotations and (J, 3) origins of the joints in ground
            (``oMi``); (J, nv) 1 on the dofs that move each joint; (A,) each
            actuator's body's joint, and (A,) its other body's (a torque's
            reaction); (A, 3, 3) and (A, 3) its body's frame in its joint's.
        actuators: (A, 3) direction (a force's or a torque's axis); (A,) it is
            in ground axes, else the body's; (A, 3) point of a force; (A,) the
            point is in ground, else in the body; (A,) a force, else a torque.
        dofs: (6, nv) ``data.J``; (nv,) the coordinate each dof follows; (nv,)
            dq_pin/dq of each dof.
        n_coordinates: n.

    """
    rotations, origins, masks, joint_of, other_of, body_rotation, body_origin = frames
    direction, direction_global, point, point_global, is_point = actuators
    out = np.zeros((direction.shape[0], n_coordinates))
    for a in range(direction.shape[0]):
        joint = joint_of[a]
        body = rotations[joint] @ body_rotation[a]  # the body's axes in ground
        d = direction[a] if direction_global[a] else body @ direction[a]
        if is_point[a]:
            p = point[a]
            if not point_global[a]:
                p = rotations[joint] @ body_origin[a] + origins[joint] + body @ point[a]
            moment = (
                p[1] * d[2] - p[2] * d[1],
                p[2] * d[0] - p[0] * d[2],
                p[0] * d[1] - p[1] * d[0],
            )
            add_wrench(out[a], (d[0], d[1], d[2]), moment, masks[joint], dofs)
        else:  # the torque on the body, its opposite on the other
            add_wrench(out[a], (0.0, 0.0, 0.0), (d[0], d[1], d[2]), masks[joint], dofs)
            add_wrench(out[a], (0.0, 0.0, 0.0), (-d[0], -d[1], -d[2]), masks[other_of[a]], dofs)
    return out
