"""OpenSim marker files (.trc) whose rows lost or gained a column, against the original."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pytest

from kinestream.core.capture.opensim_files import read_table, read_trc
from kinestream.core.errors import CaptureError

if TYPE_CHECKING:
    from collections.abc import Callable
    from pathlib import Path

TRC = 'opensim/gait2392_id/subject01_walk1.trc'
FIRST_ROW = 7  # line 6 of the file is blank
MARKERS = 41
WIDTH = 2 + 3 * MARKERS


def copy_rows(source: Path, target: Path, edit: Callable[[list[str]], list[str]]) -> Path:
    """``source`` with ``edit`` applied to the tab-separated cells of every data row."""
    lines = source.read_text().splitlines()
    rows = [
        '\t'.join(edit(line.split('\t'))) if k >= FIRST_ROW - 1 and line.strip() else line
        for k, line in enumerate(lines)
    ]
    target.write_text('\n'.join(rows) + '\n')
    return target


def test_read_trc_still_reads_the_original(data: Path) -> None:
    times, rate, markers = read_trc(data / TRC)
    assert rate == 60.0
    assert markers.positions.shape == (151, MARKERS, 3)
    assert markers.valid.all()
    assert times[:2].tolist() == [0.0, 0.017]
    # R.ASIS of frame 1, mm in the file
    np.testing.assert_allclose(markers.positions[0, 0], [0.61724762, 1.05527502, 0.17078198])
    assert markers.labels[-1] == 'Top.Head'


@pytest.mark.parametrize('trailing_tab', [True, False], ids=['trailing tab', 'no trailing tab'])
def test_read_trc_refuses_rows_short_of_a_column(
    data: Path, tmp_path: Path, *, trailing_tab: bool
) -> None:
    """Every row without one cell (R.ASIS's y): refused at the first row, never read shifted.

    The file's rows end with a tab: without the cell, a row still has 2 + 3 M cells, the
    last marker's z empty; without the tab, one cell too few.
    """

    def drop_column(cells: list[str]) -> list[str]:
        kept = cells[:3] + cells[4:]
        return kept if trailing_tab else kept[:-1]

    broken = copy_rows(data / TRC, tmp_path / 'walk.trc', drop_column)
    with pytest.raises(CaptureError) as caught:
        read_trc(broken)
    message = str(caught.value)
    assert message.startswith(f'{broken}:{FIRST_ROW}: ')
    assert f'expected {WIDTH}' in message
    assert 'a column missing' in message
    if trailing_tab:
        assert 'marker Top.Head has 2 of its x, y, z' in message
    else:
        assert f'{WIDTH - 1} cells' in message


def test_read_trc_refuses_rows_with_a_column_too_many(data: Path, tmp_path: Path) -> None:
    broken = copy_rows(data / TRC, tmp_path / 'walk.trc', lambda c: [*c[:3], '1.0', *c[3:]])
    with pytest.raises(
        CaptureError,
        match=rf':{FIRST_ROW}: {WIDTH + 1} cells, a column too many \(expected {WIDTH} cells',
    ):
        read_trc(broken)


def test_read_trc_occluded_markers_with_their_tabs_are_nan(data: Path, tmp_path: Path) -> None:
    """Empty cells, tabs present: the marker is occluded there, the others read as they are;
    so too the last marker's empty cells at the end of a row."""

    def occlude(cells: list[str]) -> list[str]:
        if cells[0] in {'1', '2'}:  # frames 1 and 2: V.Sacral (marker 3) and the last marker
            cells[8:11] = ['', '', '']
            cells[WIDTH - 3 : WIDTH] = ['', '', '']
        return cells

    _, _, original = read_trc(data / TRC)
    _, _, markers = read_trc(copy_rows(data / TRC, tmp_path / 'walk.trc', occlude))
    occluded = np.zeros((151, MARKERS), dtype=bool)
    occluded[:2, [2, MARKERS - 1]] = True
    np.testing.assert_array_equal(~markers.valid, occluded)
    assert np.isnan(markers.positions[occluded]).all()
    np.testing.assert_array_equal(markers.positions[~occluded], original.positions[~occluded])


def test_read_trc_refuses_names_that_are_not_num_markers(data: Path, tmp_path: Path) -> None:
    lines = (data / TRC).read_text().splitlines()
    names = lines[3].split('\t')
    lines[3] = '\t'.join(names[:2] + names[5:])  # R.ASIS's name and its two blank cells gone
    broken = tmp_path / 'walk.trc'
    broken.write_text('\n'.join(lines) + '\n')
    with pytest.raises(CaptureError, match=f'{broken}:4: 40 marker names, but NumMarkers'):
        read_trc(broken)


def test_read_table_names_a_cell_that_is_not_a_number(tmp_path: Path) -> None:
    # numpy's reader would take '#' for a comment and read the row as [1, 3]
    path = tmp_path / 'bad.mot'
    path.write_text('name\nendheader\ntime\ta\tb\n0\t1\t2\n1\t3\t4#x\n', encoding='utf-8')
    with pytest.raises(CaptureError, match=r'bad\.mot:5: .*4#x'):
        read_table(path)


def test_read_table_reads_empty_cells_as_nan(tmp_path: Path) -> None:
    path = tmp_path / 'gaps.mot'
    path.write_text('name\nendheader\ntime\ta\tb\n0\t1\t2\n1\t\t4\n', encoding='utf-8')
    np.testing.assert_array_equal(read_table(path).data, [[0, 1, 2], [1, np.nan, 4]])
