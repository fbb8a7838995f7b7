"""Messages of a capture: the frame each event is published with, events and poses as CDR."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pytest
from c3d_samples import rotation_file

from kinestream.core.bag.cdr import deserialize
from kinestream.core.capture.c3d import read_c3d
from kinestream.core.capture.messages import (
    CAPTURE_EVENT,
    ROTATION_FRAME,
    capture_event,
    event_frames,
    rotation_frame,
)

if TYPE_CHECKING:
    from pathlib import Path


@pytest.mark.parametrize('name', ['PiG_Motion-FlatFoot-Full.c3d', 'Qualisys.c3d', 'Eb015pi.c3d'])
def test_mocap_messages_events_on_a_frame_go_with_that_frame(data: Path, name: str) -> None:
    capture = read_c3d(data / 'c3d' / name)
    assert capture.events is not None
    frames = event_frames(capture)
    # these files put their events on frames (times stored as 32-bit floats)
    np.testing.assert_allclose(capture.frame_times[frames], capture.events.times, atol=1e-6)
    assert np.all(np.diff(frames) >= 0)


def test_mocap_messages_events_off_the_frames_go_with_the_next_or_the_last(data: Path) -> None:
    capture = read_c3d(data / 'c3d' / 'sample15_FP1.C3D')
    events = capture.events
    assert events is not None
    frames = event_frames(capture)
    times = capture.frame_times
    inside = events.times <= times[-1]
    assert not inside.all(), 'sample15_FP1 has an event after its last frame'
    assert (frames[~inside] == capture.n_frames - 1).all()
    published = times[frames[inside]]
    assert (published >= events.times[inside] - 1e-6).all()
    before = np.where(frames[inside] > 0, times[np.maximum(frames[inside] - 1, 0)], -np.inf)
    assert (before < events.times[inside]).all()


def test_mocap_messages_capture_event_carries_label_context_and_time(data: Path) -> None:
    capture = read_c3d(data / 'c3d' / 'PiG_Motion-FlatFoot-Full.c3d')
    events = capture.events
    assert events is not None
    for index in range(len(events.times)):
        message = deserialize(capture_event(capture, index, 'lab'), CAPTURE_EVENT)
        stamp = message.header.stamp.sec + message.header.stamp.nanosec * 1e-9
        assert stamp == pytest.approx(events.times[index], abs=1e-9)
        assert message.header.frame_id == 'lab'
        assert (message.label, message.context, message.description, message.subject) == (
            events.labels[index],
            events.contexts[index],
            events.descriptions[index],
            events.subjects[index],
        )


def test_mocap_messages_rotation_frame_holds_every_sub_sample(tmp_path: Path) -> None:
    path = tmp_path / 'rotations.c3d'
    rotation_file(path, ratio=2)
    capture = read_c3d(path)
    rotations = capture.rotations
    assert rotations is not None
    for index in range(capture.n_frames):
        message = deserialize(rotation_frame(capture, index, 'lab'), ROTATION_FRAME)
        window = rotations.sampling.frame(index)
        stamp = message.header.stamp.sec + message.header.stamp.nanosec * 1e-9
        assert stamp == pytest.approx(rotations.sampling.times[window.start], abs=1e-9)
        assert message.samples == 2
        assert message.sample_rate == rotations.sampling.rate
        assert list(message.labels) == list(rotations.labels)
        np.testing.assert_array_equal(
            message.rotations.reshape(2, -1, 3, 3), rotations.rotation[window]
        )
        np.testing.assert_array_equal(
            message.translations.reshape(2, -1, 3), rotations.translation[window]
        )
        np.testing.assert_array_equal(message.valid.reshape(2, -1), rotations.valid[window])
