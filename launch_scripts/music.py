"""MusIC on the command line: the ``--density`` option's type and the build's progress bar."""

from __future__ import annotations

from typing import TYPE_CHECKING

from kinestream.launch.progress import bar

if TYPE_CHECKING:
    import contextlib
    from collections.abc import Sequence

    from kinestream.launch.progress import Progress


def densities(text: str) -> tuple[int, int]:
    """(k1, k2) from ``'k1,k2'`` (or one number for both): an argparse ``type``.

    Raises:
        ValueError: not one or two integers of at least 2.

    """
    parts = [p for p in text.replace('x', ',').split(',') if p.strip()]
    values: Sequence[int] = [int(p) for p in parts]
    if len(values) == 1:
        values = [values[0], values[0]]
    if len(values) != 2 or min(values) < 2:  # noqa: PLR2004 - k1, k2; a grid has two ends
        msg = f'MusIC density {text!r}: give k1,k2, each at least 2'
        raise ValueError(msg)
    return values[0], values[1]


def progress_bar(*, mininterval: float = 0.1) -> contextlib.AbstractContextManager[Progress]:
    """A progress bar of a database build: the ``progress`` of ``build_database``.

    The bar (on stderr, redrawn at most every ``mininterval`` seconds) appears
    at the first nodes solved, never for a database read from the cache, and
    goes when the block ends (:func:`kinestream.launch.progress.progress_bar`).
    """
    return bar(desc='MusIC database', unit='node', mininterval=mininterval)
