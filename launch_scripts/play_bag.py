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
from kinestream.core.graph import Topic, playback_graph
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
    parser.add_argument('--bag', required=True, help='bag directory to play')
    parser.add_argument('--topics', nargs='*', default=[], help='topics to play (default: all)')
    add_stream_arguments(parser, rate_help='1 as recorded, 0 as fast as the subscribers take it')
    args = parse_stream_arguments(parser, argv)
    # an empty list has no type on the command line: topics only when given
    topics = {'topics': args.topics} if args.topics else {}
    # the played topics only: nothing else on the domain gets into the bag
    wanted = {t if t.startswith('/') else f'/{t}' for t in args.topics}  # the root namespace
    played = [
        Topic(name=t.name, type=t.type)
        for t in bag_info(args.bag).topics
        if not wanted or t.name in wanted
    ]
    return run_stream_graph(
        args,
        graph=playback_graph(played),
        parameters={
            'bag': args.bag,
            **topics,
        },
    )


if __name__ == '__main__':
    sys.exit(main())
