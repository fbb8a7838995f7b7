"""Progress bars on the command line, for core's progress callbacks (``progress(done, total)``).

core/ reports progress through a callback and never draws; the launch
scripts and the CLI draw it with tqdm, on stderr.
"""

from __future__ import annotations

import contextlib
from typing import TYPE_CHECKING

from tqdm import tqdm

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator

    Progress = Callable[[int, int], None]


@contextlib.contextmanager
def bar(*, desc: str, unit: str, mininterval: float = 0.1) -> Iterator[Progress]:
    """A progress bar fed by ``progress(done, total)`` calls; gone when the block ends.

    The bar (redrawn at most every ``mininterval`` seconds) appears at the
    first call, so that work that needs none (read from a cache) shows none.
    """
    bars: list[tqdm[None]] = []

    def progress(done: int, total: int) -> None:
        if not bars:
            bars.append(
                tqdm(total=total, unit=unit, desc=desc, leave=False, mininterval=mininterval)
            )
        bars[0].update(done - bars[0].n)

    try:
        yield progress
    finally:
        for drawn in bars:
            drawn.close()
