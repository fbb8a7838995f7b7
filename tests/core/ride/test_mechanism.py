"""The WINX mechanism: recursive against global kinematics, the singularity, differentiation."""

from __future__ import annotations

import dataclasses
import json
from typing import TYPE_CHECKING

import numpy as np
import pytest

from kinestream.core.errors import RideError
from kinestream.core.ride import mechanism
from kinestream.core.ride.multibody import ride_model, seat_states, solve_global
from kinestream.core.ride.parameters import CM, load_winx
from kinestream.core.ride.profiles import profile_jets, sampled_jets, times
from kinestream.core.ride.seat import profile_motion, seat_motion

if TYPE_CHECKING:
    from pathlib import Path

    from kinestream.core.ride.parameters import Winx


def test_parameters_in_si(winx: Winx, data: Path) -> None:
    document = json.loads((data / 'winx' / 'winx_ride.json').read_text())
    assert pytest.approx(document['geometry_model']['L5'] * CM) == winx.geometry.L5
    assert winx.optimum.alpha_s == pytest.approx(document['optimized_parameters']['alpha_s'] * CM)
    derived = document['derived_by_reporter_not_in_repo']['s_max_for_loop_closure_cm']
    assert winx.geometry.singular_stroke == pytest.approx(derived * CM, abs=1e-4)


def test_parameters_missing_field_is_named(tmp_path: Path, data: Path) -> None:
    document = json.loads((data / 'winx' / 'winx_ride.json').read_text())
    del document['geometry_model']['L6']
    path = tmp_path / 'ride.json'
    path.write_text(json.dumps(document))
    with pytest.raises(RideError, match=r'ride\.json.*geometry_model'):
        load_winx(path)


def test_recursive_equals_global_kinematics(winx: Winx) -> None:
    t = times(30.0, 0.05)
    motion = profile_motion(winx.geometry, winx.optimum, t)
    ride = ride_model(winx.geometry, winx.inertia)
    solution = solve_global(ride, profile_jets(winx.optimum, t), t)
    np.testing.assert_allclose(solution.q, motion.q[0], atol=1e-10)
    np.testing.assert_allclose(solution.v, motion.q[1], atol=1e-9)
    np.testing.assert_allclose(solution.a, motion.q[2], atol=1e-9)
    states = seat_states(ride, solution.q, solution.v, solution.a)
    for order in range(3):  # position m, velocity m/s, acceleration m/s^2
        np.testing.assert_allclose(states[:, order], motion.position[order], atol=1e-9)


def test_arm_elevation_matches_source(winx: Winx, data: Path) -> None:
    document = json.loads((data / 'winx' / 'winx_ride.json').read_text())
    table = document['derived_by_reporter_not_in_repo']['main_arm_elevation_deg_vs_s_cm']
    strokes = [float(s) * CM for s in table if float(s) * CM < winx.geometry.singular_stroke]
    stroke = np.zeros((4, len(strokes)))
    stroke[0] = strokes
    angles = mechanism.solve_loop(winx.geometry, stroke, np.zeros(len(strokes)))
    expected = [table[s] for s in table if float(s) * CM < winx.geometry.singular_stroke]
    np.testing.assert_allclose(np.degrees(angles[0, :, 1]), expected, atol=0.01)


@pytest.mark.parametrize('formulation', ['recursive', 'global'])
def test_singular_profile_is_refused(winx: Winx, formulation: str) -> None:
    # s = alpha_s (1 - cos) reaches 2 alpha_s = 90 cm, past the singular 85.05 cm
    profile = dataclasses.replace(winx.optimum, alpha_s=0.45)
    t = times(10.0, 0.01)
    if formulation == 'recursive':
        with pytest.raises(RideError, match='singular'):
            profile_motion(winx.geometry, profile, t)
    else:
        ride = ride_model(winx.geometry, winx.inertia)
        with pytest.raises(RideError, match='singular'):
            solve_global(ride, profile_jets(profile, t), t)


def test_global_detects_rank_loss_before_the_loop_opens(winx: Winx) -> None:
    # approach the singular stroke from below: the Jacobian's rank loss, not a failed Newton
    t = np.array([0.0, 1.0])
    driven = np.zeros((4, 2, 4))
    driven[0, :, 1] = [0.5, winx.geometry.singular_stroke - 1e-9]
    with pytest.raises(RideError, match='loses rank'):
        solve_global(ride_model(winx.geometry, winx.inertia), driven, t)


def test_seat_derivatives_match_finite_differences(winx: Winx) -> None:
    step = 1e-3
    t = np.arange(0.0, 20.0, step)
    motion = profile_motion(winx.geometry, winx.optimum, t)
    position = motion.position[0]
    for order in (1, 2, 3):  # central differences of the order below
        lower = motion.position[order - 1]
        difference = (lower[2:] - lower[:-2]) / (2 * step)
        scale = np.abs(motion.position[order]).max()
        np.testing.assert_allclose(difference, motion.position[order][1:-1], atol=1e-4 * scale)
    second = (position[2:] - 2 * position[1:-1] + position[:-2]) / step**2
    np.testing.assert_allclose(second, motion.position[2][1:-1], atol=1e-3)
    rate = (motion.rotation[0][2:] - motion.rotation[0][:-2]) / (2 * step)
    np.testing.assert_allclose(rate, motion.rotation[1][1:-1], atol=1e-4)


def test_seat_frame_is_a_rotation(winx: Winx) -> None:
    motion = profile_motion(winx.geometry, winx.optimum, times(30.0, 0.1))
    rotation = motion.rotation[0]
    identity = np.einsum('nji,njk->nik', rotation, rotation)
    np.testing.assert_allclose(identity, np.broadcast_to(np.eye(3), identity.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(rotation), 1.0, atol=1e-12)


def test_passenger_at_rest_feels_one_g_up_the_spine(winx: Winx) -> None:
    t = times(1.0, 0.1)
    motion = seat_motion(winx.geometry, np.zeros((4, t.size, 4)), t)
    force = motion.specific_force(winx.inertia.gravity)
    np.testing.assert_allclose(np.linalg.norm(force, axis=1), 9.81 / 9.80665, rtol=1e-12)
    # at zero stroke the arm rises 0.39 degree, so the spine tilts by as much: +z, pressed in
    tilt = np.degrees(np.arccos(force[:, 2] / np.linalg.norm(force, axis=1)))
    np.testing.assert_allclose(tilt, np.degrees(motion.q[0, :, 3]), atol=1e-9)


def test_sampled_trajectory_matches_profile(winx: Winx) -> None:
    # the ride sampled at 100 Hz, its derivatives by the quintic spline, against the profile's
    samples_t = np.arange(0.0, 30.0 + 1e-9, 0.01)
    samples = profile_jets(winx.optimum, samples_t)[0]
    t = times(29.0, 0.1, start=1.0)
    sampled = seat_motion(winx.geometry, sampled_jets(samples_t, samples, t), t)
    exact = profile_motion(winx.geometry, winx.optimum, t)
    for order, tolerance in enumerate((1e-9, 1e-7, 1e-5, 1e-3)):
        np.testing.assert_allclose(
            sampled.position[order], exact.position[order], atol=tolerance, err_msg=f'order {order}'
        )


def test_sampled_trajectory_refuses_nan() -> None:
    samples_t = np.arange(0.0, 1.0, 0.1)
    samples = np.zeros((samples_t.size, 4))
    samples[4, 3] = np.nan
    with pytest.raises(RideError, match='theta6 is not finite at sample 4'):
        sampled_jets(samples_t, samples, samples_t)


def test_workspace_covers_the_ride(winx: Winx) -> None:
    motion = profile_motion(winx.geometry, winx.optimum, times(180.0, 0.05))
    space = motion.workspace()
    point = motion.position[0]
    assert np.all(point >= space.lower)
    assert np.all(point <= space.upper)
    # the seat point is never farther from the column than the arm, rotor and seat reach
    g = winx.geometry
    reach = g.L5 + g.L6 + g.L7 + g.L8 + np.hypot(g.L9, g.L10)
    assert 0 < space.radius[0] < space.radius[1] < reach


@pytest.mark.parametrize(('duration', 'period'), [(-1.0, 0.1), (10.0, 0.0), (np.nan, 0.1)])
def test_times_refuse_bad_values(duration: float, period: float) -> None:
    with pytest.raises(RideError, match='positive'):
        times(duration, period)
