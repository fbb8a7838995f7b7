#!/usr/bin/env python3
"""PNG report of a recording's muscle forces by muscle group, with EMG where the capture has it.

    muscle_report.py --bag DIR --out PNG [--model OSIM | --model MAT | --model custom --height H
                     [--tables DIR] [--calibration JSON]] [--c3d C3D] [--custom-results DIR]

Groups are the joints each muscle crosses, per side (from --model; without one,
one panel per side). With --c3d, each EMG channel that names a muscle of the
model (``Voltage.GM_Droit``: gluteus maximus, right) gets its envelope
(band-pass 20-450 Hz, rectified, low-pass 6 Hz, normalised to its peak) beside
the predicted activation of those muscles, and their correlation is printed.
With --custom-results (CusToM's results folder of the same trial and model,
e.g. SideStep_Processed/ChgtDirection04), CusToM's own forces are drawn
beside ours, dashed.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kinestream.core.capture.c3d import read_c3d
from kinestream.core.errors import KinestreamError
from kinestream.core.gait.custom_tool import read_custom_muscle_results
from kinestream.core.model.loading import CUSTOM, ModelSettings, load_paths
from kinestream.core.muscles.emg import emg_envelopes, match_channels
from kinestream.core.reports.muscle_forces import (
    SIDE_NAMES,
    muscle_groups,
    read_muscle_forces,
    side_of,
    write_report,
)

if TYPE_CHECKING:
    from kinestream.core.muscles.paths import MusclePaths
    from kinestream.core.reports.muscle_forces import EmgComparison

DATA = Path(__file__).resolve().parents[1].parent / 'shared' / 'data'


def report(
    bag: Path,
    out: Path,
    *,
    paths: MusclePaths | None = None,
    c3d: Path | None = None,
    custom_results: Path | None = None,
) -> list[EmgComparison]:
    """Write the report of ``bag`` to ``out``; the EMG comparisons (none without ``c3d``).

    ``custom_results``: a CusToM results folder of the same trial and model
    (its MuscleForcesComputationResults.mat): its forces drawn beside.

    Raises:
        KinestreamError: an unreadable bag or capture, or a model whose muscles
            are not the recording's.

    """
    recording = read_muscle_forces(bag)
    if paths is not None:
        if paths.names != recording.names:
            msg = f"{bag}: the recording's muscles are not those of the model given"
            raise KinestreamError(msg)
        groups = muscle_groups(paths)
    else:
        groups = {}
        for m, name in enumerate(recording.names):
            groups.setdefault(SIDE_NAMES[side_of(name)] or 'all', []).append(m)
    emg = None
    if c3d is not None:
        capture = read_c3d(c3d)
        matches = match_channels(capture.analogs.labels, recording.names) if capture.analogs else []
        if capture.analogs is not None and matches:
            times, envelopes, kept = emg_envelopes(capture.analogs, matches)
            emg = (times, envelopes, kept)
    reference = None
    if custom_results is not None:
        rate = 1.0 / float(np.median(np.diff(recording.times)))
        results = read_custom_muscle_results(custom_results, recording.names, rate=rate)
        reference = ("CusToM's", results.times, results.forces)
    return write_report(
        recording,
        out,
        groups=groups,
        emg=emg,
        reference=reference,
        title=f'{bag.name}: muscle forces ({recording.method})',
    )


def add_model_arguments(parser: argparse.ArgumentParser) -> None:
    """The options that name the model (for the muscle groups) and the capture (for its EMG)."""
    parser.add_argument(
        '--model', default='', help='.osim, CusToM BiomechanicalModel.mat, or custom (the groups)'
    )
    parser.add_argument('--height', type=float, default=0.0, help='custom: subject height, m')
    parser.add_argument('--tables', default=str(DATA / 'custom'), help='CusToM tables folder')
    parser.add_argument('--calibration', default='', help='custom: calibration file')
    parser.add_argument('--c3d', type=Path, default=None, help='the capture, for its EMG')
    parser.add_argument(
        '--custom-results',
        type=Path,
        default=None,
        help="CusToM's results folder of the trial: its muscle forces drawn beside",
    )


def model_paths(args: argparse.Namespace) -> MusclePaths | None:
    """The muscles of ``--model`` (None without one); the model's mass plays no part."""
    if not args.model:
        return None
    return load_paths(
        ModelSettings(
            args.model,
            tables=args.tables if args.model == CUSTOM else None,
            height=args.height,
            mass=1.0,
            calibration=args.calibration or None,
        )
    )


def print_comparisons(comparisons: list[EmgComparison]) -> None:
    """One line per EMG channel: its correlation with the predicted activation."""
    for comparison in comparisons:
        muscles = len(comparison.match.muscles)
        print(
            f'EMG {comparison.match.label}: r = {comparison.correlation:.2f} '
            f'with the predicted activation of {muscles} muscle(s)'
        )


def main(argv: list[str] | None = None) -> int:
    """Write the report; 1 with the reason on a bad input."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument('--bag', required=True, type=Path, help='a recording with /muscles/forces')
    parser.add_argument('--out', required=True, type=Path, help='the PNG to write (must not exist)')
    add_model_arguments(parser)
    args = parser.parse_args(argv)
    try:
        comparisons = report(
            args.bag,
            args.out,
            paths=model_paths(args),
            c3d=args.c3d,
            custom_results=args.custom_results,
        )
    except (KinestreamError, OSError) as err:
        print(f'muscle_report: {err}', file=sys.stderr)
        return 1
    print(f'report: {args.out}')
    print_comparisons(comparisons)
    return 0


if __name__ == '__main__':
    sys.exit(main())
