"""Fixtures of the ride tests: the WINX ride from the shared data."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest

from kinestream.core.ride.parameters import Winx, load_winx

if TYPE_CHECKING:
    from pathlib import Path


@pytest.fixture(scope='session')
def winx(data: Path) -> Winx:
    """The WINX ride of ../shared/data/winx, in SI."""
    return load_winx(data / 'winx' / 'winx_ride.json')
