"""The tables' multilinear lookup against hand-computed interpolation."""

from __future__ import annotations

import numpy as np

from kinestream.core.muscles.music.interpolation import Lookup
from kinestream.core.muscles.music.storage import JointTable

# table 0: coordinate 0 on a grid of 3, muscles 0 and 1 (+tau_ref, then -tau_ref)
LINE = JointTable(
    coordinate=0,
    axes=np.array([0]),
    grids=(np.array([0.0, 1.0, 2.0]),),
    muscles=np.array([0, 1]),
    shares=np.array(
        [[[1.0, 0.0], [0.5, 0.5], [0.0, 1.0]], [[0.2, 0.8], [0.4, 0.6], [0.6, 0.4]]],
        dtype=np.float32,
    ),
)
# table 1: coordinate 1, coupled to coordinate 0 (axes 1 then 0), muscle 2; nodes in
# C order over (q1 in {0, 1}) x (q0 in {0, 2})
PLANE = JointTable(
    coordinate=1,
    axes=np.array([1, 0]),
    grids=(np.array([0.0, 1.0]), np.array([0.0, 2.0])),
    muscles=np.array([2]),
    shares=np.array([[[1.0], [2.0], [3.0], [4.0]], [[0.0], [0.0], [0.0], [0.0]]], np.float32),
)


def test_interpolation_is_linear_along_one_axis() -> None:
    lookup = Lookup.of([LINE])
    both = np.array([False])
    np.testing.assert_allclose(lookup.shares(np.array([0.25]), both), [0.875, 0.125])
    np.testing.assert_allclose(lookup.shares(np.array([0.5]), ~both), [0.3, 0.7])
    # beyond the grid: extrapolated from the last cell, and never below 0
    np.testing.assert_allclose(lookup.shares(np.array([2.5]), both), [0.0, 1.25])


def test_interpolation_is_bilinear_on_a_plane_beside_a_line() -> None:
    lookup = Lookup.of([LINE, PLANE])
    q = np.array([0.5, 0.25])  # q0 halfway to 2 on the plane's second axis, q1 a quarter
    shares = lookup.shares(q, np.array([False, False]))
    # the line's two muscles, then the plane's: f(q1, q0) = 1 + 2 q1 + q0 / 2
    np.testing.assert_allclose(shares, [0.75, 0.25, 1.0 + 0.5 + 0.25], atol=1e-12)
    np.testing.assert_array_equal(lookup.slot_muscle, [0, 1, 2])
    np.testing.assert_array_equal(lookup.slot_table, [0, 0, 1])
