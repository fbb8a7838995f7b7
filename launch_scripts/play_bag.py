#!/usr/bin/env python3
"""Play a recording back onto its topics, optionally recording what is played.

    play_bag.py --bag DIR [--rate R] [--topics T ...] [--loop] [--record DIR]

Exits 0 once the last message is played (and, with --record, recorded and the
bag closed); runs until Ctrl-C with --loop.
"""

from __future__ import annotations

import argparse
import sys

from kinestream.core.bag.summary import bag_summary
from kinestream.launch.processes import DISCOVERY_RANGES, NodeProcesses

STATUS_TOPIC = '/player/status'


def parse(argv: list[str] | None) -> argparse.Namespace:
    """Command-line options."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument('--bag', required=True, help='bag directory to play')
    parser.add_argument('--rate', type=float, default=1.0, help='1 as recorded, 0 as fast as taken')
    parser.add_argument('--topics', nargs='*', default=[], help='topics to play (default: all)')
    parser.add_argument('--loop', action='store_true', help='play again and again (no --record)')
    parser.add_argument('--record', default='', help='record what is played into this new bag')
    parser.add_argument('--summary', action='store_true', help='print what was recorded')
    parser.add_argument(
        '--discovery-range',
        choices=DISCOVERY_RANGES,
        default=None,
        help='ROS_AUTOMATIC_DISCOVERY_RANGE (default: the environment, else LOCALHOST)',
    )
    args = parser.parse_args(argv)
    if args.loop and args.record:
        parser.error('--loop and --record: a looping player never finishes its recording')
    return args


def main(argv: list[str] | None = None) -> int:
    """Run the graph; the exit code of the first node that failed, else 0."""
    args = parse(argv)
    player = {
        'bag': args.bag,
        'rate': args.rate,
        'topics': args.topics,
        'loop': args.loop,
        'wait_for_subscribers': 1 if args.record else 0,
        'exit_on_finish': not args.record and not args.loop,
    }
    if args.topics:
        player['wait_topics'] = args.topics
    else:
        del player['topics']  # an empty list has no type on the command line
    with NodeProcesses(discovery_range=args.discovery_range) as graph:
        try:
            if args.record:
                recorder = {
                    'output': args.record,
                    'finish_on_status': STATUS_TOPIC,
                    'exclude': ['/rosout', '/parameter_events', STATUS_TOPIC],
                }
                if args.topics:
                    recorder['topics'] = args.topics
                graph.start('recorder', 'recorder', recorder)
            graph.start('player', 'player', player)
            code = graph.finish(main='recorder' if args.record else 'player')
        except KeyboardInterrupt:
            return 130
    if code == 0 and args.record and args.summary:
        print(bag_summary(args.record))
    return code


if __name__ == '__main__':
    sys.exit(main())
