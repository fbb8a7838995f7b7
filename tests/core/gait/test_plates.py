"""Force plates as body loads: assignment, interpolation, reference points."""

from __future__ import annotations

import numpy as np
import pytest

from kinestream.core.errors import ModelError
from kinestream.core.gait.plates import (
    PlateSamples,
    parse_assignment,
    plate_forces,
    plate_loads,
    reference_point,
)
from kinestream.core.model.external_loads import ExternalForce


def test_plates_assignment_parsing() -> None:
    assert parse_assignment(['1=LFoot', ' 2 = RFoot ']) == {'1': 'LFoot', '2': 'RFoot'}
    with pytest.raises(ModelError, match="'1:LFoot'"):
        parse_assignment(['1:LFoot'])


def test_plates_loads_interpolate_and_skip_unassigned() -> None:
    times = np.array([0.0, 0.01, 0.02])
    force = np.array([[0.0, 0.0, 100.0], [0.0, 0.0, 200.0], [0.0, 0.0, 300.0]])
    plates = [
        PlateSamples('1', times, force, np.zeros((3, 3)), np.array([0.2, 0.3, 0.0])),
        PlateSamples('3', times, force, np.zeros((3, 3)), np.zeros(3)),
    ]
    loads = plate_loads(plates, {'1': 'LFoot'}, np.array([0.005, 0.015, 0.5]))
    assert [load.body for load in loads] == ['LFoot']
    np.testing.assert_allclose(loads[0].force[:, 2], [150.0, 250.0, 0.0])
    np.testing.assert_allclose(loads[0].point[:2], [[0.2, 0.3, 0.0]] * 2)  # zero load after
    np.testing.assert_allclose(loads[0].torque[2], 0.0)


def test_plates_reference_point() -> None:
    corners = np.array([[0, 0, 0], [0.6, 0, 0], [0.6, 0.4, 0], [0, 0.4, 0]], dtype=float)
    np.testing.assert_allclose(reference_point(2, corners.reshape(-1)), [0.3, 0.2, 0.0])
    np.testing.assert_allclose(reference_point(0, np.zeros(0)), np.zeros(3))


def test_plates_automatic_assignment_matches_the_workshop(data) -> None:
    """ChgtDirection04: CusToM's workshop assigns platform 1 to the left foot, 2 to the right."""
    import logging  # noqa: PLC0415

    from kinestream.core.capture.c3d import read_c3d  # noqa: PLC0415
    from kinestream.core.gait.kinematics import InverseKinematics  # noqa: PLC0415
    from kinestream.core.gait.plates import assign_by_proximity  # noqa: PLC0415
    from kinestream.core.model.custom import custom_leg_model  # noqa: PLC0415
    from kinestream.core.model.multibody import build_multibody  # noqa: PLC0415

    logging.disable(logging.WARNING)
    folder = data / 'custom'
    model = custom_leg_model(folder, height=1.78, mass=80.0)
    multibody = build_multibody(model)
    capture = read_c3d(folder / 'ChgtDirection04.c3d')
    markers = list(model.markers)
    q = (
        InverseKinematics(multibody, markers, capture.markers.labels)
        .solve(capture.markers.positions)
        .q
    )
    logging.disable(logging.NOTSET)
    plates = capture.force_plates
    samples = [
        PlateSamples(
            p.name,
            plates.sampling.times,
            p.force,
            p.moment,
            reference_point(p.type, p.corners.reshape(-1)),
            np.where(p.cop_valid[:, None], p.center_of_pressure, np.nan),
        )
        for p in plates.plates
    ]
    seen: set[tuple[str, str]] = set()
    for i in range(0, capture.n_frames, 5):
        feet = multibody.body_origins(q[i], ['LFoot', 'RFoot'])
        seen |= set(assign_by_proximity(samples, capture.frame_times[i], feet).items())
    assert seen == {('1', 'LFoot'), ('2', 'RFoot')}


def _plate(name: str, times: list[float], cop: list[float] | None = None) -> PlateSamples:
    n = len(times)
    force = np.tile([0.0, 0.0, 500.0], (n, 1))
    return PlateSamples(
        name,
        np.array(times),
        force,
        np.zeros((n, 3)),
        np.zeros(3),
        cop=np.tile(cop if cop is not None else [np.nan] * 3, (n, 1)),
        free_moment=np.zeros((n, 3)),
    )


def test_plates_forces_of_assigned_plates_and_the_absent_ones() -> None:
    plates = [_plate('1', [0.0, 0.01]), _plate('2', [0.02, 0.03]), _plate('9', [0.0, 0.01])]
    assignment = {'1': 'LFoot', '2': 'RFoot'}
    forces, absent = plate_forces(plates, 0.005, assignment=assignment, external={})
    assert [f.external.body for f in forces] == ['LFoot', 'RFoot']  # '9' has no body
    assert absent == ['2']  # its samples do not reach back to 0.005 s
    _, absent = plate_forces(plates[1:2], 0.005, assignment=assignment, external={})
    assert absent == ['every plate']


def test_plates_forces_auto_assigned_to_the_nearest_foot() -> None:
    plates = [_plate('1', [0.0, 0.01], cop=[0.9, 0.0, 0.0]), _plate('2', [0.0, 0.01])]
    feet = {'LFoot': np.zeros(3), 'RFoot': np.array([1.0, 0.0, 0.0])}
    forces, absent = plate_forces(plates, 0.005, assignment={'1': 'LFoot'}, external={}, feet=feet)
    assert [(f.external.name, f.external.body) for f in forces] == [('1', 'RFoot')]
    assert absent == []  # none expected: '2' is unloaded, assigned to no body


def test_plates_forces_of_external_forces_at_their_point() -> None:
    external = ExternalForce(
        name='right',
        body='calcn_r',
        force_frame='ground',
        point_frame='ground',
        force='ground_force_v',
        point='ground_force_p',
        torque='ground_torque_',
    )
    plates = [_plate('right', [0.0, 0.01], cop=[0.3, 0.0, 0.1])]
    forces, absent = plate_forces(
        plates, 0.005, assignment={'right': 'calcn_r'}, external={'right': external}
    )
    assert forces[0].external is external
    np.testing.assert_array_equal(forces[0].point, [[0.3, 0.0, 0.1]] * 2)  # the COP, not (0, 0, 0)
    assert absent == []
