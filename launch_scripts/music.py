"""MusIC on the command line: the ``--density`` option's type and the build's progress bar."""

from __future__ import annotations

import contextlib
from typing import TYPE_CHECKING

from tqdm import tqdm

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator, Sequence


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


@contextlib.contextmanager
def progress_bar(*, mininterval: float = 0.1) -> Iterator[Callable[[int, int], None]]:
    """A progress bar of a database build: the ``progress`` of ``build_database``.

    The bar (on stderr, redrawn at most every ``mininterval`` seconds) appears
    at the first nodes solved, never for a database read from the cache, and
    goes when the block ends.
    """
    bars: list[tqdm[None]] = []

    def progress(solved: int, total: int) -> None:
        if not bars:
            bars.append(
                tqdm(
                    total=total,
                    unit='node',
                    desc='MusIC database',
                    leave=False,
                    mininterval=mininterval,
                )
            )
        bars[0].update(solved - bars[0].n)

    try:
        yield progress
    finally:
        for bar in bars:
            bar.close()
