#!/usr/bin/env python3
"""Replay a capture (C3D, or .trc with --grf) as topics, and record it.

    replay_c3d.py --c3d FILE [--rate R] [--record DIR] [--summary]

With --record, exits 0 once the last frame is recorded and the bag is closed.
Without it, exits once the last frame is published (runs until Ctrl-C with --loop).
"""

from __future__ import annotations

import argparse
import sys

from kinestream.core.graph import capture_graph
from kinestream.launch.processes import (
    add_stream_arguments,
    parse_stream_arguments,
    run_stream_graph,
)


def main(argv: list[str] | None = None) -> int:
    """Run the graph; the exit code of the first node that failed, else 0."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument('--c3d', required=True, help='capture file: .c3d, or .trc (with --grf)')
    parser.add_argument('--grf', default='', help='ground reaction forces (.mot) for a .trc file')
    parser.add_argument(
        '--loads', default='', help='ExternalLoads (.xml) choosing the .mot columns of each force'
    )
    parser.add_argument('--first-frame', type=int, default=0)
    parser.add_argument('--last-frame', type=int, default=-1)
    add_stream_arguments(parser, rate_help='1 real time, 0 as fast as the subscribers take it')
    args = parse_stream_arguments(parser, argv)
    return run_stream_graph(
        args,
        # the replay's own topics only: nothing else on the domain gets into the bag
        graph=capture_graph(),
        parameters={
            'file': args.c3d,
            'grf': args.grf,
            'loads': args.loads,
            'first_frame': args.first_frame,
            'last_frame': args.last_frame,
        },
    )


if __name__ == '__main__':
    sys.exit(main())
