"""MusIC's tables looked up at a state: multilinear interpolation of every table at once.

Each table's shares are interpolated multilinearly in the cell of its grid
that holds the state's coordinates (and linearly extrapolated beyond the
grid), in the table of the sign of its coordinate's generalized force. The
tables are flattened into arrays of entries (corner, muscle) over all of
them, so that a frame is a few vectorised gathers and one ``bincount``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Sequence

    import numpy.typing as npt

    from kinestream.core.muscles.music.storage import JointTable

    FloatArray = npt.NDArray[np.float64]
    IntArray = npt.NDArray[np.intp]


@dataclass(frozen=True, slots=True)
class Lookup:
    """Where each table's interpolated shares come from: arrays over tables, entries and slots.

    A table r has D_r grid axes (padded to ``depth`` with axes of weight 0),
    2^D_r corners around the current cell and W_r muscles: the entries
    (corner, muscle) of every table, in one flat array of all the tables.
    Slots are the (table, muscle) pairs, table by table.
    """

    axis: IntArray  # (R, depth) coordinate of each axis
    low: FloatArray  # (R, depth) first grid value
    step: FloatArray  # (R, depth) grid spacing
    cells: IntArray  # (R, depth) index of the last cell (k - 2)
    real: npt.NDArray[np.bool_]  # (R, depth) false on padding axes
    strides: IntArray  # (R, depth) node-index stride of each axis (C order)
    nodes: IntArray  # (R,) nodes per table
    width: IntArray  # (R,) muscles per table
    static: IntArray  # (entries,) flat index in ``values`` at cell 0, sign +
    entry_table: IntArray  # (entries,) table of each entry
    entry_weight: IntArray  # (entries,) flat index in the (R, 2^depth) corner weights
    entry_slot: IntArray  # (entries,) slot of each entry
    slot_muscle: IntArray  # (S,) muscle of each slot
    slot_table: IntArray  # (S,) table of each slot
    values: FloatArray  # every table's shares, flattened one after the other
    corner_factors: IntArray  # (2^depth, depth) 2 d + bit d of each corner

    @classmethod
    def of(cls, tables: Sequence[JointTable]) -> Lookup:
        """The lookup of ``tables``."""
        count, depth = len(tables), max(len(t.axes) for t in tables)
        axis = np.zeros((count, depth), dtype=np.intp)
        low, step = np.zeros((count, depth)), np.ones((count, depth))
        cells = np.ones((count, depth), dtype=np.intp)
        strides = np.zeros((count, depth), dtype=np.intp)
        bits = (np.arange(2**depth)[:, None] >> np.arange(depth)) & 1
        static: list[IntArray] = []
        entry_table: list[IntArray] = []
        entry_weight: list[IntArray] = []
        entry_slot: list[IntArray] = []
        slot_muscle: list[int] = []
        offset = 0
        for r, table in enumerate(tables):
            d, shape, width = len(table.axes), table.shape, len(table.muscles)
            axis[r, :d] = table.axes
            low[r, :d] = [g[0] for g in table.grids]
            step[r, :d] = [g[1] - g[0] for g in table.grids]
            cells[r, :d] = [len(g) - 2 for g in table.grids]
            strides[r, :d] = [int(np.prod(shape[a + 1 :])) for a in range(d)]
            corners = np.arange(2**d)  # the padding axes' bits are 0 on these
            rows = bits[corners, :d] @ strides[r, :d]
            static.append((offset + rows[:, None] * width + np.arange(width)).ravel())
            entry_table.append(np.full(corners.size * width, r))
            entry_weight.append(np.repeat(r * 2**depth + corners, width))
            entry_slot.append(np.tile(len(slot_muscle) + np.arange(width), corners.size))
            slot_muscle.extend(table.muscles.tolist())
            offset += 2 * int(np.prod(shape)) * width
        widths = [len(t.muscles) for t in tables]
        return cls(
            axis=axis,
            low=low,
            step=step,
            cells=cells,
            real=np.arange(depth) < np.array([len(t.axes) for t in tables])[:, None],
            strides=strides,
            nodes=np.array([int(np.prod(t.shape)) for t in tables], dtype=np.intp),
            width=np.array(widths, dtype=np.intp),
            static=np.concatenate(static),
            entry_table=np.concatenate(entry_table),
            entry_weight=np.concatenate(entry_weight),
            entry_slot=np.concatenate(entry_slot),
            slot_muscle=np.array(slot_muscle, dtype=np.intp),
            slot_table=np.repeat(np.arange(count), widths),
            values=np.concatenate([t.shares.ravel() for t in tables]).astype(np.float64),
            corner_factors=2 * np.arange(depth) + bits,
        )

    def shares(self, q: FloatArray, negative: npt.NDArray[np.bool_]) -> FloatArray:
        """(S,) each table's muscles' shares, interpolated at q.

        Args:
            q: (n,) coordinates, rad or m.
            negative: (R,) per table, its table of -tau_ref rather than +tau_ref.

        Returns:
            the shares slot by slot (table by table, each in its ``muscles``
            order), at least 0.

        """
        t = (np.asarray(q, dtype=np.float64)[self.axis] - self.low) / self.step
        cell = np.clip(np.floor(t), 0, self.cells).astype(np.intp)
        fraction = np.where(self.real, t - cell, 0.0)  # beyond the grid: extrapolated
        # corner weights (R, 2^depth): bit d of corner c picks f_d (1) or 1 - f_d (0)
        factors = np.stack([1.0 - fraction, fraction], axis=2).reshape(len(cell), -1)
        weights = factors[:, self.corner_factors].prod(axis=2)
        start = (negative * self.nodes + (cell * self.strides).sum(axis=1)) * self.width
        values = self.values[self.static + start[self.entry_table]]
        values *= weights.ravel()[self.entry_weight]
        shares = np.bincount(self.entry_slot, values, minlength=len(self.slot_muscle))
        return np.maximum(shares, 0.0)  # extrapolated beyond the grid, a share may dip below 0
