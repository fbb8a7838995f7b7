"""replay_c3d.py on files ezc3d cannot read, and with events: the bag holds them all and decodes."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pytest
from conftest import run_script as launch
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from kinestream.core.capture.c3d import read_c3d

if TYPE_CHECKING:
    from pathlib import Path


def recorded(bag: Path) -> dict[str, list[object]]:
    messages: dict[str, list[object]] = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_KILTED)) as reader:
        for connection, _, raw in reader.messages():
            messages.setdefault(connection.topic, []).append(
                reader.deserialize(raw, connection.msgtype)
            )
    return messages


@pytest.mark.parametrize(
    'name',
    [
        'c3d/PiG_Motion-FlatFoot-Full.c3d',  # events of the EVENT group
        'c3d/Eb015si.c3d',  # MIPS, read by the c3d package; the header's events
    ],
)
def test_replay_c3d_records_the_events_with_the_frames(
    tmp_path: Path, data: Path, name: str
) -> None:
    capture = read_c3d(data / name)
    assert capture.events is not None
    bag = tmp_path / 'bag'
    result = launch('replay_c3d.py', '--c3d', str(data / name), '--rate', '0', '--record', str(bag))
    assert result.returncode == 0, result.stderr
    messages = recorded(bag)
    frames = messages['/mocap/markers']
    assert [m.frame_index for m in frames] == list(range(capture.n_frames))
    positions = np.stack([m.positions.reshape(-1, 3) for m in frames])
    np.testing.assert_array_equal(positions, capture.markers.positions)
    events = messages['/mocap/events']
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in events]
    assert stamps == pytest.approx(capture.events.times, abs=1e-9)
    assert [(m.label, m.context) for m in events] == list(
        zip(capture.events.labels, capture.events.contexts, strict=True)
    )
