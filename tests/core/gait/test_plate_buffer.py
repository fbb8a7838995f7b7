"""Plate samples buffered for streamed kinematic frames, on hand-made streams."""

from __future__ import annotations

import numpy as np
import pytest

from kinestream.core.gait import plate_buffer
from kinestream.core.gait.plate_buffer import PassStart, PlateBuffer, Realigned, Release
from kinestream.core.gait.plates import PlateSamples


def samples(times: list[float], fz: float, name: str = '1') -> PlateSamples:
    """A plate's samples at ``times`` s, a vertical force of ``fz`` N on each."""
    n = len(times)
    force = np.zeros((n, 3))
    force[:, 2] = fz
    return PlateSamples(
        name=name,
        times=np.array(times),
        force=force,
        moment=np.zeros((n, 3)),
        point=np.zeros(3),
        cop=np.zeros((n, 3)),
        free_moment=np.zeros((n, 3)),
    )


def add(
    buffer: PlateBuffer[str],
    stamp: float,
    times: list[float],
    *,
    fz: float = 100.0,
    rate: float = 100.0,
    wall: float = 0.0,
) -> PassStart | None:
    """One plate frame of plate '1' at ``stamp`` s with samples at ``times``."""
    plates = [samples(times, fz)] if times else []
    return buffer.add_plates(stamp, np.array(times), plates, rate=rate, wall=wall)


def released(buffer: PlateBuffer[str], *, wall: float = 0.0, stale: bool = False) -> list[str]:
    """The frames released now, in order."""
    frames = []
    while (ready := buffer.release(wall=wall, stale=stale)) is not None:
        assert isinstance(ready, Release)
        frames.append(ready.frame)
    return frames


def test_plate_buffer_plates_faster_than_frames_wait_for_the_sample_after() -> None:
    buffer: PlateBuffer[str] = PlateBuffer(timeout=3.0, wall=0.0)
    assert buffer.add_frame(0.005, 'a', wall=0.0) is None
    assert buffer.release(wall=0.0, stale=False) is None  # no plates yet
    add(buffer, 0.0, [0.0, 0.002, 0.004])
    assert buffer.release(wall=0.0, stale=False) is None  # 0.004 < 0.005: not yet covered
    add(buffer, 0.006, [0.006, 0.008], fz=200.0)
    ready = buffer.release(wall=0.0, stale=False)
    assert isinstance(ready, Release)
    assert (ready.stamp, ready.frame, ready.covered) == (0.005, 'a', True)
    # both plate frames merged around the frame, enough to interpolate at it
    (plate,) = ready.plates
    np.testing.assert_array_equal(plate.times, [0.0, 0.002, 0.004, 0.006, 0.008])
    np.testing.assert_array_equal(plate.force[:, 2], [100.0] * 3 + [200.0] * 2)
    assert buffer.release(wall=0.0, stale=False) is None
    assert buffer.waiting == 0


def test_plate_buffer_plates_slower_than_frames_wait_across_frames_without_samples() -> None:
    buffer: PlateBuffer[str] = PlateBuffer(timeout=3.0, wall=0.0)
    add(buffer, 0.0, [0.0], rate=50.0)
    buffer.add_frame(0.01, 'a', wall=0.0)
    add(buffer, 0.01, [], rate=50.0)  # between two 50 Hz samples: not the end of the plates
    assert released(buffer) == []
    add(buffer, 0.02, [0.02], rate=50.0)
    ready = buffer.release(wall=0.0, stale=False)
    assert isinstance(ready, Release)
    np.testing.assert_array_equal(ready.plates[0].times, [0.0, 0.02])


def test_plate_buffer_plates_that_stop_cover_the_frames_after_them() -> None:
    buffer: PlateBuffer[str] = PlateBuffer(timeout=3.0, wall=0.0)
    add(buffer, 0.04, [0.04, 0.05])
    buffer.add_frame(0.065, 'a', wall=0.0)
    add(buffer, 0.06, [])  # 0.01 s after the last sample: 1 period, not yet 1.5
    assert released(buffer) == []
    add(buffer, 0.07, [])  # 0.02 s: 2 periods without a sample, the plates stopped
    ready = buffer.release(wall=0.0, stale=False)
    assert isinstance(ready, Release)
    assert ready.covered
    np.testing.assert_array_equal(ready.plates[0].times, [0.04, 0.05])  # none at 0.065


def test_plate_buffer_silent_plates_release_frames_without_them() -> None:
    buffer: PlateBuffer[str] = PlateBuffer(timeout=3.0, wall=0.0)
    buffer.add_frame(0.0, 'a', wall=1.0)
    assert buffer.release(wall=10.0, stale=False) is None  # only the periodic check gives up
    assert buffer.release(wall=3.5, stale=True) is None  # waited 2.5 s
    ready = buffer.release(wall=4.5, stale=True)
    assert isinstance(ready, Release)
    assert (ready.frame, ready.covered, ready.plates) == ('a', False, [])
    # silence counts from the last plate frame when it came after the frame
    add(buffer, 0.0, [0.0], wall=5.0)
    buffer.add_frame(0.5, 'b', wall=4.0)
    assert buffer.release(wall=7.5, stale=True) is None
    assert released(buffer, wall=8.5, stale=True) == ['b']


def test_plate_buffer_without_plates_releases_every_frame_at_once() -> None:
    buffer: PlateBuffer[str] = PlateBuffer(timeout=3.0, plates=False, wall=0.0)
    buffer.add_frame(0.0, 'a', wall=0.0)
    buffer.add_frame(0.01, 'b', wall=0.0)
    ready = buffer.release(wall=0.0, stale=False)
    assert ready == Release(0.0, 'a', covered=True, plates=[])
    assert released(buffer) == ['b']


def test_plate_buffer_loop_solves_each_pass_with_its_own_plates() -> None:
    buffer: PlateBuffer[str] = PlateBuffer(timeout=3.0, wall=0.0)
    assert add(buffer, 0.0, [0.0, 0.01, 0.02], fz=100.0) is None
    assert buffer.add_frame(0.01, 'first', wall=0.0) is None
    assert buffer.add_frame(0.03, 'first end', wall=0.0) is None  # after the pass's last sample
    assert released(buffer) == ['first']
    # the replay loops: the plates first
    assert add(buffer, 0.0, [0.0, 0.01, 0.02], fz=300.0) == PassStart(0.0, 0.0, 2)
    ready = buffer.release(wall=0.0, stale=False)  # the first pass is over: complete
    assert isinstance(ready, Release)
    assert ready.frame == 'first end'
    np.testing.assert_array_equal(ready.plates[0].force[:, 2], [100.0] * 3)
    assert buffer.add_frame(0.01, 'second', wall=0.0) == PassStart(0.03, 0.01, 2)
    ready = buffer.release(wall=0.0, stale=False)
    assert isinstance(ready, Release)
    assert ready.frame == 'second'
    np.testing.assert_array_equal(ready.plates[0].force[:, 2], [300.0] * 3)
    assert buffer.plate_frames_held == 1  # the first pass's let go


def test_plate_buffer_seek_back_waits_for_the_plates_of_the_new_pass() -> None:
    buffer: PlateBuffer[str] = PlateBuffer(timeout=3.0, wall=0.0)
    add(buffer, 0.0, [0.0, 0.1, 0.2], fz=100.0)
    buffer.add_frame(0.1, 'a', wall=0.0)
    assert released(buffer) == ['a']
    # the kinematics go back first: the frame waits for the plates' pass 2, not pass 1's
    assert buffer.add_frame(0.05, 'b', wall=0.0) == PassStart(0.1, 0.05, 2)
    assert released(buffer) == []
    assert add(buffer, 0.04, [0.04], fz=500.0) == PassStart(0.0, 0.04, 2)
    assert released(buffer) == []  # pass 2 has no sample at or after 0.05 yet
    add(buffer, 0.06, [0.06], fz=500.0)
    ready = buffer.release(wall=0.0, stale=False)
    assert isinstance(ready, Release)
    assert ready.frame == 'b'
    np.testing.assert_array_equal(ready.plates[0].times, [0.04, 0.06])
    np.testing.assert_array_equal(ready.plates[0].force[:, 2], [500.0, 500.0])


def test_plate_buffer_repeated_plate_stamp_starts_a_pass() -> None:
    buffer: PlateBuffer[str] = PlateBuffer(timeout=3.0, wall=0.0)
    add(buffer, 0.0, [0.0])
    add(buffer, 0.01, [])
    assert add(buffer, 0.01, []) == PassStart(0.01, 0.01, 2)  # a frame without samples too
    assert add(buffer, 0.02, [0.02]) is None
    assert add(buffer, 0.03, [0.02]) == PassStart(0.02, 0.03, 3)  # a sample again


def test_plate_buffer_join_of_a_running_loop_counts_passes_alike() -> None:
    buffer: PlateBuffer[str] = PlateBuffer(timeout=3.0, wall=0.0)
    add(buffer, 0.9, [0.9, 1.0], fz=100.0)  # the end of a pass the kinematics never showed
    add(buffer, 0.0, [0.0, 0.1, 0.2], fz=200.0)
    buffer.add_frame(0.1, 'a', wall=0.0)
    assert buffer.release(wall=0.0, stale=False) == Realigned(0.1)
    ready = buffer.release(wall=0.0, stale=False)
    assert isinstance(ready, Release)
    np.testing.assert_array_equal(ready.plates[0].force[:, 2], [200.0] * 3)


def test_plate_buffer_memory_stays_bounded() -> None:
    buffer: PlateBuffer[str] = PlateBuffer(timeout=3.0, wall=0.0)
    # 300 s of 1 s frames of 10 Hz samples without a kinematic frame: 120 s kept
    for k in range(300):
        add(buffer, k, list(k + np.arange(10) / 10), rate=10.0)
    # frames whose last sample is at or after 299.9 - 120 s: 179 to 299
    assert buffer.plate_frames_held == 121
    assert plate_buffer.PLATE_HISTORY == 120.0


@pytest.mark.parametrize(('frames', 'held'), [(120, 120), (121, 71)])
def test_plate_buffer_memory_bound_lets_older_passes_go(frames: int, held: int) -> None:
    buffer: PlateBuffer[str] = PlateBuffer(timeout=3.0, wall=0.0)
    # passes of 50 frames of 1 s (49.9 s each); the third's 21st frame brings the
    # sum of spans to 99.8 + 20.9 > 120 s: the first pass goes
    for k in range(frames):
        j = k % 50
        add(buffer, j, list(j + np.arange(10) / 10), rate=10.0)
    assert buffer.plate_frames_held == held
