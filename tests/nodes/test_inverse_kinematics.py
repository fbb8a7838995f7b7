"""The IK node on real captures: it publishes the core's streamed IK, frame for frame."""

from __future__ import annotations

import logging
import re
from typing import TYPE_CHECKING

import numpy as np
import pytest
from marker_stream import marker_frames, run_ik_node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from kinestream.core.capture.c3d import read_c3d
from kinestream.core.capture.opensim_files import read_trc
from kinestream.core.errors import KinestreamError, ModelError
from kinestream.core.gait.kinematics import stream_inverse_kinematics
from kinestream.core.model.custom import custom_leg_model
from kinestream.core.model.ik_setup import model_inverse_kinematics, read_ik_setup
from kinestream.core.model.osim import read_osim
from kinestream.nodes.inverse_kinematics import InverseKinematicsNode
from kinestream_msgs.msg import MarkerFrame

if TYPE_CHECKING:
    from pathlib import Path

    from kinestream.core.gait.kinematics import StreamedKinematics

TIMEOUT = 60.0
WINDOW = 9
QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


def check_equal(received: list, expected: StreamedKinematics, names: tuple[str, ...]) -> None:
    assert len(received) == len(expected.times)
    for k, message in enumerate(received):
        assert list(message.name) == list(names)
        stamp = message.header.stamp.sec + message.header.stamp.nanosec * 1e-9
        assert stamp == pytest.approx(expected.times[k], abs=1e-9)
        np.testing.assert_allclose(message.position, expected.q[k], rtol=0, atol=1e-9)
        np.testing.assert_allclose(message.velocity, expected.u[k], rtol=0, atol=1e-9)
        np.testing.assert_allclose(message.acceleration, expected.udot[k], rtol=0, atol=1e-9)
        assert message.marker_rms == pytest.approx(expected.marker_rms[k], abs=1e-12)
    assert [m.valid for m in received] == expected.valid.tolist()


def test_inverse_kinematics_node_equals_offline_stream_and_flags_untrusted_windows(
    ros_context, data: Path
) -> None:
    """Side step, CusToM's legs: frame 20 has its right foot occluded; the 9 published frames
    whose derivative window holds it are valid = false, every other one valid."""
    capture = read_c3d(data / 'custom' / 'ChgtDirection04.c3d')
    model = custom_leg_model(data / 'custom', height=1.78, mass=80.0)
    count, bad = 40, 20
    positions = capture.markers.positions[:count].copy()
    labels = capture.markers.labels
    foot = [labels.index(m.name) for m in model.markers if m.body == 'RFoot']
    positions[bad, foot] = np.nan
    times = capture.frame_times[:count]
    received = run_ik_node(
        ros_context,
        [
            Parameter('model', value='custom'),
            Parameter('custom_tables', value=str(data / 'custom')),
            Parameter('height', value=1.78),
            Parameter('mass', value=80.0),
            Parameter('window', value=WINDOW),
        ],
        marker_frames(times, capture.point_rate, labels, positions),
        window=WINDOW,
    )
    logging.disable(logging.WARNING)
    ik = model_inverse_kinematics(model, labels)
    logging.disable(logging.NOTSET)
    expected = stream_inverse_kinematics(
        ik, times, positions, rate=capture.point_rate, window=WINDOW
    )
    check_equal(received, expected, ik.multibody.coordinates)
    published = np.arange(len(received))
    holds_bad = (published <= bad) & (published + WINDOW - 1 >= bad)
    assert [m.valid for m in received] == (~holds_bad).tolist()


def test_inverse_kinematics_node_takes_the_ik_setup(ros_context, data: Path) -> None:
    """gait2392 with subject01_Setup_IK.xml and weights ['Top.Head=2'] (the parameter wins)."""
    folder = data / 'opensim' / 'gait2392_id'
    model = folder / 'OutputReference' / 'subject01_simbody.osim'
    setup_file = folder / 'subject01_Setup_IK.xml'
    setup = read_ik_setup(setup_file)
    times, rate, markers = read_trc(folder / 'subject01_walk1.trc')
    frames = np.arange(len(times))[setup.frames(times)][:20]
    received = run_ik_node(
        ros_context,
        [
            Parameter('model', value=str(model)),
            Parameter('ik_setup', value=str(setup_file)),
            Parameter('weights', value=['Top.Head=2']),
            Parameter('window', value=WINDOW),
        ],
        marker_frames(times[frames], rate, markers.labels, markers.positions[frames]),
        window=WINDOW,
    )
    osim = read_osim(model)
    logging.disable(logging.WARNING)
    ik = model_inverse_kinematics(osim, markers.labels, setup=setup, weights={'Top.Head': 2.0})
    plain = model_inverse_kinematics(osim, markers.labels)
    logging.disable(logging.NOTSET)
    expected = stream_inverse_kinematics(ik, times[frames], markers.positions[frames], rate=rate)
    check_equal(received, expected, ik.multibody.coordinates)
    without = stream_inverse_kinematics(plain, times[frames], markers.positions[frames], rate=rate)
    assert np.abs(without.q - expected.q).max() > 0.01  # rad: the setup changed the solution


def test_inverse_kinematics_node_refuses_a_bad_setup(
    ros_context, data: Path, tmp_path: Path
) -> None:
    folder = data / 'opensim' / 'gait2392_id'
    bad = tmp_path / 'setup.xml'
    bad.write_text(
        (folder / 'subject01_Setup_IK.xml')
        .read_text()
        .replace('<IKCoordinateTask name="mtp_angle_r">', '<IKCoordinateTask name="mtp_r">')
    )
    with pytest.raises(ModelError, match=r'setup\.xml: IKCoordinateTask "mtp_r"'):
        InverseKinematicsNode(
            context=ros_context,
            parameter_overrides=[
                Parameter(
                    'model', value=str(folder / 'OutputReference' / 'subject01_simbody.osim')
                ),
                Parameter('ik_setup', value=str(bad)),
            ],
        )


def test_inverse_kinematics_node_refuses_a_negative_weight_before_any_frame(
    ros_context, data: Path
) -> None:
    """Its inverse kinematics is built with the node (the model's own markers), not at a frame."""
    model = data / 'opensim' / 'gait2392_id' / 'OutputReference' / 'subject01_simbody.osim'
    with pytest.raises(ModelError, match=r"marker weights must be >= 0: \{'R.ASIS': -1.0\}"):
        InverseKinematicsNode(
            context=ros_context,
            parameter_overrides=[
                Parameter('model', value=str(model)),
                Parameter('weights', value=['R.ASIS=-1']),
            ],
        )
    node = InverseKinematicsNode(
        context=ros_context, parameter_overrides=[Parameter('model', value=str(model))]
    )
    try:
        assert node.ik.used == tuple(m.name for m in read_osim(model).markers)
        # a capture none of whose labels is a model marker is refused at each of its frames,
        # never solved with the inverse kinematics built before it
        frame = MarkerFrame(
            rate=100.0, labels=['foo', 'bar'], positions=[0.0] * 6, valid=[True, True]
        )
        for _ in range(2):
            with pytest.raises(ModelError, match='no capture label matches'):
                node._on_markers(frame)  # the subscription's callback
    finally:
        node.destroy_node()


def test_inverse_kinematics_node_refuses_a_model_without_markers(
    ros_context, data: Path, tmp_path: Path
) -> None:
    model = data / 'opensim' / 'gait2392_id' / 'OutputReference' / 'subject01_simbody.osim'
    bare = tmp_path / 'bare.osim'
    bare.write_text(re.sub(r'<MarkerSet.*?</MarkerSet>', '', model.read_text(), flags=re.DOTALL))
    with pytest.raises(KinestreamError, match=r'parameter model: .*bare\.osim has no markers'):
        InverseKinematicsNode(
            context=ros_context, parameter_overrides=[Parameter('model', value=str(bare))]
        )
