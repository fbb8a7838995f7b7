#!/usr/bin/env python3
r"""Gait pipeline: replay -> inverse dynamics -> record, streaming, on OpenSim data.

    gait_pipeline.py --model OSIM --trc TRC --grf MOT --loads XML --record DIR
    gait_pipeline.py --model OSIM --coordinates MOT --grf MOT --loads XML --record DIR
    gait_pipeline.py --c3d C3D --model custom --height H --mass M --plates 1=LFoot,2=RFoot \
                     --record DIR
    gait_pipeline.py --c3d C3D --model BiomechanicalModel.mat --plates 1=LFoot,2=RFoot \
                     --record DIR
                     [--rate R] [--cutoff HZ] [--window N] [--compare STO] [--summary]
                     [--muscles polynomial|minmax|music [--p P] [--density K1,K2]
                      [--actuators XML] [--report PNG]]

With --trc: markers and ground reactions replayed, inverse kinematics node
(causal derivatives, a lag of (window - 1) / 2 frames; --ik-setup XML gives it
an OpenSim IK setup's marker weights and coordinate tasks), inverse dynamics node.
With --coordinates (ID from OpenSim IK results): the coordinates are smoothed
and differentiated as OpenSim's tool does and replayed with the ground
reactions on their timeline. Either way /dynamics/joint_torques is recorded.
With --c3d and --model custom: CusToM's legs for --height and --mass, calibrated
first on the capture (markers and segment length factors; RMS residual printed
before and after, the calibration saved beside the bag), then markers and
plates replayed, IK and ID nodes; --plates assigns plates to bodies (1=LFoot,2=RFoot).
With --c3d and --model BiomechanicalModel.mat: CusToM's own model, calibrated
by CusToM already (:mod:`kinestream.core.model.custom_mat`), the same way.
With --compare, prints the largest difference of the recorded torques to an
OpenSim inverse-dynamics output (.sto), per coordinate, on the frames they share.
With --loop instead of --record, the replay starts again after its last frame,
and the graph runs until Ctrl-C for the live views (--foxglove, --dashboard):
each pass is solved as the first (the nodes start a new pass when the stamps go
back), and nothing is recorded (--compare, --custom-results and --report need
--record).
With --muscles, a muscle-force node recruits the muscles of every frame
(static optimisation; OpenSim muscle physiology for .osim models, CusToM's plain
maximal forces for its models) and /muscles/forces is recorded too. With
--muscles music, MusIC at --density K1,K2 stands in for the polynomial
criterion of --p: its database is built first (on every core, with a
progress bar) unless the cache (KINESTREAM_CACHE, else ~/.cache/kinestream)
holds it. --report writes the muscle forces by group, and the capture's EMG
envelopes beside the predicted activations, to a PNG (muscle_report.py).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kinestream.core import graph
from kinestream.core.capture.c3d import read_c3d
from kinestream.core.errors import KinestreamError
from kinestream.core.gait.plates import parse_assignment
from kinestream.core.model.calibration import calibrate_custom_legs
from kinestream.core.model.custom import custom_leg_model
from kinestream.core.model.custom_mat import is_custom_model, read_custom_model
from kinestream.core.model.loading import (
    CUSTOM,
    ModelSettings,
    load_model,
    load_paths,
    muscle_physiology,
    save_calibration,
)
from kinestream.core.muscles.emg import emg_channels
from kinestream.core.muscles.music.build import DEFAULT_DENSITY, build_database
from kinestream.core.muscles.recruitment.criteria import PolynomialCriterion
from kinestream.core.muscles.so_tool import load_static_optimization
from kinestream.core.reports.comparison import compare_to_custom_results, compare_torques
from kinestream.launch.muscle_report import report
from kinestream.launch.music import densities, progress_bar
from kinestream.launch.processes import (
    add_stream_arguments,
    parse_stream_arguments,
    run_stream_graph,
)

if TYPE_CHECKING:
    from collections.abc import Iterator

DATA = Path(os.environ.get('KINESTREAM_DATA', Path(__file__).parents[1].parent / 'shared' / 'data'))
TORQUES = graph.TORQUES.name
MUSCLES = graph.MUSCLES.name
WITHIN = 0.05  # of CusToM's peak force, RMS: the measure
MUSCLE_METHODS = ('polynomial', 'minmax', 'music')


def print_comparison(bag: str, reference: str) -> None:
    """Print the largest torque difference per coordinate to ``reference``, and of all."""
    comparison = compare_torques(bag, reference)
    if comparison is None:
        print(f'{reference}: no frame in common with the recording')
        return
    frames = comparison.frames - comparison.unknown
    print(f'largest difference to {reference} over {frames} frames:')
    for name, error in comparison.errors.items():
        print(f'  {name:<20} {error:10.4f}')
    if comparison.unknown:
        print(f'{comparison.unknown} frames with NaN torques (invalid kinematics) left out')
    print(f'largest torque difference: {comparison.worst:.4f} N m (N)')


def print_custom_comparison(args: argparse.Namespace, model: dict[str, object]) -> None:
    """The recorded leg torques and muscle forces against CusToM's own results of the trial."""
    comparison, with_muscles = compare_to_custom_results(
        args.record, args.custom_results, model=load_model(model_settings(args, model))
    )
    frames, solved = comparison.frames
    print(f"against CusToM's results in {args.custom_results} ({frames} frames):")
    print(
        '  leg joint torques, RMS difference / CusToM peak: '
        + ', '.join(
            f'{name} {value:.0%}'
            for name, value in zip(comparison.joints, comparison.torques, strict=True)
        )
    )
    if with_muscles:
        within = int((comparison.forces <= WITHIN).sum())
        print(
            f'  muscle forces on the {solved} frames CusToM solved: {within} of '
            f'{len(comparison.muscles)} within 5% of their peak (RMS), median '
            f'{float(np.nanmedian(comparison.forces)):.1%}'
        )


def calibration_path(args: argparse.Namespace) -> Path:
    """Where the calibration of a recorded --c3d run is saved: beside the bag."""
    return Path(f'{args.record.rstrip("/")}.calibration.json')


@contextlib.contextmanager
def node_model(args: argparse.Namespace) -> Iterator[dict[str, object]]:
    """The model parameters of the nodes, CusToM's legs calibrated on the capture first.

    The calibration is saved beside the bag; a loop's, which records nothing, in a
    temporary folder for as long as the graph runs.
    """
    model: dict[str, object] = {'model': args.model}
    if not (args.c3d and args.model == CUSTOM):
        yield model
        return
    model |= {'custom_tables': args.tables, 'height': args.height, 'mass': args.mass}
    with contextlib.ExitStack() as stack:
        path = (
            calibration_path(args)
            if args.record
            else Path(stack.enter_context(tempfile.TemporaryDirectory())) / 'calibration.json'
        )
        calibrate(args, path)
        yield model | {'calibration': str(path)}


def calibrate(args: argparse.Namespace, path: Path) -> None:
    """Calibrate CusToM's legs on the C3D capture into the calibration file ``path``."""
    calibration = calibrate_custom_legs(
        args.tables,
        read_c3d(args.c3d).markers,
        height=args.height,
        mass=args.mass,
        step=args.calibration_step,
    )
    result = calibration.scaled
    print(
        f'calibration on {calibration.frames} frames: RMS marker residual '
        f'{result.rms_nominal * 1e3:.1f} mm '
        f'nominal, {result.markers.rms_after * 1e3:.1f} mm calibrated; segment factors '
        + ', '.join(f'{k} {v:.3f}' for k, v in result.scales.items())
    )
    save_calibration(
        path,
        height=args.height,
        mass=args.mass,
        scales=result.scales,
        markers=calibration.markers,
    )


def check_capture_options(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """The options of a --c3d run, checked (a bad plate body fails before any calibration)."""
    legs = args.model == CUSTOM  # CusToM's legs from the tables: calibrated on the capture first
    if legs and args.record and calibration_path(args).exists():
        parser.error(f'{calibration_path(args)}: exists (a calibration is never overwritten)')
    if not args.plates:
        parser.error('--c3d needs --plates')
    if not legs and not is_custom_model(args.model):
        parser.error("--c3d needs --model BiomechanicalModel.mat (CusToM's) or custom")
    if legs and not (args.height > 0 and args.mass > 0):
        parser.error('--c3d with --model custom needs --height and --mass')
    if args.plates != 'auto':
        bodies = (
            custom_leg_model(args.tables, height=args.height, mass=args.mass).bodies
            if legs
            else read_custom_model(args.model).osim.bodies
        )
        unknown = [b for b in parse_assignment(args.plates.split(',')).values() if b not in bodies]
        if unknown:
            parser.error(
                f'--plates: no body {", ".join(unknown)} in the model ({", ".join(bodies)})'
            )


def parse(argv: list[str] | None) -> argparse.Namespace:
    """Command-line options, checked (a bad plate body fails before any calibration)."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument(
        '--model',
        required=True,
        help="OpenSim model (.osim), CusToM's own (BiomechanicalModel.mat), or custom",
    )
    inputs = parser.add_mutually_exclusive_group(required=True)
    inputs.add_argument('--coordinates', help='OpenSim coordinates (.mot/.sto)')
    inputs.add_argument('--trc', help='OpenSim markers (.trc): inverse kinematics first')
    inputs.add_argument('--c3d', help='a C3D capture (with --model custom)')
    parser.add_argument(
        '--grf', default='', help='ground reactions (.mot), with --trc or --coordinates'
    )
    parser.add_argument('--loads', default='', help='ExternalLoads (.xml): plate to body')
    parser.add_argument(
        '--plates', default='', help='plate to body, e.g. 1=LFoot,2=RFoot; auto: nearest foot'
    )
    parser.add_argument('--height', type=float, default=0.0, help='subject height, m (custom)')
    parser.add_argument('--mass', type=float, default=0.0, help='subject mass, kg (custom)')
    parser.add_argument('--tables', default=str(DATA / 'custom'), help='CusToM tables folder')
    parser.add_argument(
        '--calibration-step', type=int, default=20, help='calibrate on every Nth frame'
    )
    parser.add_argument('--window', type=int, default=9, help='IK derivative window, frames (odd)')
    parser.add_argument(
        '--ik-setup',
        default='',
        help='OpenSim IK setup (.xml): marker weights, coordinate tasks and apply flags of the IK',
    )
    parser.add_argument(
        '--cutoff', type=float, default=6.0, help='low-pass of --coordinates, Hz (0: none)'
    )
    parser.add_argument('--compare', default='', help='OpenSim ID output (.sto) to compare with')
    parser.add_argument(
        '--custom-results',
        default='',
        help="CusToM's results folder of the trial (beside its BiomechanicalModel.mat), to "
        'compare the leg torques and muscle forces with (and draw its forces in --report)',
    )
    parser.add_argument(
        '--muscles',
        choices=MUSCLE_METHODS,
        help='also recruit the muscles: static optimisation (polynomial or min/max), or MusIC',
    )
    parser.add_argument(
        '--density',
        type=densities,
        default=DEFAULT_DENSITY,
        help='MusIC database density k1,k2 (default %(default)s)',
    )
    parser.add_argument('--p', type=float, default=2.0, help='exponent of the polynomial criterion')
    parser.add_argument(
        '--report', default='', help='with --muscles: write a PNG report of the muscle forces'
    )
    parser.add_argument(
        '--actuators', default='', help='residual and reserve actuators (OpenSim force set .xml)'
    )
    add_stream_arguments(parser, rate_help='1 real time, 0 as fast as the graph takes it')
    args = parse_stream_arguments(parser, argv)
    if not args.record and not args.loop:
        parser.error(
            '--record DIR (or --loop) is required: the pipeline ends when its recording is complete'
        )
    for option in ('compare', 'custom_results', 'report', 'summary'):
        if getattr(args, option) and not args.record:
            parser.error(f'--{option.replace("_", "-")} needs --record (a loop records nothing)')
    if args.report and not args.muscles:
        parser.error('--report needs --muscles')
    if args.report and Path(args.report).exists():
        parser.error(f'--report {args.report}: exists (a report is never overwritten)')
    if args.c3d:
        check_capture_options(parser, args)
    elif not (args.grf and args.loads):
        parser.error('--trc and --coordinates need --grf and --loads')
    return args


def has_emg(c3d: Path) -> bool:
    """Whether the capture has EMG channels (named as :func:`emg_channels` knows them)."""
    analogs = read_c3d(c3d).analogs
    return analogs is not None and bool(emg_channels(analogs.labels))


def model_settings(args: argparse.Namespace, model: dict[str, object]) -> ModelSettings:
    """The model the nodes are given (``model``: their parameters), for the core's loaders."""
    calibration = model.get('calibration')
    return ModelSettings(
        model=args.model,
        tables=args.tables if args.model == CUSTOM else None,
        height=args.height,
        mass=args.mass,
        calibration=str(calibration) if calibration else None,
    )


def prepare_music(args: argparse.Namespace, model: dict[str, object]) -> None:
    """Build the muscle node's MusIC database into the cache, with a progress bar."""
    optimization = load_static_optimization(
        model_settings(args, model),
        actuators=args.actuators,
        criterion=PolynomialCriterion(args.p),
        physiology=muscle_physiology(args.model),
    )
    with progress_bar() as progress:
        database = build_database(optimization, density=args.density, progress=progress)
    built = 'from the cache' if database.from_cache else f'built in {database.seconds:.1f} s'
    print(f'MusIC database {args.density}: {database.nodes} nodes, {built}', flush=True)


def main(argv: list[str] | None = None) -> int:
    """Run the pipeline; the exit code of the first node that failed, else 0."""
    args = parse(argv)
    with node_model(args) as model:
        return run(args, model)


def run(args: argparse.Namespace, model: dict[str, object]) -> int:
    """Run the graph of ``args`` on the nodes' ``model``; its exit code."""
    assignment = {'plates': args.plates.split(',')} if args.plates else {'loads': args.loads}
    extra: dict[str, dict[str, object]] = {
        graph.INVERSE_DYNAMICS.process: {**model, **assignment},
        graph.SKELETON_VIEW.process: dict(model),  # the model's segments, for 3-D views
    }
    if args.muscles:
        extra[graph.MUSCLE_FORCES.process] = {
            **model,
            'method': args.muscles,
            'p': args.p,
            'actuators': args.actuators,
            'physiology': muscle_physiology(args.model),
        }
        if args.muscles == 'music':
            extra[graph.MUSCLE_FORCES.process] |= {'k1': args.density[0], 'k2': args.density[1]}
            prepare_music(args, model)
    if args.coordinates:
        parameters: dict[str, object] = {
            'file': args.coordinates,
            'model': args.model,
            'grf': args.grf,
            'loads': args.loads,
            'cutoff': args.cutoff,
        }
    else:
        extra['inverse_kinematics'] = {**model, 'window': args.window, 'ik_setup': args.ik_setup}
        parameters = {
            'file': args.trc or args.c3d,
            'grf': args.grf,
            'loads': '' if args.c3d else args.loads,
            'viz_rate': 0.0,
        }
        if args.c3d and has_emg(Path(args.c3d)):
            # live EMG envelopes, beside the predicted activations; the raw EMG recorded too
            extra['emg_envelope'] = {}
    # the pipeline's own topics only are recorded: nothing else on the domain gets into the
    # bag; with the nodes' diagnostics: a flagged frame is said in the bag too
    pipeline = graph.gait_graph(
        coordinates=bool(args.coordinates),
        window=args.window,
        muscles=bool(args.muscles),
        emg='emg_envelope' in extra,
    )
    code = run_stream_graph(args, graph=pipeline, parameters=parameters, nodes=extra)
    if code == 0 and args.compare:
        print_comparison(args.record, args.compare)
    if code == 0 and args.custom_results:
        print_custom_comparison(args, model)
    if code == 0 and args.report:
        try:
            write_muscle_report(args, model)
        except KinestreamError as err:  # the recording is complete: only the report failed
            print(f'gait_pipeline: report: {err}', file=sys.stderr)
            return 1
    return code


def write_muscle_report(args: argparse.Namespace, model: dict[str, object]) -> None:
    """The recording's muscle report (with the capture's EMG), as muscle_report.py writes it."""
    paths = load_paths(model_settings(args, model))
    comparisons = report(
        Path(args.record),
        Path(args.report),
        paths=paths,
        c3d=Path(args.c3d) if args.c3d else None,
        custom_results=Path(args.custom_results) if args.custom_results else None,
    )
    print(f'report: {args.report}')
    for comparison in comparisons:
        print(f'EMG {comparison.match.label}: r = {comparison.correlation:.2f}')


if __name__ == '__main__':
    sys.exit(main())
