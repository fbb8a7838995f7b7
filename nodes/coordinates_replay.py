"""Coordinate replay node: an OpenSim coordinates file (.mot/.sto) as kinematics topics.

The coordinates are smoothed and differentiated as OpenSim's inverse dynamics
tool does (``cutoff`` Hz, 6 by default; 0 for none), then published frame by
frame on the file's timeline, so that inverse dynamics can run from OpenSim's
IK results. With ``grf`` (a ground-reaction .mot), the plates are published
too, each frame carrying the GRF samples of its interval; with ``loads`` (an
ExternalLoads .xml, whose datafile stands for ``grf`` when that is empty),
one plate per ExternalForce, with the columns its identifiers choose.

Parameters: ``file``, ``model`` (.osim: coordinate names and which are
angles), ``grf``, ``loads``, ``cutoff``, ``rate``, ``loop``, ``first_frame``,
``last_frame``, ``start_paused``, ``frame_id`` (default ``ground``),
``wait_for_subscribers``, ``wait_topics``, ``wait_nodes``, ``wait_graph``, ``wait_ready``
(:class:`kinestream.nodes.streamer.StreamOptions`), ``wait_timeout``, ``exit_on_finish``.

Topics: ``kinematics/joint_states`` (sensor_msgs/JointState),
``kinematics/joint_kinematics`` (kinestream_msgs/JointKinematics),
``mocap/force_plates`` (with ``grf``), ``kinematics/replay_status``.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from sensor_msgs.msg import JointState

from kinestream.core.capture.messages import force_plate_frame
from kinestream.core.capture.opensim_files import grf_force_plates, read_table
from kinestream.core.capture.records import Capture, Markers
from kinestream.core.errors import KinestreamError
from kinestream.core.gait.id_tool import smoothed_trajectory
from kinestream.core.graph import COORDINATES_REPLAY, KINEMATICS, KINEMATICS_STATUS, PLATES, STATES
from kinestream.core.model.external_loads import (
    external_force_plates,
    load_samples,
    read_external_loads,
)
from kinestream.core.model.multibody import build_multibody
from kinestream.core.model.osim import read_osim
from kinestream.nodes.joint_messages import joint_kinematics, joint_state
from kinestream.nodes.qos_profiles import stream_profile
from kinestream.nodes.spin import run_nodes
from kinestream.nodes.streamer import (
    Streamer,
    StreamingNode,
    stream_run,
)
from kinestream_msgs.msg import ForcePlateFrame, JointKinematics

if TYPE_CHECKING:
    from collections.abc import Iterator

    from rclpy.publisher import Publisher


class CoordinateReplay(StreamingNode):
    """Publishes a coordinates file; see the module docstring for its interface."""

    def __init__(self, **kwargs: Any) -> None:  # noqa: ANN401 - rclpy Node options
        super().__init__(COORDINATES_REPLAY.name, **kwargs)
        file = str(self.declare_parameter('file', '').value)
        model = str(self.declare_parameter('model', '').value)
        grf = str(self.declare_parameter('grf', '').value)
        loads = str(self.declare_parameter('loads', '').value)
        cutoff = float(self.declare_parameter('cutoff', 6.0).value)
        options = self.declare_stream_options()
        self._frame_id = str(self.declare_parameter('frame_id', 'ground').value)
        if not file or not model:
            msg = 'parameters file and model: give a coordinates .mot/.sto and its .osim model'
            raise KinestreamError(msg)
        self.multibody = build_multibody(read_osim(model))
        table = read_table(file)
        trajectory = smoothed_trajectory(self.multibody, table, cutoff=cutoff or None)
        pad = (len(trajectory.times) - len(table.times)) // 2
        span = slice(pad, pad + len(table.times))
        self.times = trajectory.times[span]
        self.q, self.u, self.udot = trajectory.q[span], trajectory.u[span], trajectory.udot[span]
        if not np.isfinite(self.q).all():
            msg = f'{file}: NaN or infinite coordinates'
            raise KinestreamError(msg)
        qos = stream_profile(options.rate)
        self._states = self.create_publisher(JointState, STATES.relative, qos)
        self._kinematics = self.create_publisher(JointKinematics, KINEMATICS.relative, qos)
        self._capture: Capture | None = None
        self._plates = None
        if grf or loads:
            self._capture = Capture(
                source=Path(grf or loads),
                point_rate=1.0 / float(np.median(np.diff(self.times))),
                first_frame=0,
                frame_times=self.times,
                markers=Markers(
                    labels=(),
                    positions=np.zeros((len(self.times), 0, 3)),
                    residuals=np.zeros((len(self.times), 0)),
                ),
                force_plates=external_force_plates(
                    load_samples(read_external_loads(loads), read_table(grf) if grf else None),
                    self.times,
                    source=loads,
                )
                if loads
                else grf_force_plates(read_table(grf), self.times),
                analogs=None,
            )
            self._plates = self.create_publisher(ForcePlateFrame, PLATES.relative, qos)
        publishers: list[Publisher[Any]] = [self._states, self._kinematics]
        if self._plates is not None:
            publishers.append(self._plates)
        self.streamer = Streamer(
            self,
            source=file,
            times=self.times.tolist(),
            emit=self._frame,
            publishers=publishers,
            options=options,
            status_topic=KINEMATICS_STATUS.relative,
        )
        self.get_logger().info(
            f'{file}: {len(self.times)} frames of {self.multibody.nq} coordinates'
            f'{", with ground reactions" if self._plates else ""}; rate {options.rate:g}'
        )
        self.streamer.start()

    def _frame(self, index: int) -> Iterator[tuple[Publisher[Any], Any]]:
        t = float(self.times[index])
        names = self.multibody.coordinates
        if self._plates is not None and self._capture is not None:
            yield self._plates, force_plate_frame(self._capture, index, self._frame_id)
        yield (
            self._states,
            joint_state(t, self._frame_id, names, position=self.q[index], velocity=self.u[index]),
        )
        yield (
            self._kinematics,
            joint_kinematics(
                t, self._frame_id, names, (self.q[index], self.u[index], self.udot[index])
            ),
        )


RUN = stream_run(CoordinateReplay, COORDINATES_REPLAY.name)


def main(args: list[str] | None = None) -> int:
    """Run the coordinate replay until shut down; 1 on a bad file or parameter."""
    return run_nodes([RUN], args)


if __name__ == '__main__':
    sys.exit(main())
