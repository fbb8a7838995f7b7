#!/usr/bin/env python3
"""Replay a capture (C3D, or .trc with --grf) as topics, and record it.

    replay_c3d.py --c3d FILE [--rate R] [--record DIR] [--summary]

With --record, exits 0 once the last frame is recorded and the bag is closed.
Without it, exits once the last frame is published (runs until Ctrl-C with --loop).
"""

from __future__ import annotations

import argparse
import sys

from kinestream.core.bag.summary import bag_summary
from kinestream.launch.processes import DISCOVERY_RANGES, NodeProcesses

STATUS_TOPIC = '/mocap/replay_status'


def parse(argv: list[str] | None) -> argparse.Namespace:
    """Command-line options."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument('--c3d', required=True, help='capture file: .c3d, or .trc (with --grf)')
    parser.add_argument('--grf', default='', help='ground reaction forces (.mot) for a .trc file')
    parser.add_argument(
        '--rate', type=float, default=1.0, help='1 real time, 0 as fast as recorded'
    )
    parser.add_argument('--record', default='', help='bag directory to create')
    parser.add_argument('--loop', action='store_true', help='replay again and again (no --record)')
    parser.add_argument('--first-frame', type=int, default=0)
    parser.add_argument('--last-frame', type=int, default=-1)
    parser.add_argument(
        '--max-bag-size', type=int, default=0, help='bytes per MCAP file (0: one file)'
    )
    parser.add_argument('--summary', action='store_true', help='print what was recorded')
    parser.add_argument(
        '--discovery-range',
        choices=DISCOVERY_RANGES,
        default=None,
        help='ROS_AUTOMATIC_DISCOVERY_RANGE (default: the environment, else LOCALHOST)',
    )
    args = parser.parse_args(argv)
    if args.loop and args.record:
        parser.error('--loop and --record: a looping replay never finishes its recording')
    return args


def main(argv: list[str] | None = None) -> int:
    """Run the graph; the exit code of the first node that failed, else 0."""
    args = parse(argv)
    replay = {
        'file': args.c3d,
        'grf': args.grf,
        'rate': args.rate,
        'loop': args.loop,
        'first_frame': args.first_frame,
        'last_frame': args.last_frame,
        'wait_for_subscribers': 1 if args.record else 0,
        'exit_on_finish': not args.record and not args.loop,
    }
    with NodeProcesses(discovery_range=args.discovery_range) as graph:
        try:
            if args.record:
                graph.start(
                    'recorder',
                    'recorder',
                    {
                        'output': args.record,
                        'finish_on_status': STATUS_TOPIC,
                        'max_bag_size': args.max_bag_size,
                    },
                )
            graph.start('replay', 'replay', replay)
            code = graph.finish(main='recorder' if args.record else 'replay')
        except KeyboardInterrupt:
            return 130
    if code == 0 and args.record and args.summary:
        print(bag_summary(args.record))
    return code


if __name__ == '__main__':
    sys.exit(main())
