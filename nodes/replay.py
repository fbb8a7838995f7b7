"""Replay node: a motion capture (C3D, or .trc with a GRF .mot) as topics, on its own timeline.

Parameters: ``file``, ``grf`` (.mot for a .trc), ``loads`` (an ExternalLoads
.xml for a .trc: one plate per ExternalForce, its columns chosen by the
force's identifiers; its datafile when ``grf`` is empty), ``rate`` (1.0 real time, 0 as
fast as the subscribers take it without loss), ``loop``, ``first_frame``,
``last_frame`` (-1 the end; 0-based indices into the file's frames), ``repeat``
(passes of the range before finishing),
``start_paused``, ``frame_id``, ``wait_for_subscribers``, ``wait_topics`` (the topics
whose subscribers are waited for; default all), ``wait_nodes``, ``wait_graph``,
``wait_ready`` (:class:`kinestream.nodes.streamer.StreamOptions`), ``wait_timeout`` (s),
``viz_rate`` (Hz of /mocap/markers_viz, 0 off), ``preload_mb`` (serialize
every frame at load when they fit in this many MB), ``exit_on_finish`` (exit once
the last frame is published and acknowledged).

Topics (see msgs/README.md): ``mocap/markers``, ``mocap/force_plates`` (when
the capture has plates), ``mocap/analogs`` (when it has analog channels),
``mocap/rotations`` (when it has segment poses), ``mocap/events`` (when it has
events: each with the first frame at its time or after it, stamped with its
own time), ``mocap/markers_viz``, ``mocap/replay_status``. Services:
``~/pause``, ``~/resume``, ``~/seek``.
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, Any

from visualization_msgs.msg import MarkerArray

from kinestream.core.capture.files import read_capture
from kinestream.core.capture.messages import (
    analog_frame,
    capture_event,
    event_frames,
    force_plate_frame,
    marker_frame,
    markers_view,
    rotation_frame,
    view_stride,
)
from kinestream.core.errors import KinestreamError
from kinestream.core.graph import (
    ANALOGS,
    EVENTS,
    MARKERS,
    MARKERS_VIZ,
    MOCAP_REPLAY,
    MOCAP_STATUS,
    PLATES,
    ROTATIONS,
)
from kinestream.nodes.qos_profiles import stream_profile
from kinestream.nodes.spin import run_nodes
from kinestream.nodes.streamer import (
    Streamer,
    StreamingNode,
    step_range,
    stream_run,
)
from kinestream_msgs.msg import (
    AnalogFrame,
    CaptureEvent,
    ForcePlateFrame,
    MarkerFrame,
    RotationFrame,
)

if TYPE_CHECKING:
    from collections.abc import Iterable, Iterator, Sequence

    from rclpy.publisher import Publisher

    from kinestream.core.capture.records import Capture


class CaptureReplay(StreamingNode):
    """Publishes a capture frame by frame; see the module docstring for its interface."""

    def __init__(self, **kwargs: Any) -> None:  # noqa: ANN401 - rclpy Node options
        super().__init__(MOCAP_REPLAY.name, **kwargs)
        file = str(self.declare_parameter('file', '').value)
        grf = str(self.declare_parameter('grf', '').value)
        loads = str(self.declare_parameter('loads', '').value)
        options = self.declare_stream_options()
        self._frame_id = str(self.declare_parameter('frame_id', 'lab').value)
        viz_rate = float(self.declare_parameter('viz_rate', 30.0).value)
        preload = float(self.declare_parameter('preload_mb', 256.0).value) * 1e6
        if not file:
            msg = 'parameter file: empty; give a .c3d or .trc file'
            raise KinestreamError(msg)
        self.capture = read_capture(file, grf=grf or None, loads=loads or None)
        qos = stream_profile(options.rate)
        capture = self.capture
        self._markers = self.create_publisher(MarkerFrame, MARKERS.relative, qos)
        self._plates = (
            self.create_publisher(ForcePlateFrame, PLATES.relative, qos)
            if capture.force_plates is not None
            else None
        )
        self._analogs = (
            self.create_publisher(AnalogFrame, ANALOGS.relative, qos)
            if capture.analogs is not None
            else None
        )
        self._rotations = (
            self.create_publisher(RotationFrame, ROTATIONS.relative, qos)
            if capture.rotations is not None
            else None
        )
        self._events = (
            self.create_publisher(CaptureEvent, EVENTS.relative, qos)
            if capture.events is not None
            else None
        )
        # the events of each frame, in time order
        self._frame_events: dict[int, list[int]] = {}
        for event, frame in enumerate(event_frames(capture).tolist()):
            self._frame_events.setdefault(frame, []).append(event)
        self._stride = view_stride(capture.point_rate, viz_rate)
        self._viz = (
            self.create_publisher(MarkerArray, MARKERS_VIZ.relative, qos) if self._stride else None
        )
        publishers: Sequence[Publisher[Any]] = [
            p
            for p in (
                self._markers,
                self._plates,
                self._analogs,
                self._rotations,
                self._events,
                self._viz,
            )
            if p is not None
        ]
        self._preloaded = self._preload(options.first, options.last, preload)
        self.streamer = Streamer(
            self,
            source=str(capture.source),
            times=capture.frame_times.tolist(),
            emit=self._emit,
            publishers=publishers,
            options=options,
            status_topic=MOCAP_STATUS.relative,
        )
        self.get_logger().info(
            f'{capture.source}: {capture.n_frames} frames at {capture.point_rate:g} Hz, '
            f'{len(capture.markers.labels)} markers, '
            f'{len(capture.force_plates.plates) if capture.force_plates else 0} force plates, '
            f'{len(capture.analogs.labels) if capture.analogs else 0} analog channels, '
            f'{len(capture.rotations.labels) if capture.rotations else 0} segment poses, '
            f'{len(capture.events.times) if capture.events else 0} events; '
            f'rate {options.rate:g}; '
            f'{"pre-serialized" if self._preloaded else "serialized while streaming"}'
        )
        self.streamer.start()

    def _preload(
        self, first: int, last: int, budget: float
    ) -> dict[int, list[tuple[Publisher[Any], bytes]]]:
        """Serialize the frames to replay now if they fit in ``budget`` bytes, else none.

        Messages are immutable, so serializing them once at load lets a rate-0
        replay publish at the rate of the middleware. Either way one frame is
        serialized here, so that message types are parsed before streaming.
        """
        first, end = step_range(self.capture.n_frames, first, last)
        sample = list(self._frame(first))
        size = sum(len(data) for _, data in sample) * (end - first + 1)
        if size > budget:
            return {}
        return {i: list(self._frame(i)) for i in range(first, end + 1)}

    def _emit(self, index: int) -> Iterable[tuple[Publisher[Any], bytes]]:
        return self._preloaded.get(index) or self._frame(index)

    def _frame(self, index: int) -> Iterator[tuple[Publisher[Any], bytes]]:
        capture: Capture = self.capture
        yield self._markers, marker_frame(capture, index, self._frame_id)
        if self._plates is not None:
            yield self._plates, force_plate_frame(capture, index, self._frame_id)
        if self._analogs is not None:
            yield self._analogs, analog_frame(capture, index, self._frame_id)
        if self._rotations is not None:
            yield self._rotations, rotation_frame(capture, index, self._frame_id)
        if self._events is not None:
            for event in self._frame_events.get(index, ()):
                yield self._events, capture_event(capture, event, self._frame_id)
        if self._viz is not None and index % self._stride == 0:
            yield self._viz, markers_view(capture, index, self._frame_id)


RUN = stream_run(CaptureReplay, MOCAP_REPLAY.name)


def main(args: list[str] | None = None) -> int:
    """Run the replay node until shut down; 1 on a bad capture file or parameter."""
    return run_nodes([RUN], args)


if __name__ == '__main__':
    sys.exit(main())
