"""A MusIC database: its per-coordinate tables, and their .npz file."""

from __future__ import annotations

import os
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kinestream.core.errors import ModelError

if TYPE_CHECKING:
    import numpy.typing as npt

    FloatArray = npt.NDArray[np.float64]
    IntArray = npt.NDArray[np.intp]

#: Changes whenever the database's content or layout changes: part of the cache key.
DATABASE_FORMAT = 3


@dataclass(frozen=True, slots=True)
class JointTable:
    """One coordinate's database.

    Attributes:
        coordinate: index of the coordinate j in the model's coordinates.
        axes: (D,) coordinates of the grid's axes, j first.
        grids: per axis its values, rad or m (k1 for j, k2 for the others).
        muscles: (W,) the muscles crossing j.
        shares: (2, N, W) activation shares at +tau_ref then -tau_ref, nodes in
            C order over ``grids`` (N = prod of their lengths).
        overflowed: node problems (a node at one sign) whose muscles could not
            produce tau_ref: shares of the least overflow.
        failed: node problems without a solution: shares 0.

    """

    coordinate: int
    axes: IntArray
    grids: tuple[FloatArray, ...]
    muscles: IntArray
    shares: npt.NDArray[np.float32]
    overflowed: int = 0
    failed: int = 0

    @property
    def shape(self) -> tuple[int, ...]:
        """The grid's shape, one length per axis."""
        return tuple(len(g) for g in self.grids)


@dataclass(frozen=True, slots=True)
class MusicDatabase:
    """The per-coordinate tables of a model, with what they were built for."""

    tables: tuple[JointTable, ...]
    density: tuple[int, int]
    reference_torque: float
    key: str
    seconds: float = 0.0  # the build's time, s
    from_cache: bool = False  # read from the cache rather than built

    @property
    def nodes(self) -> int:
        """Grid nodes over all tables (each solved at both signs)."""
        return sum(int(np.prod(t.shape)) for t in self.tables)

    def save(self, path: Path) -> None:
        """Write to ``path`` (.npz), atomically: a partial file never takes its name."""
        arrays: dict[str, npt.NDArray[np.generic]] = {
            'meta': np.array(
                [DATABASE_FORMAT, *self.density, self.reference_torque, self.seconds],
                dtype=np.float64,
            ),
            'key': np.array(self.key),
        }
        for r, table in enumerate(self.tables):
            arrays[f'{r}_coordinate'] = np.array([table.coordinate, table.overflowed, table.failed])
            arrays[f'{r}_axes'] = table.axes
            arrays[f'{r}_muscles'] = table.muscles
            arrays[f'{r}_shares'] = table.shares
            for d, grid in enumerate(table.grids):
                arrays[f'{r}_grid_{d}'] = grid
        path.parent.mkdir(parents=True, exist_ok=True)
        handle, name = tempfile.mkstemp(dir=path.parent, prefix=f'.{path.name}.', suffix='.partial')
        partial = Path(name)
        try:
            with os.fdopen(handle, 'wb') as stream:
                np.savez(stream, allow_pickle=False, **arrays)
                stream.flush()
                os.fsync(stream.fileno())
            partial.replace(path)
        finally:
            partial.unlink(missing_ok=True)

    @classmethod
    def load(cls, path: Path) -> MusicDatabase:
        """Read a database written by :meth:`save`.

        Raises:
            ModelError: an unreadable file, or one of another format.

        """
        try:
            with np.load(path, allow_pickle=False) as stored:
                meta = stored['meta']
                if int(meta[0]) != DATABASE_FORMAT:
                    msg = f'{path}: MusIC database format {int(meta[0])}, not {DATABASE_FORMAT}'
                    raise ModelError(msg)
                tables = []
                r = 0
                while f'{r}_axes' in stored:
                    axes = stored[f'{r}_axes']
                    coordinate, overflowed, failed = stored[f'{r}_coordinate']
                    tables.append(
                        JointTable(
                            coordinate=int(coordinate),
                            axes=axes,
                            grids=tuple(stored[f'{r}_grid_{d}'] for d in range(len(axes))),
                            muscles=stored[f'{r}_muscles'],
                            shares=stored[f'{r}_shares'],
                            overflowed=int(overflowed),
                            failed=int(failed),
                        )
                    )
                    r += 1
                return cls(
                    tables=tuple(tables),
                    density=(int(meta[1]), int(meta[2])),
                    reference_torque=float(meta[3]),
                    key=str(stored['key']),
                    seconds=float(meta[4]),
                    from_cache=True,
                )
        except (OSError, KeyError, ValueError, zipfile.BadZipFile) as err:
            msg = f'{path}: not a readable MusIC database ({err})'
            raise ModelError(msg) from err
