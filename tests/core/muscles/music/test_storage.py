"""A MusIC database's file: what is written is read back, and nothing else is taken for one."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pytest

from kinestream.core.errors import ModelError
from kinestream.core.muscles.music.storage import DATABASE_FORMAT, JointTable, MusicDatabase

if TYPE_CHECKING:
    from pathlib import Path

TABLE = JointTable(
    coordinate=4,
    axes=np.array([4, 2]),
    grids=(np.array([0.0, 1.0]), np.array([-1.0, 0.0, 1.0])),
    muscles=np.array([3, 7]),
    shares=np.arange(2 * 6 * 2, dtype=np.float32).reshape(2, 6, 2),
    overflowed=1,
    failed=2,
)
DATABASE = MusicDatabase(
    tables=(TABLE,), density=(2, 3), reference_torque=100.0, key='abc', seconds=1.5
)


def test_storage_reads_back_what_it_wrote(tmp_path: Path) -> None:
    path = tmp_path / 'cache' / 'music-abc.npz'
    DATABASE.save(path)
    assert [p.name for p in path.parent.iterdir()] == [path.name]  # no partial file left
    read = MusicDatabase.load(path)
    assert read.from_cache
    assert not DATABASE.from_cache
    assert (read.density, read.reference_torque, read.key, read.seconds) == (
        (2, 3),
        100.0,
        'abc',
        1.5,
    )
    assert read.nodes == DATABASE.nodes == 6
    (table,) = read.tables
    assert (table.coordinate, table.overflowed, table.failed, table.shape) == (4, 1, 2, (2, 3))
    np.testing.assert_array_equal(table.axes, TABLE.axes)
    np.testing.assert_array_equal(table.muscles, TABLE.muscles)
    np.testing.assert_array_equal(table.shares, TABLE.shares)
    for mine, theirs in zip(table.grids, TABLE.grids, strict=True):
        np.testing.assert_array_equal(mine, theirs)


def test_storage_refuses_another_format(tmp_path: Path) -> None:
    path = tmp_path / 'old.npz'
    np.savez(path, meta=np.array([DATABASE_FORMAT - 1, 2, 3, 100.0, 0.0]), key=np.array('k'))
    with pytest.raises(ModelError, match=f'format {DATABASE_FORMAT - 1}, not {DATABASE_FORMAT}'):
        MusicDatabase.load(path)
