"""Actuators' generalized forces against the virtual work of their forces, by finite differences."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
import pytest

from kinestream.core.model.actuators import Actuator, ActuatorMap, read_actuators
from kinestream.core.model.custom import custom_leg_model
from kinestream.core.model.multibody import build_multibody
from kinestream.core.model.osim import GROUND, read_osim

if TYPE_CHECKING:
    from pathlib import Path

STEP = 1e-6  # rad or m, the finite differences' step


def body_frame_actuators(bodies: tuple[str, str, str], coordinate: str) -> list[Actuator]:
    """A reserve, forces and a torque given in body frames (``bodies``: two legs' and a thigh's)."""
    shank, other_shank, thigh = bodies
    return [
        Actuator('reserve', 'CoordinateActuator', 4.0, -1, 1, coordinate=coordinate),
        Actuator(
            'push_in_body',
            'PointActuator',
            3.0,
            -1,
            1,
            body=thigh,
            point=np.array([0.01, -0.2, 0.03]),
            direction=np.array([0.3, 0.9, -0.2]),
            is_global=False,
        ),
        Actuator(
            'push_at_ground_point',
            'PointActuator',
            2.0,
            -1,
            1,
            body=other_shank,
            point=np.array([0.1, 0.4, -0.1]),
            point_is_global=True,
            direction=np.array([0.0, 0.6, 0.8]),
            is_global=False,
        ),
        Actuator(
            'twist_between_bodies',
            'TorqueActuator',
            5.0,
            -1,
            1,
            body=shank,
            other_body=thigh,
            direction=np.array([0.2, 0.1, 0.97]),
            is_global=False,
        ),
    ]


def placements(multibody, q: np.ndarray, bodies: list[str]) -> dict[str, pin.SE3]:
    """Each body's frame in ground at coordinates q (n,), ground and bodies alike."""
    data = multibody.model.createData()
    q_pin, _, _ = multibody.terms(q[None, :])
    pin.framesForwardKinematics(multibody.model, data, q_pin[0])
    return {
        b: pin.SE3.Identity() if b == GROUND else pin.SE3(data.oMf[multibody.body_frames[b]])
        for b in bodies
    }


def virtual_work(multibody, actuator: Actuator, q: np.ndarray) -> np.ndarray:
    """(n,) the actuator's generalized force at unit control: its power per unit rate of each q."""
    out = np.zeros(multibody.nq)
    if actuator.kind == 'CoordinateActuator':
        out[multibody.coordinates.index(actuator.coordinate)] = actuator.optimal_force
        return out
    bodies = [actuator.body, actuator.other_body]
    body = placements(multibody, q, bodies)[actuator.body]
    direction = actuator.direction if actuator.is_global else body.rotation @ actuator.direction
    # the point moves with the body (a global point: the body's point there at q)
    local = body.actInv(actuator.point) if actuator.point_is_global else actuator.point
    for i in range(multibody.nq):
        step = np.zeros(multibody.nq)
        step[i] = STEP
        ahead, behind = (
            placements(multibody, q + step, bodies),
            placements(multibody, q - step, bodies),
        )
        if actuator.kind == 'PointActuator':
            velocity = (ahead[actuator.body].act(local) - behind[actuator.body].act(local)) / (
                2 * STEP
            )
            out[i] = direction @ velocity
        else:
            # ground-frame angular velocity of each body per unit rate: log of the rotation change
            spins = [
                pin.log3(ahead[b].rotation @ behind[b].rotation.T) / (2 * STEP) for b in bodies
            ]
            out[i] = direction @ (spins[0] - spins[1])
    return out * actuator.optimal_force


@pytest.mark.parametrize('model', ['gait2392', 'custom legs'])
def test_actuators_generalized_forces_are_their_virtual_work(model: str, data: Path) -> None:
    """gait2392's residual actuators and body-frame ones; CusToM's legs (body frames off
    their joints' frames: centres of mass, rotated feet); with the map's own Pinocchio data
    and with the data and slopes of the muscle paths' frame, as static optimisation passes them."""
    if model == 'gait2392':
        folder = data / 'opensim' / 'gait2392_so'
        osim = read_osim(folder / 'subject01_simbody_adjusted_StaticOp.osim')
        given = read_actuators(folder / 'gait2392_SO_weak_Residual_Actuators.xml')
        assert {a.kind for a in given} == {'PointActuator', 'TorqueActuator'}
        extra = body_frame_actuators(('tibia_r', 'tibia_l', 'femur_r'), 'knee_angle_r')
    else:
        osim = custom_leg_model(data / 'custom', height=1.78, mass=80.0)
        given = ()
        extra = body_frame_actuators(('RShank', 'LFoot', 'RThigh'), 'knee_angle_r')
        extra.append(replace(extra[1], name='push_on_foot', body='RFoot'))
    multibody = build_multibody(osim)
    actuators = [*given, *extra]
    mapping = ActuatorMap(multibody, actuators)
    pinocchio_data = multibody.model.createData()
    rng = np.random.default_rng(7)
    for _ in range(3):
        q = rng.uniform(-0.3, 0.3, multibody.nq)
        expected = np.stack([virtual_work(multibody, a, q) for a in actuators], axis=1)
        q_pin, slopes, _ = multibody.terms(q[None, :])
        pin.computeJointJacobians(multibody.model, pinocchio_data, q_pin[0])
        for matrix in (
            mapping.matrix(q),
            mapping.matrix(q, data=pinocchio_data, slopes=slopes[0]),
        ):
            np.testing.assert_allclose(matrix, expected, atol=1e-6 * np.abs(expected).max())
