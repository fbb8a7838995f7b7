#!/usr/bin/env python3
"""Play a recording back onto its topics, optionally recording what is played.

    play_bag.py --bag DIR [--rate R] [--topics T ...] [--loop] [--record DIR]

Exits 0 once the last message is played (and, with --record, recorded and the
bag closed); runs until Ctrl-C with --loop.
"""

from __future__ import annotations

import argparse
import sys

from kinestream.core.bag.reader import bag_info
from kinestream.launch.processes import (
    Wiring,
    add_stream_arguments,
    parse_stream_arguments,
    run_stream_graph,
)

STATUS_TOPIC = '/player/status'


def main(argv: list[str] | None = None) -> int:
    """Run the graph; the exit code of the first node that failed, else 0."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument('--bag', required=True, help='bag directory to play')
    parser.add_argument('--topics', nargs='*', default=[], help='topics to play (default: all)')
    add_stream_arguments(parser, rate_help='1 as recorded, 0 as fast as the subscribers take it')
    args = parse_stream_arguments(parser, argv)
    # an empty list has no type on the command line: topics only when given
    topics = {'topics': args.topics} if args.topics else {}
    recorded = args.topics or [t.name for t in bag_info(args.bag).topics]
    return run_stream_graph(
        args,
        module='player',
        parameters={
            'bag': args.bag,
            **topics,
        },
        status_topic=STATUS_TOPIC,
        # the played topics only: nothing else on the domain gets into the bag
        recorder={'topics': recorded},
        wiring={'player': Wiring(node='player', publishes=tuple(recorded))},
    )


if __name__ == '__main__':
    sys.exit(main())
