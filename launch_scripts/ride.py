#!/usr/bin/env python3
"""Run the WINX ride: replay a profile (or a sampled trajectory), judge its seat accelerations.

    ride.py [--ride JSON] [--params|--profile JSON | --trajectory CSV|BAG] [--duration S]
            [--period P]
            [--rate R] [--record DIR] [--summary] [--foxglove [PORT]]

Starts the ride replay and the safety monitor (and a recorder with
--record). With --record, exits once every sample's verdict is recorded,
then prints the safety summary: the monitor's last verdict and its time
beyond the envelope (on some side, a sample counted once, then each side's),
and the offline report of the ride computed again from the recorded joint
states (time beyond the envelope and above each level, fun seconds, felt jerk).

The monitor's watchdog counts wall time (:func:`stale_after`). At rate 0
the replay goes as fast as its subscribers acknowledge its messages, and
every 2000 messages of a topic it waits for their acknowledgements
(``kinestream.nodes.streamer``), which come with the DDS writer's heartbeat
(every 3 s, Fast DDS's default): the stream then falls silent for up to a
heartbeat period (1.0 to 2.7 s measured on a 180 s ride at 100 Hz), and the
watchdog allows :data:`RATE_0_SILENCE` s there.

If a node fails (the replay crashing), the graph is torn down, the monitor
before the recorder: the monitor's last verdict, a stale ERROR (the stream
is no longer judged), is then in the recording.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

from kinestream.core.errors import KinestreamError
from kinestream.core.graph import RIDE_SAFETY, ride_graph
from kinestream.core.ride.assessment import assess_ride
from kinestream.core.ride.monitor import SIDES, STALE_AFTER
from kinestream.core.ride.parameters import load_winx
from kinestream.core.ride.profiles import sampled_jets, times
from kinestream.core.ride.recording import read_ride
from kinestream.core.ride.seat import seat_motion
from kinestream.launch.processes import (
    add_stream_arguments,
    parse_stream_arguments,
    run_stream_graph,
)

STALE_SAMPLES = 3.0  # below real time: the limit is at least three samples' wall time
RATE_0_SILENCE = 10.0  # s: the watchdog's limit at rate 0, over a heartbeat period


def stale_after(rate: float, period: float) -> float:
    """The monitor's watchdog limit for a replay at ``rate``, s of wall time without a sample.

    At a rate r > 0 samples come every period / r s of wall time: the limit
    is the monitor's default (:data:`kinestream.core.ride.monitor.STALE_AFTER`,
    well above the jitter of a real-time stream), or three of those intervals
    when that is longer (a slow replay); at rate 0, :data:`RATE_0_SILENCE`
    (module docstring).
    """
    if rate > 0:
        return max(STALE_AFTER, STALE_SAMPLES * period / rate)
    return RATE_0_SILENCE


def default_ride() -> str:
    """The WINX description in the shared data ($KINESTREAM_DATA or ../shared/data)."""
    data = os.environ.get(
        'KINESTREAM_DATA', str(Path(__file__).parents[1] / '..' / 'shared' / 'data')
    )
    return str(Path(data) / 'winx' / 'winx_ride.json')


def summary(bag: Path, ride: Path) -> str:
    """The monitor's last verdict and the offline report from the recorded joint states."""
    recording = read_ride(bag)
    winx = load_winx(ride)
    t = recording.joint_times
    period = float(np.median(np.diff(t)))
    lines = []
    if recording.verdicts:
        last = recording.verdicts[-1]
        sides = ', '.join(
            f'{side} {seconds:.2f} s'
            for side, seconds in zip(SIDES, last.violated_time, strict=True)
            if seconds > 0
        )
        # the monitor's own count (a sample beyond on some side counts once); a recording made
        # before RideSafety had it: its verdicts, one per sample
        beyond = getattr(
            last,
            'beyond_time',
            sum(v.violation for v in recording.verdicts if not v.stale) * period,
        )
        lines.append(
            f'monitor: {["OK", "WARN", "ERROR"][last.level]}: {last.message}; '
            f'{last.samples} samples, {last.unknown_samples} unknown; beyond the envelope: '
            + (f'{beyond:.2f} s on some side ({sides})' if sides else 'never')
        )
    inner = t[0] + times(t[-1] - t[0], period, start=0.0)
    motion = seat_motion(winx.geometry, sampled_jets(t, recording.driven, inner), inner)
    lines.append(assess_ride(motion, winx.inertia.gravity).summary())
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the ride graph; the exit code of the first node that failed, else 0."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument('--ride', default=default_ride(), help='winx_ride.json (geometry, masses)')
    parser.add_argument(
        '--params', '--profile', dest='params', default='', help='profile parameters, JSON in SI'
    )
    parser.add_argument(
        '--trajectory', default='', help='sampled driven coordinates: CSV, or a ride bag'
    )
    parser.add_argument('--duration', type=float, default=30.0, help='s (default 30)')
    parser.add_argument('--period', type=float, default=0.01, help='sample period, s')
    parser.add_argument(
        '--envelope', choices=('eager2016', 'source'), default='eager2016', help='limits'
    )
    add_stream_arguments(parser, rate_help='1 real time, 0 as fast as the monitor takes it')
    args = parse_stream_arguments(parser, argv)
    if args.params and args.trajectory:
        parser.error('--params and --trajectory: give one')
    if args.duration <= 0 or args.period <= 0:
        parser.error('--duration and --period must be positive')
    if args.record and Path(args.record).exists():
        parser.error(f'--record {args.record}: exists already (a recording is never overwritten)')
    # the monitor (and the recorder) on every topic before the first sample
    code = run_stream_graph(
        args,
        graph=ride_graph(),
        parameters={
            'ride': args.ride,
            'params': args.params,
            'trajectory': args.trajectory,
            'duration': args.duration,
            'period': args.period,
        },
        nodes={
            RIDE_SAFETY.process: {
                'period': args.period,
                'envelope': args.envelope,
                'stale_after': stale_after(args.rate, args.period),
            }
        },
    )
    if code == 0 and args.record:
        try:
            print(summary(Path(args.record), Path(args.ride)))
        except KinestreamError as err:  # the recording is complete: only the summary failed
            print(f'ride: summary: {err}', file=sys.stderr)
            return 1
    return code


if __name__ == '__main__':
    sys.exit(main())
