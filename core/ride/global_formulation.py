"""The WINX mechanism as a Pinocchio model, and its global formulation.

The loop is cut at the rod end: Pinocchio's tree is column (theta1) ->
cylinder (theta2) -> rod (s), and column -> arm (theta4) -> rotor (theta5)
-> seat (theta6), with configuration q in
:data:`kinestream.core.ride.mechanism.COORDINATES` order (nq = nv = 6).
The loop closure makes the rod end and the arm's attachment point coincide;
both always lie in the column's x-z plane, so it is two equations, the x and
z components of their separation on the column's axes, phi(q) = 0.

Global formulation: all six coordinates are unknowns, with the two loop
equations and four driving equations q_driven - f(t) = 0. Positions come
from Newton's method on the six equations with their Jacobian, velocities
and accelerations from the linear systems J v = [0; f'] and
J a = [gamma; f''], gamma = -(dJ/dt) v. It is independent of the recursive
formulation's closed form and serves to check it, and it detects the
singularity as the rank loss of the loop's Jacobian.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from kinestream.core.errors import RideError
from kinestream.core.ride.mechanism import COORDINATES, DRIVEN_INDEX, SINGULAR

if TYPE_CHECKING:
    from collections.abc import Sequence

    import numpy.typing as npt

    from kinestream.core.ride.parameters import Geometry, Inertia

    FloatArray = npt.NDArray[np.float64]

NEWTON_TOLERANCE = 1e-13  # m, on the loop equations
NEWTON_STEPS = 50
LOOP_ROWS = (0, 2)  # x and z on the column's axes
DEPENDENT = (1, 3)  # theta2, theta4
LOCAL_WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True, slots=True)
class RideModel:
    """The Pinocchio model of the ride and the frames that matter.

    Attributes:
        model: Pinocchio model, q in COORDINATES order.
        rod_end: frame id of the rod end (on the rod).
        attachment: frame id of the rod's attachment point on the arm.
        seat: frame id of the seat point (on the seat, passenger axes).
        column: frame id of the column's joint frame.

    """

    model: pin.Model
    rod_end: int
    attachment: int
    seat: int
    column: int


def _revolute(axis: Sequence[float]) -> pin.JointModel:
    """A revolute joint about ``axis`` of its frame."""
    return pin.JointModelRevoluteUnaligned(np.asarray(axis, dtype=np.float64))


def ride_model(geometry: Geometry, inertia: Inertia) -> RideModel:
    """The ride's Pinocchio model: geometry as in :mod:`kinestream.core.ride.mechanism`."""
    g = geometry
    model = pin.Model()
    model.gravity = pin.Motion(np.asarray(inertia.gravity, dtype=np.float64), np.zeros(3))
    identity = pin.SE3.Identity()

    def joint(parent: int, joint_model: pin.JointModel, placement: pin.SE3, name: str) -> int:
        index = model.addJoint(parent, joint_model, placement, name)
        k = COORDINATES.index(name)  # BODIES[k] moves with coordinate k
        model.appendBodyToJoint(
            index,
            pin.Inertia(
                float(inertia.masses[k]),
                np.asarray(inertia.centres[k], dtype=np.float64),
                np.asarray(inertia.inertias[k], dtype=np.float64),
            ),
            identity,
        )
        return int(index)

    def at(x: float, y: float, z: float, rotation: FloatArray | None = None) -> pin.SE3:
        return pin.SE3(np.eye(3) if rotation is None else rotation, np.array([x, y, z]))

    column = joint(0, pin.JointModelRZ(), identity, 'theta1')
    # elevations are rotations about -y: x goes to (cos, 0, sin)
    cylinder = joint(column, _revolute([0.0, -1.0, 0.0]), at(0, 0, g.L1), 'theta2')
    rod = joint(cylinder, pin.JointModelPX(), at(g.L3, 0, 0), 's')
    arm = joint(column, _revolute([0.0, -1.0, 0.0]), at(0, 0, g.L2), 'theta4')
    hub = at(g.L5 + g.L6 * np.cos(g.phi1), 0, g.L6 * np.sin(g.phi1))
    rotor = joint(arm, pin.JointModelRZ(), hub, 'theta5')
    swing = at(
        g.L7 + g.L8 * np.cos(g.phi2), g.L8 * np.sin(g.phi2), 0, pin.utils.rotate('z', g.phi2)
    )
    seat = joint(rotor, pin.JointModelRY(), swing, 'theta6')
    if tuple(model.names[1:]) != COORDINATES:
        msg = f'ride model: joint order {tuple(model.names[1:])} is not {COORDINATES}'
        raise RideError(msg)

    def frame(name: str, parent: int, placement: pin.SE3) -> int:
        return int(model.addFrame(pin.Frame(name, parent, placement, pin.FrameType.OP_FRAME)))

    return RideModel(
        model=model,
        rod_end=frame('rod_end', rod, at(g.L4, 0, 0)),
        attachment=frame('attachment', arm, at(g.L5, 0, 0)),
        seat=frame('seat', seat, at(g.L10, 0, -g.L9)),
        column=frame('column', column, identity),
    )


def loop(ride: RideModel, data: pin.Data, q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The loop equations phi(q) (2,) and their Jacobian (2, 6), on the column's axes, m.

    The loop does not depend on theta1 (both points turn with the column), so
    they are evaluated with theta1 = 0, where the column's axes are the ground's.
    """
    flat = np.array(q, dtype=np.float64)
    flat[0] = 0.0
    pin.computeJointJacobians(ride.model, data, flat)
    pin.updateFramePlacements(ride.model, data)
    gap = data.oMf[ride.rod_end].translation - data.oMf[ride.attachment].translation
    jacobian = pin.getFrameJacobian(ride.model, data, ride.rod_end, LOCAL_WORLD_ALIGNED)
    jacobian = jacobian - pin.getFrameJacobian(
        ride.model, data, ride.attachment, LOCAL_WORLD_ALIGNED
    )
    return gap[list(LOOP_ROWS)], jacobian[:3][list(LOOP_ROWS)]


def loop_bias(ride: RideModel, data: pin.Data, q: FloatArray, v: FloatArray) -> FloatArray:
    """(2,) gamma = -(dJ/dt) v: the loop's acceleration equations are J a = gamma."""
    flat_q, flat_v = np.array(q, dtype=np.float64), np.array(v, dtype=np.float64)
    flat_q[0] = flat_v[0] = 0.0
    pin.forwardKinematics(ride.model, data, flat_q, flat_v, np.zeros(ride.model.nv))
    drift = np.zeros(3)
    for frame, sign in ((ride.rod_end, 1.0), (ride.attachment, -1.0)):
        drift += (
            sign
            * pin.getFrameClassicalAcceleration(ride.model, data, frame, LOCAL_WORLD_ALIGNED).linear
        )
    return -drift[list(LOOP_ROWS)]


def singular_value(jacobian: FloatArray) -> float:
    """The loop Jacobian's conditioning: |det| of its (theta2, theta4) block, scaled."""
    block = jacobian[:, list(DEPENDENT)]
    scale = float(np.linalg.norm(block[:, 0]) * np.linalg.norm(block[:, 1]))
    return abs(float(np.linalg.det(block))) / scale if scale > 0 else 0.0


@dataclass(frozen=True, slots=True)
class GlobalSolution:
    """Coordinates, speeds and accelerations (N, 6) from the global formulation, and its effort."""

    q: FloatArray
    v: FloatArray
    a: FloatArray
    iterations: npt.NDArray[np.int64]
    residual: FloatArray


def solve_global(
    ride: RideModel, driven: FloatArray, times: FloatArray, *, guess: FloatArray | None = None
) -> GlobalSolution:
    """All coordinates from the driven ones' jets (4, N, 4), by Newton on the six equations.

    Args:
        ride: the Pinocchio model.
        driven: (4, N, 4) jets of theta1, s, theta5, theta6.
        times: (N,) instants, s (for messages).
        guess: (6,) starting configuration of the first instant; by default
            theta2 = 0.4 rad, theta4 = 0 (the cylinder steeper than the arm, the
            assembly branch of the closed form); each next instant starts from the last.

    Raises:
        RideError: Newton does not converge, or the loop's Jacobian loses rank
            (the singularity), at some instant (named).

    """
    model, data = ride.model, ride.model.createData()
    count = driven.shape[1]
    q = np.zeros((count, model.nq))
    v, a = np.zeros_like(q), np.zeros_like(q)
    iterations = np.zeros(count, dtype=np.int64)
    residual = np.zeros(count)
    current = np.zeros(model.nq)
    current[1] = 0.4
    if guess is not None:
        current = np.array(guess, dtype=np.float64)
    driven_index = list(DRIVEN_INDEX)
    selection = np.eye(model.nq)[driven_index]
    for n in range(count):
        current[driven_index] = driven[0, n]
        for iteration in range(NEWTON_STEPS):  # noqa: B007 - reported after the loop
            phi, jacobian = loop(ride, data, current)
            if np.abs(phi).max() <= NEWTON_TOLERANCE:
                break
            system = np.vstack([jacobian, selection])
            current -= np.linalg.solve(system, np.concatenate([phi, np.zeros(len(driven_index))]))
        else:
            msg = (
                f'ride global kinematics: the loop does not close at t = {times[n]:.3f} s '
                f'(s = {current[2]:.4f} m; Newton diverged, loop Jacobian conditioning '
                f'{singular_value(jacobian):.2g}): at or beyond the singular configuration, '
                'refusing the trajectory'
            )
            raise RideError(msg)
        phi, jacobian = loop(ride, data, current)
        if singular_value(jacobian) < SINGULAR:
            msg = (
                f'ride global kinematics: the loop Jacobian loses rank at t = {times[n]:.3f} s '
                f'(s = {current[2]:.4f} m): singular configuration, refusing the trajectory'
            )
            raise RideError(msg)
        system = np.vstack([jacobian, selection])
        v[n] = np.linalg.solve(system, np.concatenate([np.zeros(2), driven[1, n]]))
        gamma = loop_bias(ride, data, current, v[n])
        a[n] = np.linalg.solve(system, np.concatenate([gamma, driven[2, n]]))
        q[n], iterations[n], residual[n] = current, iteration, np.abs(phi).max()
    return GlobalSolution(q=q, v=v, a=a, iterations=iterations, residual=residual)


def seat_states(ride: RideModel, q: FloatArray, v: FloatArray, a: FloatArray) -> FloatArray:
    """(N, 3, 3) the seat point's position, velocity and classical acceleration, ground frame."""
    model, data = ride.model, ride.model.createData()
    states = np.zeros((len(q), 3, 3))
    for n in range(len(q)):
        pin.forwardKinematics(model, data, q[n], v[n], a[n])
        pin.updateFramePlacements(model, data)
        states[n, 0] = data.oMf[ride.seat].translation
        states[n, 1] = pin.getFrameVelocity(model, data, ride.seat, LOCAL_WORLD_ALIGNED).linear
        states[n, 2] = pin.getFrameClassicalAcceleration(
            model, data, ride.seat, LOCAL_WORLD_ALIGNED
        ).linear
    return states


def seat_rotations(ride: RideModel, q: FloatArray) -> FloatArray:
    """(N, 3, 3) ground_R_seat at coordinates q (N, 6): its columns are the passenger axes."""
    model, data = ride.model, ride.model.createData()
    rotations = np.zeros((len(q), 3, 3))
    for n in range(len(q)):
        pin.framesForwardKinematics(model, data, q[n])
        rotations[n] = data.oMf[ride.seat].rotation
    return rotations
