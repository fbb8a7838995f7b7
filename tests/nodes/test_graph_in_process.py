"""Replay and recorder nodes in one process, on real files: nothing dropped, values exact."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest
from conftest import Spinner
from expected import check_bag_against_c3d
from rclpy.parameter import Parameter

from kinestream.core.bag.reader import bag_info
from kinestream.nodes.recorder import Recorder
from kinestream.nodes.replay import CaptureReplay

if TYPE_CHECKING:
    from pathlib import Path

TIMEOUT = 60.0  # s


def run_graph(
    context, bag: Path, replay: dict[str, object], recorder: dict[str, object] | None = None
) -> Recorder:
    rec = Recorder(
        context=context,
        parameter_overrides=[
            Parameter('output', value=str(bag)),
            Parameter('finish_on_status', value='/mocap/replay_status'),
            *(Parameter(k, value=v) for k, v in (recorder or {}).items()),
        ],
    )
    rep = CaptureReplay(
        context=context,
        parameter_overrides=[Parameter('wait_for_subscribers', value=1)]
        + [Parameter(k, value=v) for k, v in replay.items()],
    )
    spinner = Spinner(context, [rec, rep])
    try:
        if not rec.done.wait(TIMEOUT):
            pytest.fail(f'recorder did not get every message within {TIMEOUT} s: {rec.counts}')
    finally:
        rec.close()
        spinner.stop()
        rep.destroy_node()
        rec.destroy_node()
    return rec


@pytest.mark.parametrize('name', ['custom/ChgtDirection04.c3d', 'c3d/Gait.c3d', 'c3d/FP_Type1.c3d'])
def test_graph_in_process_records_every_frame_exactly(
    ros_context, data: Path, tmp_path: Path, name: str
) -> None:
    bag = tmp_path / 'bag'
    c3d = data / name
    run_graph(ros_context, bag, {'file': str(c3d), 'rate': 0.0})
    counts = check_bag_against_c3d(bag, c3d)
    info = bag_info(bag)
    assert counts == info.message_counts
    assert set(counts) >= {
        '/mocap/markers',
        '/mocap/force_plates',
        '/mocap/analogs',
        '/mocap/markers_viz',
    }


def test_graph_in_process_without_plates_has_no_plate_topic(
    ros_context, data: Path, tmp_path: Path
) -> None:
    bag = tmp_path / 'bag'
    c3d = data / 'custom' / 'JOTH_Fin_125HzModif.c3d'
    run_graph(ros_context, bag, {'file': str(c3d), 'rate': 0.0})
    counts = check_bag_against_c3d(bag, c3d)
    assert '/mocap/force_plates' not in counts
    assert '/mocap/analogs' not in counts


def test_graph_in_process_frame_range(ros_context, data: Path, tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    c3d = data / 'custom' / 'ChgtDirection04.c3d'
    run_graph(
        ros_context,
        bag,
        {
            'file': str(c3d),
            'rate': 0.0,
            'first_frame': 50,
            'last_frame': 99,
            'wait_topics': ['/mocap/markers'],
        },
        {'topics': ['/mocap/markers']},
    )
    from rosbags.highlevel import AnyReader  # noqa: PLC0415
    from rosbags.typesys import Stores, get_typestore  # noqa: PLC0415

    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_KILTED)) as reader:
        frames = [reader.deserialize(raw, c.msgtype).frame_index for c, _, raw in reader.messages()]
    assert frames == list(range(50, 100))
