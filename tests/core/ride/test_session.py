"""Ride sessions: profile parameters from JSON, trajectories from CSV, the offline report."""

from __future__ import annotations

import csv
from typing import TYPE_CHECKING

import numpy as np
import pytest

from kinestream.core.errors import BagError, RideError
from kinestream.core.ride.assessment import assess_ride
from kinestream.core.ride.profiles import profile_jets, times
from kinestream.core.ride.recording import read_ride
from kinestream.core.ride.session import read_profile, ride_stream

if TYPE_CHECKING:
    from pathlib import Path

    from kinestream.core.ride.parameters import Winx


def test_read_profile_fills_missing_keys(tmp_path: Path, winx: Winx) -> None:
    path = tmp_path / 'p.json'
    path.write_text('{"omega_1": 1.5}')
    profile = read_profile(path, winx.optimum)
    assert profile.omega_1 == 1.5
    assert profile.omega_5 == winx.optimum.omega_5


@pytest.mark.parametrize(
    ('text', 'match'),
    [
        ('{"omega_2": 1}', 'unknown ride parameter.*omega_2'),
        ('{"omega_1": "fast"}', 'omega_1.*not a finite number'),
        ('{"omega_1": NaN}', 'omega_1.*not a finite number'),
        ('{"alpha_s": -0.1}', 'alpha_s.*negative'),
        ('[1, 2]', 'JSON object'),
        ('{', 'cannot read'),
    ],
)
def test_read_profile_names_the_bad_field(
    tmp_path: Path, winx: Winx, text: str, match: str
) -> None:
    path = tmp_path / 'p.json'
    path.write_text(text)
    with pytest.raises(RideError, match=match):
        read_profile(path, winx.optimum)


def test_ride_stream_from_csv_equals_the_profile(tmp_path: Path, winx: Winx) -> None:
    samples_t = times(12.0, 0.005, start=0.0)
    samples = profile_jets(winx.optimum, samples_t)[0]
    path = tmp_path / 'ride.csv'
    with path.open('w', newline='') as stream:
        writer = csv.writer(stream)
        writer.writerow(['time', 'theta1', 's_cm', 'theta5', 'theta6'])
        for t, (theta1, s, theta5, theta6) in zip(samples_t, samples, strict=True):
            writer.writerow([repr(float(v)) for v in (t, theta1, s * 100, theta5, theta6)])
    sampled = ride_stream(winx, duration=10.0, period=0.01, trajectory=path)
    exact = ride_stream(winx, duration=10.0, period=0.01)
    np.testing.assert_allclose(sampled.q, exact.q, atol=1e-9)
    np.testing.assert_allclose(sampled.force, exact.force, atol=1e-4)  # m/s^2 of ~50


def test_ride_stream_csv_missing_column(tmp_path: Path, winx: Winx) -> None:
    path = tmp_path / 'ride.csv'
    path.write_text('time,theta1,theta5\n0,0,0\n')
    with pytest.raises(RideError, match=r'missing column\(s\) s_cm'):
        ride_stream(winx, duration=1.0, period=0.01, trajectory=path)


def test_ride_report_counts(winx: Winx) -> None:
    stream = ride_stream(winx, duration=30.0, period=0.01)
    report = assess_ride(stream.motion, winx.inertia.gravity)
    velocity = stream.motion.velocity()
    assert report.fun[0] == pytest.approx(np.count_nonzero(velocity[:, 0] > 11.11) * 0.01)
    force = stream.force_g
    assert report.time_above[2, 2] == pytest.approx(np.count_nonzero(force[:, 2] >= 2.0) * 0.01)
    assert report.time_above[3, 0] == pytest.approx(np.count_nonzero(force[:, 0] <= -2.0) * 0.01)
    text = report.summary()
    assert 'UNSAFE' in text
    assert 'x-:' in text
    # the ride's time beyond the envelope counts a sample once, beyond on one side or more
    beyond = report.verdict.violated.any(axis=1)
    assert f'beyond the envelope on some side {beyond.sum() * 0.01:.2f} s of 30.0 s' in text
    assert beyond.sum() < report.verdict.violated.sum()  # x- and y+ overlap on this ride


def test_read_ride_of_a_bag_without_a_ride(tmp_path: Path) -> None:
    with pytest.raises(BagError):
        read_ride(tmp_path / 'nothing')
