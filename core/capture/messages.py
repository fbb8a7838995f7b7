"""A capture's messages as CDR bytes: the frames' markers, plates, analogs, poses, 3-D view; events.

Built as rosbags messages and serialized by :mod:`kinestream.core.bag.cdr`, so a
replay publishes them as serialized bytes; subscribers receive ordinary
kinestream_msgs / visualization_msgs messages. Units are SI (m, N, N m); the
frame is ``frame_id`` (the lab frame of the capture).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from kinestream.core.bag.cdr import message_type, serialize
from kinestream.core.capture.timeline import sec_nanosec

if TYPE_CHECKING:
    import numpy.typing as npt

    from kinestream.core.capture.records import Capture

    FloatArray = npt.NDArray[np.float64]
    IntArray = npt.NDArray[np.int64]

MARKER_FRAME = 'kinestream_msgs/msg/MarkerFrame'
FORCE_PLATE_FRAME = 'kinestream_msgs/msg/ForcePlateFrame'
ANALOG_FRAME = 'kinestream_msgs/msg/AnalogFrame'
ROTATION_FRAME = 'kinestream_msgs/msg/RotationFrame'
CAPTURE_EVENT = 'kinestream_msgs/msg/CaptureEvent'
MARKER_ARRAY = 'visualization_msgs/msg/MarkerArray'
MARKER_DIAMETER = 0.014  # m
MARKER_COLOR = (0.1, 0.6, 1.0, 1.0)  # RGBA
SKELETON_COLOR = (0.95, 0.55, 0.1, 1.0)  # RGBA
SEGMENT_WIDTH = 0.012  # m
JOINT_DIAMETER = 0.03  # m
#: An event this fraction of a frame period before a frame is taken as at it: files store
#: event times as 32-bit floats, a little off the frames they mark.
EVENT_TOLERANCE = 1e-3


def _t(name: str) -> Any:  # noqa: ANN401 - a rosbags message class
    return message_type(name)


def _header(seconds: float, frame_id: str) -> Any:  # noqa: ANN401 - std_msgs/Header
    sec, nanosec = sec_nanosec(seconds)
    return _t('std_msgs/msg/Header')(
        stamp=_t('builtin_interfaces/msg/Time')(sec=sec, nanosec=nanosec), frame_id=frame_id
    )


def _flat(values: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
    return np.ascontiguousarray(values, dtype=np.float64).reshape(-1)


def marker_frame(capture: Capture, index: int, frame_id: str) -> bytes:
    """kinestream_msgs/MarkerFrame of point frame ``index``."""
    markers = capture.markers
    return serialize(
        _t(MARKER_FRAME)(
            header=_header(float(capture.frame_times[index]), frame_id),
            frame_index=index,
            rate=capture.point_rate,
            labels=list(markers.labels),
            positions=_flat(markers.positions[index]),
            valid=markers.valid[index],
            residuals=_flat(markers.residuals[index]),
        ),
        MARKER_FRAME,
    )


def force_plate_frame(capture: Capture, index: int, frame_id: str) -> bytes:
    """kinestream_msgs/ForcePlateFrame of point frame ``index``: every plate, every sub-sample."""
    plates = capture.force_plates
    if plates is None:
        msg = f'{capture.source}: the capture has no force plates'
        raise ValueError(msg)
    window = plates.sampling.frame(index)
    samples = window.stop - window.start
    times = plates.sampling.times[window]
    first = float(times[0] if samples else capture.frame_times[index])
    # off the grid of the stamp and the rate (rounded times in a table): each sample's time
    grid = first + np.arange(samples) / plates.sampling.rate
    uniform = bool(np.abs(times - grid).max(initial=0.0) <= 1e-9)  # noqa: PLR2004 - 1 ns
    plate_type = _t('kinestream_msgs/msg/ForcePlate')
    return serialize(
        _t(FORCE_PLATE_FRAME)(
            header=_header(first, frame_id),
            frame_index=index,
            sample_rate=plates.sampling.rate,
            samples=samples,
            sample_times=np.zeros(0) if uniform else _flat(times),
            plates=[
                plate_type(
                    name=p.name,
                    type=p.type,
                    force=_flat(p.force[window]),
                    moment=_flat(p.moment[window]),
                    center_of_pressure=_flat(p.center_of_pressure[window]),
                    free_moment=_flat(p.free_moment[window]),
                    cop_valid=np.ascontiguousarray(p.cop_valid[window]),
                    corners=_flat(p.corners),
                )
                for p in plates.plates
            ],
        ),
        FORCE_PLATE_FRAME,
    )


def analog_frame(capture: Capture, index: int, frame_id: str) -> bytes:
    """kinestream_msgs/AnalogFrame of point frame ``index``: every channel, every sub-sample."""
    analogs = capture.analogs
    if analogs is None:
        msg = f'{capture.source}: the capture has no analog channels'
        raise ValueError(msg)
    window = analogs.sampling.frame(index)
    return serialize(
        _t(ANALOG_FRAME)(
            header=_header(float(analogs.sampling.times[window.start]), frame_id),
            frame_index=index,
            sample_rate=analogs.sampling.rate,
            samples=window.stop - window.start,
            labels=list(analogs.labels),
            units=list(analogs.units),
            values=_flat(analogs.values[window]),
        ),
        ANALOG_FRAME,
    )


def rotation_frame(capture: Capture, index: int, frame_id: str) -> bytes:
    """kinestream_msgs/RotationFrame of point frame ``index``: every segment, every sub-sample."""
    rotations = capture.rotations
    if rotations is None:
        msg = f'{capture.source}: the capture has no segment poses (ROTATION group)'
        raise ValueError(msg)
    window = rotations.sampling.frame(index)
    return serialize(
        _t(ROTATION_FRAME)(
            header=_header(float(rotations.sampling.times[window.start]), frame_id),
            frame_index=index,
            sample_rate=rotations.sampling.rate,
            samples=window.stop - window.start,
            labels=list(rotations.labels),
            rotations=_flat(rotations.rotation[window]),
            translations=_flat(rotations.translation[window]),
            valid=np.ascontiguousarray(rotations.valid[window]).reshape(-1),
        ),
        ROTATION_FRAME,
    )


def event_frames(capture: Capture) -> IntArray:
    """(E,) the point frame each event is published with: the first at its time or after it.

    Events before the first frame go with the first, those after the last
    frame with the last, so that a whole replay publishes every event.
    """
    events = capture.events
    if events is None:
        return np.zeros(0, dtype=np.int64)
    early = EVENT_TOLERANCE / capture.point_rate
    frames = np.searchsorted(capture.frame_times, events.times - early, side='left')
    return np.clip(frames, 0, capture.n_frames - 1).astype(np.int64)


def capture_event(capture: Capture, index: int, frame_id: str) -> bytes:
    """kinestream_msgs/CaptureEvent of event ``index``, stamped with its time."""
    events = capture.events
    if events is None:
        msg = f'{capture.source}: the capture has no events'
        raise ValueError(msg)
    return serialize(
        _t(CAPTURE_EVENT)(
            header=_header(float(events.times[index]), frame_id),
            label=events.labels[index],
            context=events.contexts[index],
            description=events.descriptions[index],
            subject=events.subjects[index],
        ),
        CAPTURE_EVENT,
    )


def _marker(
    stamp: float,
    frame_id: str,
    *,
    namespace: str,
    kind: str,
    points: FloatArray,
    size: float,
    color: tuple[float, float, float, float],
) -> Any:  # noqa: ANN401 - a rosbags visualization_msgs/Marker
    """One visualization_msgs/Marker of many points (a sphere list, a line list)."""
    point = _t('geometry_msgs/msg/Point')
    vector = _t('geometry_msgs/msg/Vector3')
    quaternion = _t('geometry_msgs/msg/Quaternion')
    r, g, b, a = color
    marker = _t('visualization_msgs/msg/Marker')
    return marker(
        header=_header(stamp, frame_id),
        ns=namespace,
        id=0,
        type=getattr(marker, kind),
        action=marker.ADD,
        pose=_t('geometry_msgs/msg/Pose')(
            position=point(x=0.0, y=0.0, z=0.0), orientation=quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
        ),
        scale=vector(x=size, y=size, z=size),
        color=_t('std_msgs/msg/ColorRGBA')(r=r, g=g, b=b, a=a),
        lifetime=_t('builtin_interfaces/msg/Duration')(sec=0, nanosec=0),
        frame_locked=False,
        points=[point(x=x, y=y, z=z) for x, y, z in np.asarray(points).reshape(-1, 3).tolist()],
        colors=[],
        texture_resource='',
        texture=_t('sensor_msgs/msg/CompressedImage')(
            header=_header(0.0, ''), format='', data=np.zeros(0, dtype=np.uint8)
        ),
        uv_coordinates=[],
        text='',
        mesh_resource='',
        mesh_file=_t('visualization_msgs/msg/MeshFile')(
            filename='', data=np.zeros(0, dtype=np.uint8)
        ),
        mesh_use_embedded_materials=False,
    )


def markers_view(capture: Capture, index: int, frame_id: str) -> bytes:
    """visualization_msgs/MarkerArray of a frame: its valid markers as one sphere list."""
    spheres = _marker(
        float(capture.frame_times[index]),
        frame_id,
        namespace='markers',
        kind='SPHERE_LIST',
        points=capture.markers.positions[index][capture.markers.valid[index]],
        size=MARKER_DIAMETER,
        color=MARKER_COLOR,
    )
    return serialize(_t(MARKER_ARRAY)(markers=[spheres]), MARKER_ARRAY)


def skeleton_view(stamp: float, frame_id: str, lines: FloatArray) -> bytes:
    """visualization_msgs/MarkerArray of a skeleton: segments (S, 2, 3) as lines, joints as spheres.

    ``lines`` holds each segment's two ends, m, in ``frame_id``.
    """
    lines = np.asarray(lines, dtype=np.float64).reshape(-1, 2, 3)
    segments = _marker(
        stamp, frame_id, namespace='skeleton', kind='LINE_LIST', points=lines,
        size=SEGMENT_WIDTH, color=SKELETON_COLOR,
    )  # fmt: skip
    joints = _marker(
        stamp, frame_id, namespace='joints', kind='SPHERE_LIST', points=lines[:, 1],
        size=JOINT_DIAMETER, color=SKELETON_COLOR,
    )  # fmt: skip
    return serialize(_t(MARKER_ARRAY)(markers=[segments, joints]), MARKER_ARRAY)


def view_stride(point_rate: float, view_rate: float) -> int:
    """Every how many frames the 3-D view is published to stay under ``view_rate`` (0: off)."""
    if view_rate <= 0.0:
        return 0
    return max(1, math.ceil(point_rate / view_rate))
