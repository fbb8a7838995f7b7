"""A model's kinematic tree in Pinocchio, and the map between its coordinates and Pinocchio's.

Each transform axis that moves is one Pinocchio joint of one degree of freedom
(prismatic or revolute, about its own axis), so a CustomJoint becomes a chain:
translations along the parent frame's axes, then rotations in order, body-fixed.
Pinocchio's configuration is then a function of the model's coordinates, one
per degree of freedom: ``q_pin[k] = f_k(q[c_k])``. For most axes f is the
identity; for gait2392's knee the tibial translations are splines of
knee_angle. Velocities and accelerations follow by the chain rule,
``v_pin = f'(q) u``, ``a_pin = f''(q) u^2 + f'(q) udot``, and generalized forces
come back on the model's coordinates by virtual work, ``tau[c] = sum f'_k tau_pin[k]``
(the transpose of the coupling Jacobian). Axes that do not move (constant
functions) are folded into fixed placements.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from kinestream.core.errors import ModelError
from kinestream.core.model.functions import (
    Constant,
    Function,
    FunctionBank,
    Linear,
    Multiplier,
    value_and_derivatives,
)
from kinestream.core.model.osim import GROUND, ROTATION, OsimModel, tree_order

if TYPE_CHECKING:
    from collections.abc import Sequence

    import numpy.typing as npt

    from kinestream.core.model.osim import Joint

    FloatArray = npt.NDArray[np.float64]
    IntArray = npt.NDArray[np.intp]


@dataclass(frozen=True, slots=True)
class Multibody:
    """A Pinocchio model with the coordinates it is driven by.

    Attributes:
        model: the Pinocchio model; every degree of freedom is a 1-dof joint
            (nq == nv).
        coordinates: the model's coordinate names, in its own (CoordinateSet) order.
        ranges: (n, 2) lower and upper limit of each coordinate, rad or m.
        locked: (n,) true for a locked coordinate.
        drivers: (nv,) index of the coordinate that drives each Pinocchio dof.
        functions: for each Pinocchio dof, its function of the driving coordinate.
        body_frames: Pinocchio frame id of each body's own frame (origin and axes of the body).
        rotational: (n,) true for a coordinate that drives a rotation (an angle, rad).
        coupled: the Pinocchio dofs that are not simply equal to their coordinate.
        incidence: (nv, n) 1 where a Pinocchio dof is driven by a coordinate; the
            coupling Jacobian dq_pin/dq is ``coupling(q)[:, None] * incidence``.
        coupled_functions: the functions of the ``coupled`` dofs, evaluated together.
        coupled_index: ``coupled`` as an index array.

    """

    model: pin.Model
    coordinates: tuple[str, ...]
    ranges: FloatArray
    locked: npt.NDArray[np.bool_]
    drivers: IntArray
    functions: tuple[Function, ...]
    body_frames: dict[str, int]
    rotational: npt.NDArray[np.bool_]
    coupled: tuple[int, ...]
    incidence: FloatArray
    coupled_functions: FunctionBank
    coupled_index: IntArray

    @property
    def nq(self) -> int:
        """Number of the model's coordinates."""
        return len(self.coordinates)

    def expand(
        self, q: FloatArray, u: FloatArray | None = None, udot: FloatArray | None = None
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Pinocchio q, v, a of (F, n) coordinates, speeds and accelerations; each (F, nv)."""
        q_pin, v_pin, a_pin, _ = self.expand_with_slopes(q, u, udot)
        return q_pin, v_pin, a_pin

    def expand_with_slopes(
        self, q: FloatArray, u: FloatArray | None = None, udot: FloatArray | None = None
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """:meth:`expand`'s q, v, a, and the slopes (F, nv) :meth:`generalized` takes."""
        q = np.atleast_2d(np.asarray(q, dtype=np.float64))
        u = np.zeros_like(q) if u is None else np.atleast_2d(u)
        udot = np.zeros_like(q) if udot is None else np.atleast_2d(udot)
        xd, xdd = u[:, self.drivers], udot[:, self.drivers]
        q_pin, slopes, curvatures = self.terms(q)
        return q_pin, slopes * xd, curvatures * xd**2 + slopes * xdd, slopes

    def terms(self, q: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(F, nv) Pinocchio configuration f_k(q), and the first and second derivatives of f_k."""
        x = np.atleast_2d(np.asarray(q, dtype=np.float64))[:, self.drivers]
        if x.shape[0] == 1 and self.coupled:  # one frame (a node's): one compiled call
            out = self.coupled_functions.substituted(x[0], self.coupled_index)
            return out[0:1], out[1:2], out[2:3]
        q_pin = x  # a copy already: fancy indexing
        slopes = np.ones(x.shape)
        curvatures = np.zeros(x.shape)
        for k in self.coupled:
            q_pin[:, k], slopes[:, k], curvatures[:, k] = value_and_derivatives(
                self.functions[k], x[:, k]
            )
        return q_pin, slopes, curvatures

    def coupling(self, q: FloatArray) -> FloatArray:
        """(F, nv) df_k/dq of each Pinocchio dof with respect to its driving coordinate."""
        return self.terms(q)[1]

    def body_origins(
        self, q: FloatArray, bodies: Sequence[str], *, data: pin.Data | None = None
    ) -> dict[str, FloatArray]:
        """Ground-frame origins (3,) of ``bodies`` at coordinates q (n,), m.

        ``data``: a Pinocchio data of the model to work in (made when None).
        """
        data = self.model.createData() if data is None else data
        q_pin, _, _ = self.terms(np.asarray(q, dtype=np.float64)[None, :])
        pin.framesForwardKinematics(self.model, data, q_pin[0])
        return {b: np.array(data.oMf[self.body_frames[b]].translation) for b in bodies}

    def generalized(
        self, q: FloatArray, tau_pin: FloatArray, *, slopes: FloatArray | None = None
    ) -> FloatArray:
        """(F, n) forces on the coordinates from (F, nv) Pinocchio ones, by virtual work.

        ``slopes``: :meth:`coupling` at q when the caller has it already
        (:meth:`expand_with_slopes`).
        """
        coupling = self.coupling(q) if slopes is None else slopes
        weighted = np.atleast_2d(tau_pin) * coupling
        return np.asarray(weighted @ self.incidence, dtype=np.float64)


def moving_coordinates(multibody: Multibody, bodies: Sequence[str]) -> IntArray:
    """Coordinates that move some of ``bodies`` relative to the others.

    A joint does when it supports some of the bodies but not all of them: its
    dofs' driving coordinates, sorted and without repeats.
    """
    model = multibody.model
    joints = {model.frames[multibody.body_frames[b]].parentJoint for b in bodies}
    supports = [set(model.supports[j]) for j in joints]
    moving = set.union(*supports) - set.intersection(*supports)
    dofs = [model.joints[j].idx_v for j in moving if j > 0]
    return np.unique(multibody.drivers[dofs])


class JointFrames:
    """A fixed set of Pinocchio joints: their placements read together, the dofs that move each.

    Args:
        model: the Pinocchio model.
        joints: the joint ids, in the order the arrays below use.

    """

    def __init__(self, model: pin.Model, joints: Sequence[int]) -> None:
        self.joints = tuple(joints)
        # (J, nv) 1 on the dofs that move each joint (its supports)
        self.masks = np.zeros((len(self.joints), model.nv))
        for row, joint in enumerate(self.joints):
            for support in model.supports[joint]:
                if support > 0:
                    idx_v = model.joints[support].idx_v
                    self.masks[row, idx_v : idx_v + model.joints[support].nv] = 1.0

    def placements(self, data: pin.Data) -> tuple[FloatArray, FloatArray]:
        """(J, 3, 3) rotations and (J, 3) origins of the joint frames in ground (``oMi``)."""
        placements = data.oMi
        oMi = np.array([placements[j].np for j in self.joints])  # (J, 4, 4), homogeneous
        return oMi[:, :3, :3], oMi[:, :3, 3]

    def points(
        self, data: pin.Data, joint_of: IntArray, in_joint: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Ground frame of points fixed in the joint frames, after forward kinematics.

        Args:
            data: Pinocchio data with ``oMi`` up to date.
            joint_of: (P,) row in ``joints`` of each point's joint.
            in_joint: (P, 3) each point in its joint's frame, m.

        Returns:
            (P, 3, 3) rotation of each point's joint frame, and (P, 3) positions, m.

        """
        rotations, origins = self.placements(data)
        rotations = rotations[joint_of]
        return rotations, np.einsum('pij,pj->pi', rotations, in_joint) + origins[joint_of]


def cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """The cross product along axis 1 (shapes (P, 3, ...)); np.cross is slow on small arrays."""
    ax, ay, az = a[:, 0], a[:, 1], a[:, 2]
    bx, by, bz = b[:, 0], b[:, 1], b[:, 2]
    return np.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], axis=1)


def _se3(rotation: FloatArray, translation: FloatArray) -> pin.SE3:
    return pin.SE3(
        np.asarray(rotation, dtype=np.float64), np.asarray(translation, dtype=np.float64)
    )


def _rotation(axis: FloatArray, angle: float) -> FloatArray:
    return np.asarray(pin.AngleAxis(angle, axis).matrix(), dtype=np.float64)


def _is_constant(function: Function) -> bool:
    if isinstance(function, Multiplier):
        return _is_constant(function.function)
    return isinstance(function, Constant)


class _Builder:
    def __init__(self, osim: OsimModel) -> None:
        self.osim = osim
        self.model = pin.Model()
        self.model.name = osim.name
        self.model.gravity = pin.Motion(np.concatenate([osim.gravity, np.zeros(3)]))
        self.index = {c.name: i for i, c in enumerate(osim.coordinates)}
        self.drivers: list[int] = []
        self.rotation_drivers: list[int] = []
        self.functions: list[Function] = []
        # joint id and placement in it of each body frame
        self.bodies: dict[str, tuple[int, pin.SE3]] = {GROUND: (0, pin.SE3.Identity())}
        self.body_frames: dict[str, int] = {GROUND: 0}

    def add(self, joint: Joint) -> None:
        parent_joint, body_in_parent = self.bodies[joint.parent.body]
        offset = _se3(joint.parent.rotation, joint.parent.translation)
        pending = body_in_parent * offset  # the joint's parent frame F in the parent joint's frame
        current = parent_joint
        translations = [a for a in joint.axes if a.kind != ROTATION]
        rotations = [a for a in joint.axes if a.kind == ROTATION]
        for axis in translations + rotations:
            rotating = axis.kind == ROTATION
            if axis.coordinate is None or _is_constant(axis.function):
                amount = float(axis.function(np.zeros(1))[0])
                if rotating:
                    pending = pending * _se3(_rotation(axis.axis, amount), np.zeros(3))
                else:
                    pending = pending * _se3(np.eye(3), axis.axis * amount)
                continue
            kind = pin.JointModelRevoluteUnaligned if rotating else pin.JointModelPrismaticUnaligned
            name = f'{joint.name}_{axis.coordinate}_{"r" if rotating else "t"}{len(self.drivers)}'
            current = self.model.addJoint(current, kind(axis.axis), pending, name)
            self.drivers.append(self.index[axis.coordinate])
            if rotating:
                self.rotation_drivers.append(self.index[axis.coordinate])
            self.functions.append(axis.function)
            pending = pin.SE3.Identity()
        child_offset = _se3(joint.child.rotation, joint.child.translation)
        body_placement = pending * child_offset.inverse()
        body = self.osim.bodies[joint.child.body]
        inertia = pin.Inertia(body.mass, body.com, body.inertia)
        self.model.appendBodyToJoint(current, body_placement.act(inertia), pin.SE3.Identity())
        self.bodies[body.name] = (current, body_placement)
        parent_frame = self.model.getFrameId(self.model.names[current]) if current else 0
        self.body_frames[body.name] = self.model.addFrame(
            pin.Frame(body.name, current, parent_frame, body_placement, pin.FrameType.BODY)
        )


def build_multibody(osim: OsimModel) -> Multibody:
    """The Pinocchio model of an OpenSim model, with its coordinate map.

    Raises:
        ModelError: the model's joints do not form a tree rooted at ground.

    """
    builder = _Builder(osim)
    for joint in tree_order(osim.joints, osim.source):
        builder.add(joint)
    model = builder.model
    if model.nq != model.nv:
        msg = f'{osim.source}: internal error: Pinocchio model with nq {model.nq} != nv {model.nv}'
        raise ModelError(msg)
    coordinates = osim.coordinates
    drivers = np.array(builder.drivers, dtype=np.intp)
    incidence = np.zeros((len(drivers), len(coordinates)))
    incidence[np.arange(len(drivers)), drivers] = 1.0
    coupled = tuple(k for k, f in enumerate(builder.functions) if f != Linear(1.0, 0.0))
    return Multibody(
        model=model,
        coordinates=tuple(c.name for c in coordinates),
        ranges=np.array([c.range for c in coordinates], dtype=np.float64).reshape(-1, 2),
        locked=np.array([c.locked for c in coordinates], dtype=bool),
        drivers=drivers,
        functions=tuple(builder.functions),
        body_frames=builder.body_frames,
        rotational=np.isin(np.arange(len(coordinates)), builder.rotation_drivers),
        coupled=coupled,
        incidence=incidence,
        coupled_functions=FunctionBank([builder.functions[k] for k in coupled]),
        coupled_index=np.array(coupled, dtype=np.intp),
    )
