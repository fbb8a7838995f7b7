"""Messages of one point frame of a capture: markers, force plates, analogs, 3-D view.

Numeric sequences are handed to the messages as ``array.array`` so that rclpy
takes them without a per-element check.
"""

from __future__ import annotations

import math
from array import array
from typing import TYPE_CHECKING

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from kinestream_msgs.msg import AnalogFrame, ForcePlate, ForcePlateFrame, MarkerFrame

if TYPE_CHECKING:
    import numpy.typing as npt

    from kinestream.core.capture import Capture

NS = 1_000_000_000
MARKER_DIAMETER = 0.014  # m


def stamp(seconds: float) -> Time:
    """A ROS time from seconds on the capture timeline (rounded to the nanosecond)."""
    ns = round(seconds * NS)
    return Time(sec=ns // NS, nanosec=ns % NS)


def _floats(values: npt.NDArray[np.float64]) -> array[float]:
    return array('d', np.ascontiguousarray(values, dtype=np.float64).tobytes())


def _header(seconds: float, frame_id: str) -> Header:
    return Header(stamp=stamp(seconds), frame_id=frame_id)


def marker_frame(capture: Capture, index: int, frame_id: str) -> MarkerFrame:
    """The markers of point frame ``index``."""
    markers = capture.markers
    return MarkerFrame(
        header=_header(float(capture.frame_times[index]), frame_id),
        frame_index=index,
        rate=capture.point_rate,
        labels=list(markers.labels),
        positions=_floats(markers.positions[index].reshape(-1)),
        valid=markers.valid[index].tolist(),
        residuals=_floats(markers.residuals[index]),
    )


def force_plate_frame(capture: Capture, index: int, frame_id: str) -> ForcePlateFrame:
    """Every force plate over point frame ``index``, every sub-sample."""
    plates = capture.force_plates
    assert plates is not None
    window = plates.sampling.frame(index)
    samples = window.stop - window.start
    first = (
        float(plates.sampling.times[window.start]) if samples else float(capture.frame_times[index])
    )
    return ForcePlateFrame(
        header=_header(first, frame_id),
        frame_index=index,
        sample_rate=plates.sampling.rate,
        samples=samples,
        plates=[
            ForcePlate(
                name=p.name,
                type=p.type,
                force=_floats(p.force[window].reshape(-1)),
                moment=_floats(p.moment[window].reshape(-1)),
                center_of_pressure=_floats(p.center_of_pressure[window].reshape(-1)),
                free_moment=_floats(p.free_moment[window].reshape(-1)),
                cop_valid=p.cop_valid[window].tolist(),
                corners=_floats(p.corners.reshape(-1)),
            )
            for p in plates.plates
        ],
    )


def analog_frame(capture: Capture, index: int, frame_id: str) -> AnalogFrame:
    """Every analog channel over point frame ``index``, every sub-sample."""
    analogs = capture.analogs
    assert analogs is not None
    window = analogs.sampling.frame(index)
    return AnalogFrame(
        header=_header(float(analogs.sampling.times[window.start]), frame_id),
        frame_index=index,
        sample_rate=analogs.sampling.rate,
        samples=window.stop - window.start,
        labels=list(analogs.labels),
        units=list(analogs.units),
        values=_floats(analogs.values[window].reshape(-1)),
    )


def markers_view(capture: Capture, index: int, frame_id: str) -> MarkerArray:
    """The valid markers of a frame as one sphere list, for 3-D viewers."""
    positions = capture.markers.positions[index]
    valid = capture.markers.valid[index]
    header = _header(float(capture.frame_times[index]), frame_id)
    spheres = Marker(
        header=header,
        ns='markers',
        id=0,
        type=Marker.SPHERE_LIST,
        action=Marker.ADD,
        frame_locked=False,
        points=[Point(x=x, y=y, z=z) for x, y, z in positions[valid].tolist()],
        color=ColorRGBA(r=0.1, g=0.6, b=1.0, a=1.0),
    )
    spheres.pose.orientation.w = 1.0
    spheres.scale.x = spheres.scale.y = spheres.scale.z = MARKER_DIAMETER
    return MarkerArray(markers=[spheres])


def view_stride(point_rate: float, view_rate: float) -> int:
    """Every how many frames the 3-D view is published to stay at or under ``view_rate``."""
    if view_rate <= 0.0:
        return 0
    return max(1, math.ceil(point_rate / view_rate))
