"""OpenSim marker (.trc) and ground reaction (.mot) files through replay and recorder."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from test_graph_in_process import run_graph

if TYPE_CHECKING:
    from pathlib import Path


def parse_trc(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Times (F,) and positions (F, M, 3) in m, read straight from the text."""
    lines = path.read_text().splitlines()
    values = lines[2].split('\t')
    n_markers, units = int(values[3]), values[4]
    width = 2 + 3 * n_markers
    rows = np.array(
        [
            [float(v) if v.strip() else np.nan for v in (line.split('\t') + [''] * width)[:width]]
            for line in lines[6:]
            if line.strip()
        ]
    )
    return rows[:, 1], rows[:, 2:].reshape(len(rows), -1, 3) * {'mm': 1e-3, 'm': 1.0}[units]


def parse_mot(path: Path) -> tuple[list[str], np.ndarray]:
    lines = path.read_text().splitlines()
    end = next(i for i, line in enumerate(lines) if line.strip() == 'endheader')
    return lines[end + 1].split('\t'), np.loadtxt(lines[end + 2 :])


def test_graph_opensim_trc_and_grf_recorded_exactly(
    ros_context, data: Path, tmp_path: Path
) -> None:
    folder = data / 'opensim' / 'gait2392_id'
    trc, mot = folder / 'subject01_walk1.trc', folder / 'subject01_walk1_grf.mot'
    bag = tmp_path / 'bag'
    run_graph(ros_context, bag, {'file': str(trc), 'grf': str(mot), 'rate': 0.0})
    times, positions = parse_trc(trc)
    columns, grf = parse_mot(mot)
    force = grf[:, [columns.index(f'ground_force_v{a}') for a in 'xyz']]
    markers, plates = [], 0
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_KILTED)) as reader:
        for connection, _, raw in reader.messages():
            message = reader.deserialize(raw, connection.msgtype)
            stamp = getattr(message, 'header', None)
            if connection.topic == '/mocap/markers':
                i = message.frame_index
                markers.append(i)
                assert abs(stamp.stamp.sec + stamp.stamp.nanosec * 1e-9 - times[i]) < 1e-9
                np.testing.assert_allclose(
                    message.positions.reshape(-1, 3), positions[i], rtol=1e-12
                )
            elif connection.topic == '/mocap/force_plates' and message.samples:
                plates += message.samples
                first = stamp.stamp.sec + stamp.stamp.nanosec * 1e-9
                row = int(np.argmin(np.abs(grf[:, 0] - first)))
                assert abs(grf[row, 0] - first) < 1e-9
                ground = next(p for p in message.plates if p.name == 'ground')
                np.testing.assert_allclose(
                    ground.force.reshape(-1, 3), force[row : row + message.samples], rtol=1e-12
                )
    assert markers == list(range(len(times)))
    # every GRF sample inside the marker time span is carried by exactly one frame
    inside = (grf[:, 0] >= times[0] - 0.5 / 60) & (grf[:, 0] < times[-1] + 0.5 / 60)
    assert plates == int(inside.sum())
