"""``kinestream-bag-reindex BAG_DIR``: recover a recording whose recorder died.

Its truncated MCAP files repaired and metadata.yaml rebuilt
(:func:`kinestream.core.bag.recover.recover`); a file that is not MCAP is refused.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from kinestream.core.bag.metadata import METADATA
from kinestream.core.bag.recover import recover
from kinestream.core.errors import BagError

if TYPE_CHECKING:
    from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``kinestream-bag-reindex BAG_DIR``."""
    parser = argparse.ArgumentParser(description='recover a recording whose recorder died')
    parser.add_argument('bag', type=Path, help='bag directory')
    args = parser.parse_args(argv)
    try:
        result = recover(args.bag)
    except BagError as err:
        print(f'error: {err}', file=sys.stderr)
        return 1
    for name, count in result.messages.items():
        state = 'repaired' if name in result.repaired else 'complete'
        print(f'{name}: {count} messages ({state})')
    print(f'wrote {result.bag / METADATA}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
