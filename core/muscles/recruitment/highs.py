"""HiGHS: the min/max criterion's linear programme, and a second solver for tests and bench."""

from __future__ import annotations

from typing import TYPE_CHECKING

import highspy
import numpy as np

from kinestream.core.muscles.recruitment.solution import SolverStatus

if TYPE_CHECKING:
    import numpy.typing as npt

    FloatArray = npt.NDArray[np.float64]

#: HiGHS QP iterations before it gives up (its active set can cycle).
QP_ITERATIONS = 20_000


def new_highs() -> highspy.Highs:
    """A silent HiGHS instance (HiGHS prints its banner once per process).

    Its QP solver can cycle on degenerate programmes (seen on min/max node
    problems of MusIC's databases): an iteration limit makes it give up, and
    the caller falls back (the LP's vertex, or a failed frame), in bounded time.
    """
    highs = highspy.Highs()  # type: ignore[no-untyped-call]
    highs.silent()
    highs.setOptionValue('qp_iteration_limit', QP_ITERATIONS)
    return highs


def highs_qp(
    highs: highspy.Highs,
    *,
    hessian: FloatArray,
    linear: FloatArray,
    matrix: FloatArray,
    target: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    warm: bool = False,
) -> tuple[FloatArray, SolverStatus]:
    """Minimise x.H.x / 2 + linear.x subject to matrix x = target, lower <= x <= upper, H diagonal.

    ``warm``: start from the basis of the last programme the instance solved,
    when it had the same shape (a stream's next frame: a few simplex pivots).

    HiGHS's active-set QP solver: exact on the min/max's second stage (many
    activations on their common upper bound, a feasible set that is nearly a
    point) and under the exact penalty's large costs.
    """
    rows, columns = matrix.shape
    # column-wise, its nonzeros only, handed over as arrays (a HighsModel's fields, set one by
    # one, and scipy's csc_matrix of the dense programme took 0.2-0.3 ms a call)
    by_column = np.asarray(matrix, dtype=np.float64).T
    nonzero = by_column != 0
    start = np.concatenate([[0], np.cumsum(nonzero.sum(axis=1))]).astype(np.int32)
    index = np.nonzero(nonzero)[1].astype(np.int32)
    value = by_column[nonzero]
    lower, upper = np.asarray(lower, dtype=np.float64), np.asarray(upper, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    cost = np.asarray(linear, dtype=np.float64)
    lp = (cost, lower, upper, target, target, start, index, value)
    continuous = np.zeros(columns, dtype=np.int32)
    curved = np.flatnonzero(hessian)
    # a programme of the shape of the last one (the next frame's) starts from its basis
    basis = highs.getBasis() if warm else None
    shape = (highs.getNumCol(), highs.getNumRow())
    colwise, minimise = int(highspy.MatrixFormat.kColwise), int(highspy.ObjSense.kMinimize)
    if len(curved):  # HiGHS's arguments in its order: sizes, formats, sense, offset, arrays
        triangular = int(highspy.HessianFormat.kTriangular)
        q_start = np.searchsorted(curved, np.arange(columns + 1)).astype(np.int32)
        q_value = np.asarray(hessian, dtype=np.float64)[curved]
        highs.passModel(
            columns, rows, len(value), len(curved), colwise, triangular, minimise, 0.0,
            *lp, q_start, curved.astype(np.int32), q_value, continuous,
        )  # fmt: skip
    else:
        highs.passModel(columns, rows, len(value), colwise, minimise, 0.0, *lp, continuous)
    if basis is not None and basis.valid and shape == (columns, rows):
        highs.setBasis(basis)
    highs.run()
    if highs.getModelStatus() != highspy.HighsModelStatus.kOptimal:
        return np.full(columns, np.nan), SolverStatus.FAILED
    return np.asarray(highs.getSolution().col_value), SolverStatus.SOLVED
