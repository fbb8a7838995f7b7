"""The independent blocks of a problem, against a hand-drawn structure."""

from __future__ import annotations

import numpy as np

from kinestream.core.muscles.recruitment.blocks import decompose, unique_point
from kinestream.core.muscles.recruitment.criteria import QUADRATIC, MinMax
from kinestream.core.muscles.recruitment.solution import SolverStatus

# equation 0: variables 0, 1 (muscles); equation 1: variable 2 (a control);
# equation 2: nothing; variable 3: no equation
PATTERN = np.array(
    [
        [True, True, False, False],
        [False, False, True, False],
        [False, False, False, False],
    ]
)


def test_blocks_are_the_connected_components() -> None:
    blocks = decompose(PATTERN, muscles=2)
    found = {(tuple(b.rows), tuple(b.columns), b.muscles) for b in blocks}
    assert found == {((0,), (0, 1), 2), ((1,), (2,), 0), ((2,), (), 0)}


def test_blocks_solve_each_its_part() -> None:
    by_rows = {tuple(b.rows): b for b in decompose(PATTERN, muscles=2)}
    # nothing acts on equation 2: all of it overflows
    x, overflow, status, _ = by_rows[2,].solve(
        QUADRATIC, np.zeros((1, 0)), np.array([5.0]), np.zeros((0, 2))
    )
    assert (x.size, status) == (0, SolverStatus.SOLVED)
    np.testing.assert_array_equal(overflow, [5.0])
    # one variable for one equation: its one feasible point, whatever the criterion
    x, overflow, status, iterations = by_rows[1,].solve(
        MinMax(), np.array([[2.0]]), np.array([1.0]), np.array([[-1.0, 1.0]])
    )
    assert (status, iterations) == (SolverStatus.SOLVED, 0)
    np.testing.assert_allclose(x, [0.5], atol=1e-15)
    np.testing.assert_array_equal(overflow, [0.0])
    # min/max of two muscles: a1 + a2 = 1 at a1 = a2 = 0.5
    x, overflow, status, _ = by_rows[0,].solve(
        MinMax(), np.array([[1.0, 1.0]]), np.array([1.0]), np.array([[0.0, 1.0], [0.0, 1.0]])
    )
    assert status == SolverStatus.SOLVED
    np.testing.assert_allclose(x, [0.5, 0.5], atol=1e-6)


def test_blocks_unique_point_of_a_square_system() -> None:
    coefficients = np.array([[2.0, 0.0], [1.0, 1.0]])
    inside = np.array([[-1.0, 1.0], [-1.0, 1.0]])
    x = unique_point(coefficients, np.array([1.0, 1.0]), inside)
    assert x is not None
    np.testing.assert_allclose(x, [0.5, 0.5], atol=1e-15)
    assert unique_point(coefficients, np.array([4.0, 1.0]), inside) is None  # x1 = 2: out
    assert unique_point(np.ones((2, 2)), np.array([1.0, 1.0]), inside) is None  # singular
