#!/usr/bin/env python3
"""Reports of a recording: PNG figures of every stream it holds and one HTML page.

    report.py BAG --out DIR [--model OSIM | --model MAT | --model custom --height H ...]
              [--c3d C3D] [--custom-results DIR]

Writes into the new directory DIR: markers.png (marker gaps), kinematics.png
(joint angles and torques), muscles.png (forces by muscle group, with the
capture's EMG beside the predicted activations when --c3d is given),
ride.png (seat acceleration against the envelope, violations shaded),
latency.png (solve and processing times), whichever the recording has, and
report.html, which embeds and links them with the stream rates, gaps and the
latency and dropped-frame statistics.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from kinestream.core.bag.reader import bag_info
from kinestream.core.errors import KinestreamError
from kinestream.core.graph import MUSCLES
from kinestream.core.reports.session import Section, write_session_report
from kinestream.launch.muscle_report import (
    add_model_arguments,
    model_paths,
    print_comparisons,
    report,
)
from kinestream.launch.progress import bar


def main(argv: list[str] | None = None) -> int:
    """Write the report; 1 with the reason on a bad input."""
    parser = argparse.ArgumentParser(
        prog='kinestream report', description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument('bag', type=Path, help='the recording (a bag directory)')
    parser.add_argument('--out', required=True, type=Path, help='the directory to create')
    add_model_arguments(parser)
    args = parser.parse_args(argv)
    if args.out.exists():
        parser.error(f'--out {args.out}: exists already (a report is never overwritten)')
    comparisons = []

    def muscles(out: Path) -> list[Section]:
        if MUSCLES.name not in bag_info(args.bag).message_counts:
            return []
        figure = out / 'muscles.png'
        comparisons.extend(
            report(
                args.bag,
                figure,
                paths=model_paths(args),
                c3d=args.c3d,
                custom_results=args.custom_results,
            )
        )
        text = tuple(
            f'EMG {c.match.label}: r = {c.correlation:.2f} with the predicted activation'
            for c in comparisons
        )
        return [Section('Muscle forces by group, EMG against activations', figure, text)]

    try:
        with bar(desc='report', unit='section') as progress:
            page, figures = write_session_report(
                args.bag, args.out, extra=muscles, progress=progress
            )
    except (KinestreamError, OSError) as err:
        print(f'report: {err}', file=sys.stderr)
        return 1
    print(f'report: {page}')
    for figure in figures:
        print(f'  {figure}')
    print_comparisons(comparisons)
    return 0


if __name__ == '__main__':
    sys.exit(main())
