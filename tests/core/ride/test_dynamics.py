"""Ride dynamics: inverse dynamics against the energy balance, forward simulation both ways."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
import pytest

from kinestream.core.ride.dynamics import Stabilisation, drive_forces, project, simulate
from kinestream.core.ride.global_formulation import loop, ride_model
from kinestream.core.ride.mechanism import DRIVEN_INDEX
from kinestream.core.ride.profiles import times
from kinestream.core.ride.seat import profile_motion

if TYPE_CHECKING:
    from kinestream.core.ride.dynamics import DriveForces
    from kinestream.core.ride.global_formulation import RideModel
    from kinestream.core.ride.parameters import Winx
    from kinestream.core.ride.seat import SeatMotion


@pytest.fixture(scope='module')
def ride(winx: Winx) -> RideModel:
    return ride_model(winx.geometry, winx.inertia)


def profile_forces(winx: Winx, ride: RideModel, duration: float) -> tuple[SeatMotion, DriveForces]:
    t = times(duration, 0.005, start=0.0)
    motion = profile_motion(winx.geometry, winx.optimum, t)
    return motion, drive_forces(ride, t, motion.q[0], motion.q[1], motion.q[2])


def test_inverse_dynamics_power_equals_energy_rate(winx: Winx, ride: RideModel) -> None:
    # the loop's forces do no work: the drives' power is the rate of kinetic plus potential energy
    t = times(6.0, 0.001, start=0.0)
    motion = profile_motion(winx.geometry, winx.optimum, t)
    forces = drive_forces(ride, t, motion.q[0], motion.q[1], motion.q[2])
    data = ride.model.createData()
    energy = np.array(
        [
            pin.computeKineticEnergy(ride.model, data, q, v)
            + pin.computePotentialEnergy(ride.model, data, q)
            for q, v in zip(motion.q[0], motion.q[1], strict=True)
        ]
    )
    power = np.sum(forces.drives * motion.q[1][:, list(DRIVEN_INDEX)], axis=1)
    rate = np.gradient(energy, t)
    np.testing.assert_allclose(power[5:-5], rate[5:-5], atol=1e-5 * np.abs(power).max())


def test_inverse_dynamics_balances_every_coordinate(winx: Winx, ride: RideModel) -> None:
    motion, forces = profile_forces(winx, ride, 2.0)
    data = ride.model.createData()
    for n in range(0, len(forces.times), 37):
        q, v, a = motion.q[0, n], motion.q[1, n], motion.q[2, n]
        _, jacobian = loop(ride, data, q)
        generalized = np.zeros(6)
        generalized[list(DRIVEN_INDEX)] = forces.drives[n]
        generalized += jacobian.T @ forces.constraint[n]
        np.testing.assert_allclose(
            generalized, pin.rnea(ride.model, data, q, v, a), rtol=1e-9, atol=1e-6
        )


@pytest.mark.parametrize('stabilisation', list(Stabilisation))
def test_simulation_with_drive_servos_reproduces_the_motion(
    winx: Winx, ride: RideModel, stabilisation: Stabilisation
) -> None:
    motion, forces = profile_forces(winx, ride, 5.0)
    simulation = simulate(
        ride,
        forces,
        motion.q[0, 0],
        motion.q[1, 0],
        stabilisation=stabilisation,
        output_period=0.05,
        servo_frequency=10.0,
    )
    reference = profile_motion(winx.geometry, winx.optimum, simulation.times)
    np.testing.assert_allclose(simulation.q, reference.q[0], atol=1e-6)
    limit = 1e-8 if stabilisation is Stabilisation.BAUMGARTE else 1e-12
    assert simulation.position_drift.max() < limit


def test_feedforward_alone_follows_for_a_while(winx: Winx, ride: RideModel) -> None:
    motion, forces = profile_forces(winx, ride, 3.0)
    simulation = simulate(
        ride,
        forces,
        motion.q[0, 0],
        motion.q[1, 0],
        stabilisation=Stabilisation.PROJECTION,
        output_period=0.1,
    )
    reference = profile_motion(winx.geometry, winx.optimum, simulation.times)
    np.testing.assert_allclose(simulation.q, reference.q[0], atol=1e-5)


def test_baumgarte_pulls_a_drifted_state_back(winx: Winx, ride: RideModel) -> None:
    motion, forces = profile_forces(winx, ride, 3.0)
    q0 = motion.q[0, 0].copy()
    q0[3] += 1e-4  # the arm off the rod end by about 0.26 mm
    simulations = {
        stiffness: simulate(
            ride,
            forces,
            q0,
            motion.q[1, 0],
            stabilisation=Stabilisation.BAUMGARTE,
            output_period=0.1,
            alpha=stiffness,
            beta=stiffness,
            servo_frequency=10.0,
        )
        for stiffness in (0.0, 10.0)
    }
    assert simulations[0.0].position_drift[-1] > 0.5 * simulations[0.0].position_drift[0]
    assert simulations[10.0].position_drift[-1] < 1e-6 * simulations[10.0].position_drift[0]


def test_projection_lands_on_the_manifold(winx: Winx, ride: RideModel) -> None:
    motion = profile_motion(winx.geometry, winx.optimum, np.array([1.0]))
    q = motion.q[0, 0] + np.array([0.0, 1e-3, -2e-3, 1e-3, 0.0, 0.0])
    v = motion.q[1, 0] + 0.01
    q, v = project(ride, q, v)
    phi, jacobian = loop(ride, ride.model.createData(), q)
    assert np.abs(phi).max() < 1e-12
    assert np.abs(jacobian @ v).max() < 1e-12
