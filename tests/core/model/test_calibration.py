"""CusToM's legs calibrated on a capture made by the model itself."""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING

import numpy as np

from kinestream.core.capture.records import Markers
from kinestream.core.gait.kinematics import InverseKinematics
from kinestream.core.model.calibration import BOUND, calibrate_custom_legs
from kinestream.core.model.custom import calibration_axes, custom_leg_model
from kinestream.core.model.multibody import build_multibody

if TYPE_CHECKING:
    from pathlib import Path

HEIGHT, MASS = 1.78, 80.0


def test_calibrate_custom_legs_on_the_markers_a_capture_has(data: Path) -> None:
    folder = data / 'custom'
    model = custom_leg_model(folder, height=HEIGHT, mass=MASS)
    multibody = build_multibody(model)
    names = [m.name for m in model.markers]
    ik = InverseKinematics(multibody, list(model.markers), names)
    rng = np.random.default_rng(1)
    frames = []
    for k in range(3):
        q = np.zeros(multibody.nq)
        q[:3] = [0.1 * k, 0.0, 0.9]
        q[6:] = rng.uniform(-0.3, 0.3, multibody.nq - 6)
        frames.append(ik.markers_and_jacobian(q)[0])
    positions = np.array(frames)[:, 1:]  # the capture lacks the first marker
    markers = Markers(tuple(names[1:]), positions, np.zeros(positions.shape[:2]))
    logging.disable(logging.WARNING)
    try:
        calibration = calibrate_custom_legs(folder, markers, height=HEIGHT, mass=MASS, step=2)
    finally:
        logging.disable(logging.NOTSET)
    assert calibration.frames == 2  # frames 0 and 2
    # every marker of the capture, on its body of leg_markers.csv; the one it lacks not
    assert {name: body for name, (body, _) in calibration.markers.items()} == {
        m.name: m.body for m in model.markers[1:]
    }
    scaled = calibration.scaled
    assert scaled.markers.rms_after < scaled.rms_nominal
    axes = calibration_axes(folder)
    for k, name in enumerate(names[1:]):
        moved = calibration.markers[name][1] - scaled.markers.nominal[k]
        assert np.all(np.abs(moved) <= BOUND + 1e-12)
        np.testing.assert_allclose(moved[~axes[name]], 0.0, atol=1e-15)  # along its axes only
