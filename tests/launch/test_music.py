"""MusIC on the command line: the density option and the build's progress bar."""

from __future__ import annotations

import pytest

from kinestream.launch.music import densities, progress_bar


def test_music_densities_parse() -> None:
    assert densities('4,6') == (4, 6)
    assert densities('8') == (8, 8)
    assert densities('3x5') == (3, 5)
    for bad in ('1,2,3', '1,4', '0'):
        with pytest.raises(ValueError, match='give k1,k2'):
            densities(bad)


def test_music_progress_bar_counts_the_nodes_solved(capsys: pytest.CaptureFixture[str]) -> None:
    with progress_bar(mininterval=0.0) as progress:
        progress(64, 150)
        progress(128, 150)
        progress(150, 150)
    shown = capsys.readouterr().err
    assert 'MusIC database' in shown
    assert ' 64/150' in shown
    assert '128/150' in shown


def test_music_progress_bar_shows_nothing_without_nodes(
    capsys: pytest.CaptureFixture[str],
) -> None:
    with progress_bar():
        pass  # a database read from the cache: no node solved
    assert capsys.readouterr().err == ''
