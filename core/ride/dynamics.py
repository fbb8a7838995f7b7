"""Ride dynamics: the drives' inverse dynamics and forward simulation of the constrained system.

Equations of motion of the Pinocchio model with the loop cut
(:mod:`kinestream.core.ride.global_formulation`), in its coordinates q (6):

    M(q) a + h(q, v) = S^T u + J(q)^T lambda,    phi(q) = 0,

with u the four drives (column torque c1 N m, prismatic force N, rotor
torque c5 N m, seat torque c6 N m), S the selection of theta1, s, theta5,
theta6, J the loop Jacobian (2, 6) and lambda the loop's constraint forces:
lambda = (lambda_x, lambda_z), the force (N) on the rod end, on the column's
x and z axes, that keeps it on the arm (minus that on the arm).

Inverse dynamics: along a motion that closes the loop, [S^T J^T] [u; lambda]
= M a + h, six equations in six unknowns (Pinocchio's RNEA gives the right
side).

Forward dynamics, an index-3 DAE reduced to index 1 with the loop's
acceleration equations J a = gamma (gamma = -(dJ/dt) v):

- Baumgarte: J a = gamma - 2 alpha dphi/dt - beta^2 phi, so the constraint
  error decays as a damped oscillator instead of drifting;
- coordinate projection: the index-1 system with no feedback, and every
  ``projection_period`` s the state is projected back on the constraint
  manifold: q by Gauss-Newton, q -= J^T (J J^T)^-1 phi (the smallest
  correction), then v on J v = 0 likewise.

Both integrate with scipy's DOP853 (adaptive, error-controlled).

Fed the inverse-dynamics forces alone (feedforward), the simulation follows
the commanded motion only for a while: the motion is unstable (errors grow
by orders of magnitude within seconds, in bursts when the swinging seat and
the rotor pass certain phases), so over minutes no integrator reproduces it
open loop. The ride's drives are servos, so ``servo_frequency`` adds what
they do: u = u_ff + K_p (q_c - q) + K_d (v_c - v) on the four driven
coordinates, with K_p = m w^2 and K_d = 2 m w (critically damped at w rad/s
for each drive's own inertia m, the mass matrix's diagonal at the start).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

from kinestream.core.errors import RideError
from kinestream.core.ride.global_formulation import loop, loop_bias
from kinestream.core.ride.mechanism import DRIVEN_INDEX

if TYPE_CHECKING:
    import numpy.typing as npt

    from kinestream.core.ride.global_formulation import RideModel

    FloatArray = npt.NDArray[np.float64]

DRIVES = ('c1', 'prism', 'c5', 'c6')  # on theta1 (N m), s (N), theta5, theta6 (N m)
PROJECTION_TOLERANCE = 1e-12  # m
PROJECTION_STEPS = 10


class Stabilisation(Enum):
    """How the forward simulation keeps the loop closed."""

    BAUMGARTE = 'baumgarte'
    PROJECTION = 'projection'


@dataclass(frozen=True, slots=True)
class DriveForces:
    """The drives' forces along a motion, and the loop's constraint forces.

    Attributes:
        times: (N,) s.
        drives: (N, 4) c1 (N m), prismatic force (N), c5, c6 (N m), :data:`DRIVES` order.
        constraint: (N, 2) lambda: the force on the rod end on the column's x and z axes, N.
        q: (N, 6) the motion they produce (the command): coordinates...
        v: (N, 6) ...and speeds.

    """

    times: FloatArray
    drives: FloatArray
    constraint: FloatArray
    q: FloatArray
    v: FloatArray


def drive_forces(
    ride: RideModel, times: FloatArray, q: FloatArray, v: FloatArray, a: FloatArray
) -> DriveForces:
    """The drive and constraint forces that produce the motion (N, 6) q, v, a at ``times`` (N,).

    Raises:
        RideError: at a configuration where drives and loop cannot balance
            the equations (the singularity).

    """
    model, data = ride.model, ride.model.createData()
    count = len(q)
    drives, constraint = np.zeros((count, len(DRIVES))), np.zeros((count, 2))
    selection = np.eye(model.nv)[list(DRIVEN_INDEX)]
    for n in range(count):
        tau = pin.rnea(model, data, q[n], v[n], a[n])
        _, jacobian = loop(ride, data, q[n])
        try:
            unknowns = np.linalg.solve(np.vstack([selection, jacobian]).T, tau)
        except np.linalg.LinAlgError as err:
            msg = f'ride inverse dynamics: singular at t = {times[n]:.3f} s (s = {q[n, 2]:.4f} m)'
            raise RideError(msg) from err
        drives[n], constraint[n] = unknowns[: len(DRIVES)], unknowns[len(DRIVES) :]
    return DriveForces(
        times=np.asarray(times, dtype=np.float64),
        drives=drives,
        constraint=constraint,
        q=np.asarray(q, dtype=np.float64),
        v=np.asarray(v, dtype=np.float64),
    )


@dataclass(frozen=True, slots=True)
class Simulation:
    """A forward simulation's states and how well it kept the loop closed.

    Attributes:
        times: (N,) output instants, s.
        q: (N, 6) coordinates.
        v: (N, 6) speeds.
        position_drift: (N,) |phi(q)|, m.
        velocity_drift: (N,) |J(q) v|, m/s.
        evaluations: right-hand-side evaluations.

    """

    times: FloatArray
    q: FloatArray
    v: FloatArray
    position_drift: FloatArray
    velocity_drift: FloatArray
    evaluations: int


class _Dynamics:
    """The state derivative of the constrained system under given drive forces."""

    def __init__(
        self,
        ride: RideModel,
        forces: DriveForces,
        *,
        alpha: float,
        beta: float,
        gains: tuple[FloatArray, FloatArray] | None,
    ) -> None:
        self.ride = ride
        self.drives = CubicSpline(forces.times, forces.drives, axis=0)
        driven = list(DRIVEN_INDEX)
        self.command = CubicSpline(
            forces.times, np.concatenate([forces.q[:, driven], forces.v[:, driven]], axis=1), axis=0
        )
        self.data = ride.model.createData()
        self.alpha, self.beta = alpha, beta
        self.gains = gains
        self.selection = np.eye(ride.model.nv)[driven]
        self.evaluations = 0

    def drive(self, t: float, q: FloatArray, v: FloatArray) -> FloatArray:
        """(4,) the drive forces at t: feedforward, plus the servos' feedback if any."""
        drives = np.asarray(self.drives(t), dtype=np.float64)
        if self.gains is None:
            return drives
        command = self.command(t)
        driven = list(DRIVEN_INDEX)
        stiffness, damping = self.gains
        count = len(driven)
        error = command[:count] - q[driven]
        rate = command[count:] - v[driven]
        return np.asarray(drives + stiffness * error + damping * rate, dtype=np.float64)

    def __call__(self, t: float, state: FloatArray) -> FloatArray:
        self.evaluations += 1
        model, data = self.ride.model, self.data
        nv = model.nv
        q, v = state[:nv], state[nv:]
        mass = pin.crba(model, data, q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        bias = pin.nonLinearEffects(model, data, q, v)
        phi, jacobian = loop(self.ride, data, q)
        gamma = loop_bias(self.ride, data, q, v)
        gamma = gamma - 2 * self.alpha * (jacobian @ v) - self.beta**2 * phi
        force = self.selection.T @ self.drive(t, q, v) - bias
        system = np.block([[mass, -jacobian.T], [jacobian, np.zeros((2, 2))]])
        solution = np.linalg.solve(system, np.concatenate([force, gamma]))
        return np.concatenate([v, solution[:nv]])


def project(ride: RideModel, q: FloatArray, v: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The state (q, v) moved, by the least change, back on phi(q) = 0 and J(q) v = 0.

    Raises:
        RideError: the projection does not converge (the state is far off the manifold).

    """
    data = ride.model.createData()
    q = np.array(q, dtype=np.float64)
    for _ in range(PROJECTION_STEPS):
        phi, jacobian = loop(ride, data, q)
        if np.abs(phi).max() <= PROJECTION_TOLERANCE:
            break
        q -= jacobian.T @ np.linalg.solve(jacobian @ jacobian.T, phi)
    else:
        msg = f'ride projection: the loop does not close (|phi| = {np.abs(phi).max():.3g} m)'
        raise RideError(msg)
    v = np.array(v, dtype=np.float64)
    v -= jacobian.T @ np.linalg.solve(jacobian @ jacobian.T, jacobian @ v)
    return q, v


def simulate(
    ride: RideModel,
    forces: DriveForces,
    q0: FloatArray,
    v0: FloatArray,
    *,
    stabilisation: Stabilisation,
    output_period: float,
    alpha: float = 10.0,
    beta: float = 10.0,
    servo_frequency: float | None = None,
    rtol: float = 1e-10,
    atol: float = 1e-10,
) -> Simulation:
    """Forward simulation under the drive forces ``forces`` (interpolated by cubic splines).

    Args:
        ride: the Pinocchio model.
        forces: drive forces over time (from :func:`drive_forces` or elsewhere).
        q0: (6,) initial coordinates (on the constraint manifold).
        v0: (6,) initial speeds.
        stabilisation: Baumgarte or coordinate projection.
        output_period: output instants every this many seconds (and, for
            projection, how often the state is projected).
        alpha: Baumgarte damping, 1/s.
        beta: Baumgarte stiffness, 1/s.
        servo_frequency: None for the feedforward forces alone, else the
            drives' servo bandwidth w, rad/s (module docstring).
        rtol: DOP853's relative tolerance.
        atol: DOP853's absolute tolerance.

    Raises:
        RideError: the integration fails (the message says where and why).

    """
    times = np.arange(forces.times[0], forces.times[-1] + 1e-12, output_period)
    baumgarte = stabilisation is Stabilisation.BAUMGARTE
    gains = None
    if servo_frequency is not None:
        inertia = np.diag(pin.crba(ride.model, ride.model.createData(), q0))[list(DRIVEN_INDEX)]
        gains = inertia * servo_frequency**2, 2 * inertia * servo_frequency
    dynamics = _Dynamics(
        ride,
        forces,
        alpha=alpha if baumgarte else 0.0,
        beta=beta if baumgarte else 0.0,
        gains=gains,
    )
    nv = ride.model.nv
    state = np.concatenate([q0, v0])
    if baumgarte:
        result = solve_ivp(
            dynamics,
            (times[0], times[-1]),
            state,
            method='DOP853',
            t_eval=times,
            rtol=rtol,
            atol=atol,
        )
        if not result.success:
            msg = f'ride simulation (Baumgarte) failed: {result.message}'
            raise RideError(msg)
        states = result.y.T
    else:
        states = np.zeros((times.size, 2 * nv))
        states[0] = state
        for k in range(1, times.size):
            result = solve_ivp(
                dynamics,
                (times[k - 1], times[k]),
                states[k - 1],
                method='DOP853',
                rtol=rtol,
                atol=atol,
            )
            if not result.success:
                msg = (
                    f'ride simulation (projection) failed at t = {times[k]:.3f} s: {result.message}'
                )
                raise RideError(msg)
            q, v = project(ride, result.y[:nv, -1], result.y[nv:, -1])
            states[k] = np.concatenate([q, v])
    data = ride.model.createData()
    drift = np.zeros((times.size, 2))
    for k, row in enumerate(states):
        phi, jacobian = loop(ride, data, row[:nv])
        drift[k] = np.abs(phi).max(), np.abs(jacobian @ row[nv:]).max()
    return Simulation(
        times=times,
        q=states[:, :nv],
        v=states[:, nv:],
        position_drift=drift[:, 0],
        velocity_drift=drift[:, 1],
        evaluations=dynamics.evaluations,
    )
