"""Ride profiles too fast for their motion to be a number: refused by name, never an overflow."""

from __future__ import annotations

import dataclasses
import json
from typing import TYPE_CHECKING

import pytest

from kinestream.core.errors import RideError
from kinestream.core.ride.profiles import profile_jets, times
from kinestream.core.ride.session import read_profile

if TYPE_CHECKING:
    from pathlib import Path

    from kinestream.core.ride.parameters import Winx


@pytest.mark.parametrize(
    ('values', 'named'),
    [
        ({'omega_s': 1e308}, r'alpha_s = 0\.3, omega_s = 1e\+308 rad/s'),
        ({'omega_6': 1e120}, r'alpha_6 = 0\.785\d*, omega_6 = 1e\+120 rad/s'),
        ({'alpha_6': 1e308}, r'alpha_6 = 1e\+308, omega_6'),
    ],
)
def test_profile_refuses_a_motion_whose_jerk_overflows(
    tmp_path: Path, winx: Winx, values: dict[str, float], named: str
) -> None:
    path = tmp_path / 'fast.json'
    path.write_text(json.dumps(values))
    with pytest.raises(RideError, match=rf'^{path}: ride profile: {named}.*overflows'):
        read_profile(path, winx.optimum)


def test_profile_jets_refuse_an_angle_that_overflows(winx: Winx) -> None:
    """omega_1 t beyond any float after 1.8 s: refused at the first such instant, by name."""
    profile = dataclasses.replace(winx.optimum, omega_1=1e308)
    assert profile_jets(profile, times(1.7, 0.1)).shape == (4, 17, 4)  # a number up to there
    with pytest.raises(
        RideError, match=r'theta1 is not a number at t = 1\.8 s \(omega_1 = 1e\+308'
    ):
        profile_jets(profile, times(3.0, 0.1))
