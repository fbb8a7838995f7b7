"""Inverse dynamics of gait2392 against OpenSim's generalized forces, and a second algorithm."""

from __future__ import annotations

import csv
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
import pytest

from kinestream.core.errors import ModelError
from kinestream.core.gait.dynamics import BodyLoad, inverse_dynamics
from kinestream.core.model.multibody import Multibody, build_multibody
from kinestream.core.model.osim import read_osim

if TYPE_CHECKING:
    from pathlib import Path

TOLERANCE = 1e-3  # N m (N): the bound; the inputs and OpenSim's tau are rounded to 8 digits


def table(path: Path) -> tuple[list[str], np.ndarray]:
    with path.open() as stream:
        rows = list(csv.reader(stream))
    return rows[0], np.array(rows[1:], dtype=np.float64)


@pytest.fixture(scope='module')
def gait2392(data: Path) -> Multibody:
    return build_multibody(
        read_osim(data / 'opensim' / 'gait2392_id' / 'OutputReference' / 'subject01_simbody.osim')
    )


@pytest.fixture(scope='module')
def reference(data: Path) -> dict[str, np.ndarray]:
    folder = data / 'opensim' / 'reference_dynamics'
    header, inputs = table(folder / 'walk1_id_inputs.csv')
    _, grf = table(folder / 'walk1_grf_at_frames.csv')
    tau_header, tau = table(folder / 'walk1_id_tau.csv')
    n = (len(header) - 1) // 3
    return {
        'names': np.array([h[2:] for h in header[1 : n + 1]]),
        'tau_names': np.array([h[4:] for h in tau_header[1:]]),
        'q': inputs[:, 1 : n + 1],
        'u': inputs[:, n + 1 : 2 * n + 1],
        'udot': inputs[:, 2 * n + 1 :],
        'grf': grf[:, 1:],
        'tau': tau[:, 1:],
    }


def loads(grf: np.ndarray) -> list[BodyLoad]:
    return [
        BodyLoad('calcn_r', grf[:, 0:3], grf[:, 3:6], grf[:, 6:9]),
        BodyLoad('calcn_l', grf[:, 9:12], grf[:, 12:15], grf[:, 15:18]),
    ]


def test_model_gait2392_structure(gait2392: Multibody) -> None:
    # 23 coordinates, 4 more Pinocchio dofs: the tibial translations driven by knee_angle
    assert gait2392.nq == 23
    assert gait2392.model.nv == 27
    assert sum(i.mass for i in gait2392.model.inertias) == pytest.approx(72.6, abs=1e-9)
    knee = gait2392.coordinates.index('knee_angle_r')
    assert (gait2392.drivers == knee).sum() == 3


def test_dynamics_reproduces_opensim_generalized_forces(gait2392: Multibody, reference) -> None:
    assert list(reference['names']) == list(gait2392.coordinates)
    assert list(reference['tau_names']) == list(gait2392.coordinates)
    tau = inverse_dynamics(
        gait2392, reference['q'], reference['u'], reference['udot'], loads(reference['grf'])
    )
    error = np.abs(tau - reference['tau']).max(axis=0)
    worst = dict(zip(gait2392.coordinates, error.round(7), strict=True))
    assert error.max() < TOLERANCE, worst


def test_dynamics_rnea_equals_mass_matrix_route(gait2392: Multibody, reference) -> None:
    """tau_pin = M(q) a + h(q, v) - sum J^T f, with CRBA and the frame Jacobians."""
    model = gait2392.model
    data = model.createData()
    q_pin, v_pin, a_pin = gait2392.expand(reference['q'], reference['u'], reference['udot'])
    tau_pin = np.empty_like(q_pin)
    body_loads = loads(reference['grf'])
    for i in range(q_pin.shape[0]):
        mass = pin.crba(model, data, q_pin[i])
        mass = np.triu(mass) + np.triu(mass, 1).T
        h = pin.nonLinearEffects(model, data, q_pin[i], v_pin[i])
        external = np.zeros(model.nv)
        pin.computeJointJacobians(model, data, q_pin[i])
        pin.updateFramePlacements(model, data)
        for load in body_loads:
            frame = gait2392.body_frames[load.body]
            # Jacobian of the body frame, expressed in world axes at the body origin
            jacobian = pin.getFrameJacobian(
                model, data, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
            )
            origin = data.oMf[frame].translation
            moment = np.cross(load.point[i] - origin, load.force[i]) + load.torque[i]
            external += jacobian.T @ np.concatenate([load.force[i], moment])
        tau_pin[i] = mass @ a_pin[i] + h - external
    second = gait2392.generalized(reference['q'], tau_pin)
    first = inverse_dynamics(
        gait2392, reference['q'], reference['u'], reference['udot'], body_loads
    )
    np.testing.assert_allclose(first, second, atol=1e-8)


def test_dynamics_coupling_is_the_derivative_of_the_configuration(
    gait2392: Multibody, reference
) -> None:
    q = reference['q']
    h = 1e-6
    numeric = np.zeros((q.shape[0], gait2392.model.nv))
    for c in range(gait2392.nq):
        step = np.zeros(gait2392.nq)
        step[c] = h
        plus, _, _ = gait2392.expand(q + step)
        minus, _, _ = gait2392.expand(q - step)
        driven = gait2392.drivers == c
        numeric[:, driven] = ((plus - minus) / (2 * h))[:, driven]
    np.testing.assert_allclose(gait2392.coupling(q), numeric, atol=1e-8)


def test_dynamics_load_on_unknown_body(gait2392: Multibody, reference) -> None:
    bad = [BodyLoad('hoof_r', *(reference['grf'][:, 0:3],) * 3)]
    with pytest.raises(ModelError, match='hoof_r'):
        inverse_dynamics(gait2392, reference['q'], reference['u'], reference['udot'], bad)
