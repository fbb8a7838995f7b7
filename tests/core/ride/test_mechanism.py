"""The WINX mechanism: recursive against global kinematics, the singularity, differentiation."""

from __future__ import annotations

import dataclasses
import json
from typing import TYPE_CHECKING

import numpy as np
import pytest

from kinestream.core.errors import RideError
from kinestream.core.ride import mechanism
from kinestream.core.ride.global_formulation import (
    ride_model,
    seat_rotations,
    seat_states,
    solve_global,
)
from kinestream.core.ride.parameters import CM, STANDARD_GRAVITY, load_winx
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
    # the passenger axes: Pinocchio's seat frame, its own chain of placements and joints
    np.testing.assert_allclose(seat_rotations(ride, solution.q), motion.rotation[0], atol=1e-10)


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


def hand_start(data: Path) -> dict[str, np.ndarray | float]:
    """The seat at the ride's start (s, theta1, theta5, theta6 all 0) by hand, from winx_ride.json.

    The arm's elevation theta4 from the loop's triangle (pivots h apart, arm L5
    to the rod end, rod end d = L3 + L4 from the lower pivot; law of cosines
    at the arm pivot, whose angle from the downward column is 90 degrees +
    theta4); then the chain of winx_ride.md, steps 6 to 9, written out with
    theta5 = theta6 = 0: the seat point, in the arm's frame, is the hub
    (L5 + L6 cos phi1, 0, L6 sin phi1) plus the rotor offset (L7 + L8 cos phi2,
    L8 sin phi2, 0) plus the seat point (L10, 0, -L9) turned by phi2 about z;
    the arm's frame is the column's turned up by theta4 about y at height L2.
    Lengths in m, angles in rad; ``x``, ``y``, ``z``: the passenger axes on the ground's.
    """
    model = json.loads((data / 'winx' / 'winx_ride.json').read_text())['geometry_model']
    length = {k: model[k] / 100 for k in model if k.startswith('L') and not k.endswith('_expr')}
    phi1, phi2 = model['phi1'], model['phi2']
    h, d, arm = length['L2'] - length['L1'], length['L3'] + length['L4'], length['L5']
    theta4 = np.arccos((h**2 + arm**2 - d**2) / (2 * h * arm)) - np.pi / 2
    forward = length['L8'] + length['L10']  # both along the rotor's phi2 direction
    along = arm + length['L6'] * np.cos(phi1) + length['L7'] + forward * np.cos(phi2)
    up = length['L6'] * np.sin(phi1) - length['L9']
    c, s = np.cos(theta4), np.sin(theta4)
    return {
        'theta4': theta4,
        'px': c * along - s * up,
        'py': forward * np.sin(phi2),
        'pz': length['L2'] + s * along + c * up,
        # the seat's x axis (1, 0, 0) turned by phi2 about z, then up by theta4 about y
        'x': np.array([c * np.cos(phi2), np.sin(phi2), s * np.cos(phi2)]),
        'y': np.array([-c * np.sin(phi2), np.cos(phi2), -s * np.sin(phi2)]),
        'z': np.array([-s, 0.0, c]),
    }


def test_seat_start_position_by_hand(winx: Winx, data: Path) -> None:
    start = hand_start(data)
    motion = profile_motion(winx.geometry, winx.optimum, np.array([0.0]))
    assert motion.q[0, 0, 3] == pytest.approx(start['theta4'], abs=1e-12)
    expected = [start['px'], start['py'], start['pz']]
    np.testing.assert_allclose(motion.position[0, 0], expected, atol=1e-12)
    axes = np.stack([start['x'], start['y'], start['z']], axis=1)
    np.testing.assert_allclose(motion.rotation[0, 0], axes, atol=1e-12)


def test_passenger_at_rest_feels_one_g_up_the_spine(winx: Winx, data: Path) -> None:
    # at rest at the start: f = R^T (0, 0, g) / g, the ground's up on the passenger axes
    start = hand_start(data)
    motion = seat_motion(winx.geometry, np.zeros((4, 1, 4)), np.array([0.0]))
    force = motion.specific_force(winx.inertia.gravity)[0]
    up = np.array([start['x'][2], start['y'][2], start['z'][2]])
    np.testing.assert_allclose(force, up, atol=1e-12)
    assert np.linalg.norm(force) == pytest.approx(1.0, abs=1e-12)
    # the arm rises 0.39 degree at zero stroke: the spine tilts by as much, +z, pressed in
    assert np.arccos(force[2]) == pytest.approx(start['theta4'], abs=1e-9)
    # and in any pose at rest the seat reads 1 g
    rng = np.random.default_rng(0)
    poses = np.zeros((4, 50, 4))
    poses[0] = rng.uniform([-np.pi, 0.0, -np.pi, -np.pi], [np.pi, 0.8, np.pi, np.pi], (50, 4))
    rest = seat_motion(winx.geometry, poses, np.zeros(50)).specific_force(winx.inertia.gravity)
    np.testing.assert_allclose(np.linalg.norm(rest, axis=1), 1.0, atol=1e-12)


def test_passenger_x_points_forward(winx: Winx, data: Path) -> None:
    # the column alone turning at 2 rad/s, at the start: the seat point's acceleration is
    # centripetal, -omega^2 (px, py, 0); the seat faces outward (x is 45 degrees off the
    # arm), so the spin throws the passenger forward: the seat pushes them back, f_x < 0
    start, omega = hand_start(data), 2.0
    driven = np.zeros((4, 1, 4))
    driven[1, 0, 0] = omega  # theta1's rate
    motion = seat_motion(winx.geometry, driven, np.array([0.0]))
    accel = -(omega**2) * np.array([start['px'], start['py'], 0.0])
    felt = accel + np.array([0.0, 0.0, STANDARD_GRAVITY])
    expected = [felt @ start['x'], felt @ start['y'], felt @ start['z']]
    force = motion.specific_force(winx.inertia.gravity)[0] * STANDARD_GRAVITY
    np.testing.assert_allclose(force, expected, atol=1e-10)
    assert expected[0] < -2 * STANDARD_GRAVITY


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
