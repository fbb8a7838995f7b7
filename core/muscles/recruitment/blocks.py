"""The independent blocks of a recruitment problem, each solved as its own programme.

The structure of the equations' coefficients [R^T, G] (coordinates by
variables) is a bipartite graph; its connected components share no
equation and no variable (gait2392: the pelvis with its residuals, each leg
and the lumbar joint), so each is solved alone: smaller, better scaled and
warm-started on its own.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from scipy import sparse
from scipy.sparse.csgraph import connected_components

from kinestream.core.muscles.recruitment.criteria import MinMax
from kinestream.core.muscles.recruitment.highs import new_highs
from kinestream.core.muscles.recruitment.min_max import min_max
from kinestream.core.muscles.recruitment.programme import Programme
from kinestream.core.muscles.recruitment.solution import SolverStatus
from kinestream.core.muscles.recruitment.sqp import sequential

if TYPE_CHECKING:
    import highspy
    import numpy.typing as npt

    from kinestream.core.muscles.recruitment.criteria import Criterion

    FloatArray = npt.NDArray[np.float64]


def decompose(pattern: npt.NDArray[np.bool_], *, muscles: int) -> list[Block]:
    """The connected components of the equations-variables graph, as blocks.

    Variables acting on no equation belong to no block.

    Args:
        pattern: (E, V) true where variable v acts on equation e; the first
            ``muscles`` variables are activations.
        muscles: how many of the V variables are activations.

    """
    equations = pattern.shape[0]
    graph = sparse.bmat([[None, sparse.csr_matrix(pattern)], [sparse.csr_matrix(pattern.T), None]])
    count, labels = connected_components(graph, directed=False)
    blocks = []
    for label in range(count):
        rows = np.flatnonzero(labels[:equations] == label)
        if not rows.size:  # acts on no equation: stays at its bound nearest zero
            continue
        columns = np.flatnonzero(labels[equations:] == label)
        in_block = int(np.sum(columns < muscles))
        blocks.append(Block(rows, columns, in_block))
    return blocks


def unique_point(
    coefficients: FloatArray, target: FloatArray, bounds: FloatArray
) -> FloatArray | None:
    """The one solution of a square, regular system when it is within bounds, else None.

    Whatever the criterion, a regular square system leaves a single feasible
    point; a singular one, or a point out of bounds, goes to the programme.
    """
    try:
        x = np.asarray(np.linalg.solve(coefficients, target), dtype=np.float64)
    except np.linalg.LinAlgError:
        return None
    inside = bool(np.all(x >= bounds[:, 0]) and np.all(x <= bounds[:, 1]))
    error = float(np.abs(coefficients @ x - target).max())
    return x if inside and error <= 1e-9 + 1e-10 * float(np.abs(target).max()) else None


class Block:
    """An independent part of the problem: equations ``rows``, variables ``columns`` of [a, c].

    The first ``muscles`` columns are muscle activations. Its programme
    (:class:`~.programme.Programme`, made on first use) is warm-started frame
    after frame; the min/max criterion goes to HiGHS (:mod:`~.min_max`).
    """

    def __init__(
        self,
        rows: npt.NDArray[np.intp],
        columns: npt.NDArray[np.intp],
        muscles: int,
    ) -> None:
        self.rows, self.columns, self.muscles = rows, columns, muscles
        self.equations, self.variables = len(rows), len(columns)
        self._programme: Programme | None = None
        self._least: Programme | None = None
        self._highs: highspy.Highs | None = None

    def programme(self) -> Programme:
        """The block's programme, made on first use."""
        if self._programme is None:
            self._programme = Programme(self.equations, self.variables)
        return self._programme

    def least_activations(self) -> Programme:
        """The programme of the activations alone (min/max's second stage), made on first use."""
        if self._least is None:
            self._least = Programme(self.equations, self.muscles)
        return self._least

    def highs(self) -> highspy.Highs:
        """The block's HiGHS instance, made on first use."""
        if self._highs is None:
            self._highs = new_highs()
        return self._highs

    def solve(
        self,
        criterion: Criterion,
        coefficients: FloatArray,
        target: FloatArray,
        bounds: FloatArray,
        *,
        toward: FloatArray | None = None,
    ) -> tuple[FloatArray, FloatArray, SolverStatus, int]:
        """Solve the block: x (V,), overflow (E,), status, iterations.

        Args:
            criterion: what x minimises.
            coefficients: (E, V) the equations' coefficients (see
                :meth:`StaticOptimization.coefficients`).
            target: (E,) the generalized forces to produce, N m or N.
            bounds: (V, 2) lower and upper bounds of x.
            toward: (V,) minimise sum (x - toward)^2 instead, whatever the criterion.

        """
        if not self.variables:  # nothing acts on these coordinates: all of it overflows
            return np.zeros(0), target.copy(), SolverStatus.SOLVED, 0
        if self.variables == self.equations:  # e.g. residuals alone: one feasible point at most
            unique = unique_point(coefficients, target, bounds)
            if unique is not None:
                return unique, np.zeros(self.equations), SolverStatus.SOLVED, 0
        if isinstance(criterion, MinMax) and self.muscles and toward is None:
            return min_max(
                self.highs(),
                self.least_activations(),
                coefficients,
                target,
                bounds,
                muscles=self.muscles,
            )
        programme = self.programme()
        if toward is not None or isinstance(criterion, MinMax) or criterion.p == 2:  # noqa: PLR2004
            z, status, iterations = programme.least_squares(
                coefficients, target, bounds, toward=toward
            )
        else:
            z, status, iterations = sequential(programme, coefficients, target, bounds, criterion.p)
        return z[: self.variables], programme.overflow_of(z), status, iterations
