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
    model = highspy.HighsModel()
    lp = model.lp_
    lp.num_col_, lp.num_row_ = columns, rows
    lp.col_cost_ = np.asarray(linear, dtype=np.float64)
    lp.col_lower_, lp.col_upper_ = lower, upper
    lp.row_lower_ = lp.row_upper_ = target
    # column-wise, its nonzeros only (scipy's csc_matrix of a dense one took 0.13 ms a call)
    by_column = np.asarray(matrix, dtype=np.float64).T
    nonzero = by_column != 0
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_ = np.concatenate([[0], np.cumsum(nonzero.sum(axis=1))])
    lp.a_matrix_.index_ = np.nonzero(nonzero)[1]
    lp.a_matrix_.value_ = by_column[nonzero]
    curved = np.flatnonzero(hessian)
    if len(curved):
        quadratic = model.hessian_
        quadratic.dim_ = columns
        quadratic.format_ = highspy.HessianFormat.kTriangular
        quadratic.start_ = np.searchsorted(curved, np.arange(columns + 1))
        quadratic.index_ = curved
        quadratic.value_ = hessian[curved]
    # a programme of the shape of the last one (the next frame's) starts from its basis
    basis = highs.getBasis() if warm else None
    shape = (highs.getNumCol(), highs.getNumRow())
    highs.passModel(model)
    if basis is not None and basis.valid and shape == (columns, rows):
        highs.setBasis(basis)
    highs.run()
    if highs.getModelStatus() != highspy.HighsModelStatus.kOptimal:
        return np.full(columns, np.nan), SolverStatus.FAILED
    return np.asarray(highs.getSolution().col_value), SolverStatus.SOLVED
