"""What a bag of a replayed C3D must hold, from a direct ezc3d read of the file (not our reader)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import ezc3d
import numpy as np

if TYPE_CHECKING:
    from pathlib import Path

TO_METRES = {'mm': 1e-3, 'cm': 1e-2, 'm': 1.0}
#: SI factor of the analog units found in the test files
ANALOG_SI = {'V': 1.0, 'mV': 1e-3, 'N': 1.0, 'Nmm': 1e-3, 'Nm': 1.0, 'm': 1.0, 'mm': 1e-3}


@dataclass(frozen=True)
class Direct:
    """Arrays of a C3D file straight from ezc3d, in SI units."""

    times: np.ndarray  # (F,) s
    markers: np.ndarray  # (F, M, 3) m, NaN occluded
    analogs: np.ndarray  # (S, C) SI
    forces: list[np.ndarray]  # per plate (S, 3) N
    per_frame: int


def direct_read(path: Path) -> Direct:
    c3d = ezc3d.c3d(str(path), extract_forceplat_data=True)
    points = c3d['data']['points']
    unit = c3d['parameters']['POINT']['UNITS']['value'][0]
    markers = points[:3].transpose(2, 1, 0) * TO_METRES[unit]
    markers[c3d['data']['meta_points']['residuals'][0].T < 0] = np.nan
    header = c3d['header']['points']
    n_frames = points.shape[2]
    units = c3d['parameters']['ANALOG']['UNITS']['value']
    analogs = c3d['data']['analogs'][0].T * np.array([ANALOG_SI[u] for u in units])
    return Direct(
        times=(header['first_frame'] + np.arange(n_frames)) / header['frame_rate'],
        markers=markers,
        analogs=analogs,
        forces=[p['force'].T for p in c3d['data'].get('platform', [])],
        per_frame=analogs.shape[0] // n_frames,
    )


def check_bag_against_c3d(bag: Path, c3d: Path) -> dict[str, int]:
    """Decode every message of ``bag`` with rosbags and compare with ``c3d``; counts per topic."""
    from rosbags.highlevel import AnyReader  # noqa: PLC0415
    from rosbags.typesys import Stores, get_typestore  # noqa: PLC0415

    direct = direct_read(c3d)
    n_frames = direct.times.shape[0]
    counts: dict[str, int] = {}
    frames: dict[str, list[int]] = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_KILTED)) as reader:
        for connection, _, raw in reader.messages():
            topic = connection.topic
            counts[topic] = counts.get(topic, 0) + 1
            message = reader.deserialize(raw, connection.msgtype)
            if topic == '/mocap/replay_status':
                continue
            if topic == '/mocap/markers':
                i = message.frame_index
                frames.setdefault(topic, []).append(i)
                stamp = message.header.stamp.sec + message.header.stamp.nanosec * 1e-9
                assert abs(stamp - direct.times[i]) < 1e-9, f'{topic} frame {i}: stamp {stamp}'
                np.testing.assert_allclose(
                    message.positions.reshape(-1, 3), direct.markers[i], rtol=1e-12
                )
                np.testing.assert_array_equal(
                    message.valid, ~np.isnan(direct.markers[i]).any(axis=1)
                )
            elif topic == '/mocap/analogs':
                i = message.frame_index
                frames.setdefault(topic, []).append(i)
                window = direct.analogs[i * direct.per_frame : (i + 1) * direct.per_frame]
                assert message.samples == direct.per_frame
                values = message.values.reshape(message.samples, -1)
                np.testing.assert_allclose(values, window, rtol=1e-12, atol=0)
            elif topic == '/mocap/force_plates':
                i = message.frame_index
                frames.setdefault(topic, []).append(i)
                assert len(message.plates) == len(direct.forces)
                for plate, force in zip(message.plates, direct.forces, strict=True):
                    window = force[i * direct.per_frame : (i + 1) * direct.per_frame]
                    np.testing.assert_allclose(plate.force.reshape(-1, 3), window, rtol=1e-12)
    for topic, indices in frames.items():
        assert indices == list(range(n_frames)), f'{topic}: frames dropped or out of order'
    return counts
