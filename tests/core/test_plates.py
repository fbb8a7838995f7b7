"""Force plates as body loads: assignment, interpolation, reference points."""

from __future__ import annotations

import numpy as np
import pytest

from kinestream.core.errors import ModelError
from kinestream.core.plates import PlateSamples, parse_assignment, plate_loads, reference_point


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
    np.testing.assert_allclose(loads[0].point, [[0.2, 0.3, 0.0]] * 3)


def test_plates_reference_point() -> None:
    corners = np.array([[0, 0, 0], [0.6, 0, 0], [0.6, 0.4, 0], [0, 0.4, 0]], dtype=float)
    np.testing.assert_allclose(reference_point(2, corners.reshape(-1)), [0.3, 0.2, 0.0])
    np.testing.assert_allclose(reference_point(0, np.zeros(0)), np.zeros(3))
