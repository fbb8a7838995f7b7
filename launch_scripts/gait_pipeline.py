#!/usr/bin/env python3
"""Gait pipeline: replay -> inverse dynamics -> record, streaming, on OpenSim data.

    gait_pipeline.py --model OSIM --trc TRC --grf MOT --loads XML --record DIR
    gait_pipeline.py --model OSIM --coordinates MOT --grf MOT --loads XML --record DIR
                     [--rate R] [--cutoff HZ] [--window N] [--compare STO] [--summary]

With --trc: markers and ground reactions replayed, inverse kinematics node
(causal derivatives, a lag of (window - 1) / 2 frames), inverse dynamics node.
With --coordinates (ID from OpenSim IK results): the coordinates are smoothed
and differentiated as OpenSim's tool does and replayed with the ground
reactions on their timeline. Either way /dynamics/joint_torques is recorded.
With --compare, prints the largest difference of the recorded torques to an
OpenSim inverse-dynamics output (.sto), per coordinate, on the frames they share.
Not yet here (see the open issue): --c3d with --model custom.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from kinestream.core.bag.reader import read_messages
from kinestream.core.cdr import deserialize
from kinestream.core.opensim_files import read_table
from kinestream.launch.processes import (
    add_stream_arguments,
    parse_stream_arguments,
    run_stream_graph,
)

TORQUES = '/dynamics/joint_torques'
KINEMATICS = '/kinematics/joint_kinematics'


def compare(bag: str, reference: str) -> float:
    """Print the largest torque difference per coordinate to ``reference``; the largest of all."""
    table = read_table(reference)
    rows = []
    for message in read_messages(bag, topics=[TORQUES]):
        state = deserialize(message.data, 'sensor_msgs/msg/JointState')
        t = state.header.stamp.sec + state.header.stamp.nanosec * 1e-9
        row = int(np.argmin(np.abs(table.times - t)))
        if abs(table.times[row] - t) < 1e-4:  # noqa: PLR2004 - OpenSim rounds its times
            rows.append((row, state))
    if not rows:
        print(f'{reference}: no frame in common with the recording')
        return float('nan')
    names = list(rows[0][1].name)
    worst = 0.0
    print(f'largest difference to {reference} over {len(rows)} frames:')
    for i, name in enumerate(names):
        column = next((c for c in (f'{name}_moment', f'{name}_force') if c in table.columns), None)
        if column is None:
            continue
        error = max(
            abs(state.effort[i] - table.data[row, table.columns.index(column)])
            for row, state in rows
        )
        worst = max(worst, error)
        print(f'  {name:<20} {error:10.4f}')
    print(f'largest torque difference: {worst:.4f} N m (N)')
    return worst


def main(argv: list[str] | None = None) -> int:
    """Run the pipeline; the exit code of the first node that failed, else 0."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument('--model', required=True, help='OpenSim model (.osim)')
    inputs = parser.add_mutually_exclusive_group(required=True)
    inputs.add_argument('--coordinates', help='OpenSim coordinates (.mot/.sto)')
    inputs.add_argument('--trc', help='OpenSim markers (.trc): inverse kinematics first')
    parser.add_argument('--window', type=int, default=9, help='IK derivative window, frames (odd)')
    parser.add_argument('--grf', required=True, help='ground reactions (.mot)')
    parser.add_argument('--loads', required=True, help='ExternalLoads (.xml): plate to body')
    parser.add_argument(
        '--cutoff', type=float, default=6.0, help='low-pass of the coordinates, Hz (0: none)'
    )
    parser.add_argument('--compare', default='', help='OpenSim ID output (.sto) to compare with')
    add_stream_arguments(parser, rate_help='1 real time, 0 as fast as the graph takes it')
    args = parse_stream_arguments(parser, argv)
    if not args.record:
        parser.error('--record DIR is required: the pipeline ends when its recording is complete')
    extra: dict[str, dict[str, object]] = {
        'inverse_dynamics': {'model': args.model, 'loads': args.loads, 'wait_for_subscribers': 1}
    }
    derived = [TORQUES, '/dynamics/residuals']
    if args.trc:
        extra['inverse_kinematics'] = {
            'model': args.model,
            'window': args.window,
            'wait_for_subscribers': 2,
        }
        source = f'/mocap/markers-{args.window - 1}'
        derived += [KINEMATICS, '/kinematics/joint_states']
        module, status = 'replay', '/mocap/replay_status'
        parameters: dict[str, object] = {'file': args.trc, 'grf': args.grf, 'viz_rate': 0.0}
        waited = ['/mocap/markers', '/mocap/force_plates']
    else:
        source = KINEMATICS
        module, status = 'coordinates_replay', '/kinematics/replay_status'
        parameters = {
            'file': args.coordinates,
            'model': args.model,
            'grf': args.grf,
            'cutoff': args.cutoff,
        }
        waited = [KINEMATICS, '/mocap/force_plates']
    code = run_stream_graph(
        args,
        module=module,
        parameters={**parameters, 'wait_for_subscribers': 2, 'wait_topics': waited},
        status_topic=status,
        recorder={'finish_derived': [f'{topic}={source}' for topic in derived]},
        nodes=extra,
    )
    if code == 0 and args.compare:
        compare(args.record, args.compare)
    return code


if __name__ == '__main__':
    sys.exit(main())
