"""A recording's torques against an OpenSim inverse-dynamics output, on a hand-made bag."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pytest

from kinestream.core.bag.cdr import message_type, serialize
from kinestream.core.bag.topics import TopicInfo
from kinestream.core.bag.writer import BagWriter
from kinestream.core.capture.timeline import sec_nanosec, to_ns
from kinestream.core.reports.comparison import TorqueComparison, compare_torques

if TYPE_CHECKING:
    from pathlib import Path

JOINT_STATE = 'sensor_msgs/msg/JointState'
QOS = {'history': 'keep_all', 'reliability': 'reliable', 'durability': 'volatile'}
# OpenSim's output: a's moment, b's force, no column of c; its last time rounded
STO = """inverse_dynamics
version=1
nRows=3
nColumns=3
inDegrees=no
endheader
time\ta_moment\tb_force
0.0\t1.5\t10.0
0.01\t2.0\t19.0
0.02005\t3.0\t30.25
"""


def record(bag: Path, frames: dict[float, list[float]]) -> None:
    """A recording of /dynamics/joint_torques of coordinates a, b, c: {stamp: efforts}."""
    state, header, time = (
        message_type(t) for t in (JOINT_STATE, 'std_msgs/msg/Header', 'builtin_interfaces/msg/Time')
    )
    with BagWriter(bag) as writer:
        writer.add_topic(TopicInfo('/dynamics/joint_torques', JOINT_STATE, (QOS,)))
        for t, effort in frames.items():
            sec, nanosec = sec_nanosec(t)
            message = state(
                header=header(stamp=time(sec=sec, nanosec=nanosec), frame_id='ground'),
                name=['a', 'b', 'c'],
                position=np.zeros(0),
                velocity=np.zeros(0),
                effort=np.array(effort, dtype=np.float64),
            )
            writer.write(
                '/dynamics/joint_torques', serialize(message, JOINT_STATE), log_time=to_ns(t)
            )


def test_compare_torques_on_the_frames_shared(tmp_path: Path) -> None:
    reference = tmp_path / 'id.sto'
    reference.write_text(STO)
    record(
        tmp_path / 'bag',
        {
            0.0: [1.0, 10.0, 5.0],
            0.01: [2.0, 20.0, 5.0],
            0.02: [np.nan, 30.0, 5.0],  # invalid kinematics: NaN torques
            0.5: [9.0, 9.0, 9.0],  # after the output's end
        },
    )
    comparison = compare_torques(tmp_path / 'bag', reference)
    assert comparison == TorqueComparison(
        frames=3, unknown=1, errors={'a': 0.5, 'b': 1.0}, worst=1.0
    )
    assert list(comparison.errors) == ['a', 'b']


def test_compare_torques_without_a_shared_frame(tmp_path: Path) -> None:
    reference = tmp_path / 'id.sto'
    reference.write_text(STO)
    record(tmp_path / 'bag', {0.5: [9.0, 9.0, 9.0]})
    assert compare_torques(tmp_path / 'bag', reference) is None


@pytest.mark.filterwarnings('ignore:All-NaN axis')
def test_compare_torques_nan_difference_never_the_worst(tmp_path: Path) -> None:
    reference = tmp_path / 'id.sto'
    reference.write_text(STO)
    record(tmp_path / 'bag', {0.0: [np.nan, 10.0, 5.0]})
    comparison = compare_torques(tmp_path / 'bag', reference)
    assert comparison is not None
    assert np.isnan(comparison.errors['a'])
    assert (comparison.errors['b'], comparison.worst) == (0.0, 0.0)
