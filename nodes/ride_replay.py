"""Ride replay node: the WINX ride along profile parameters or a sampled trajectory, as topics.

The ride is computed at start-up (:func:`kinestream.core.ride.session.ride_stream`)
and published sample by sample on its own timeline (t = 0 at the start).

Parameters: ``ride`` (the ride description, ``winx_ride.json``), ``params``
(a JSON file of profile parameters in SI; the source's optimum when empty),
``trajectory`` (sampled driven coordinates instead: a CSV file, or a ride
recording's bag directory), ``duration``
(s, 30 by default), ``period`` (sample period, s, 0.01 by default), and the
stream's ``rate``, ``loop``, ``first_frame``, ``last_frame``, ``start_paused``,
``wait_for_subscribers``, ``wait_topics``, ``wait_nodes``, ``wait_graph``, ``wait_ready``
(:class:`kinestream.nodes.streamer.StreamOptions`), ``wait_timeout``, ``exit_on_finish``.

Topics:
- ``ride/joint_states`` (sensor_msgs/JointState): theta1, theta2, s, theta4,
  theta5, theta6 (rad, m), their rates, and as effort the drive forces from
  inverse dynamics (c1, prismatic, c5, c6 on theta1, s, theta5, theta6; 0 on
  the passive theta2, theta4);
- ``ride/seat_accel`` (geometry_msgs/AccelStamped, frame ``passenger``): the
  specific force a - g on the passenger axes (m/s^2; 9.80665 in norm, 1 g,
  seated at rest) and the seat's angular acceleration (rad/s^2);
- ``ride/seat_pose`` (geometry_msgs/PoseStamped, frame ``ground``): the seat
  point and the passenger axes' orientation, for 3-D viewers;
- ``ride/replay_status`` (kinestream_msgs/ReplayStatus).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from geometry_msgs.msg import Accel, AccelStamped, Point, Pose, PoseStamped, Quaternion, Vector3
from sensor_msgs.msg import JointState

from kinestream.core.errors import KinestreamError
from kinestream.core.graph import RIDE_REPLAY, RIDE_STATES, RIDE_STATUS, SEAT_ACCEL, SEAT_POSE
from kinestream.core.ride.mechanism import COORDINATES, DRIVEN_INDEX
from kinestream.core.ride.parameters import load_winx
from kinestream.core.ride.session import read_profile, ride_stream
from kinestream.nodes.joint_messages import header, joint_state
from kinestream.nodes.qos_profiles import stream_profile
from kinestream.nodes.spin import run_nodes
from kinestream.nodes.streamer import Streamer, StreamingNode, stream_run

if TYPE_CHECKING:
    from collections.abc import Iterator

    from rclpy.publisher import Publisher

PASSENGER = 'passenger'
GROUND = 'ground'


class RideReplay(StreamingNode):
    """Publishes a ride; see the module docstring for its interface."""

    def __init__(self, **kwargs: Any) -> None:  # noqa: ANN401 - rclpy Node options
        super().__init__(RIDE_REPLAY.name, **kwargs)
        ride = str(self.declare_parameter('ride', '').value)
        params = str(self.declare_parameter('params', '').value)
        trajectory = str(self.declare_parameter('trajectory', '').value)
        duration = float(self.declare_parameter('duration', 30.0).value)
        period = float(self.declare_parameter('period', 0.01).value)
        options = self.declare_stream_options()
        if not ride:
            msg = 'parameter ride: give the ride description (winx_ride.json)'
            raise KinestreamError(msg)
        if params and trajectory:
            msg = 'parameters params and trajectory: give one, not both'
            raise KinestreamError(msg)
        winx = load_winx(Path(ride))
        profile = read_profile(Path(params), winx.optimum) if params else winx.optimum
        self.stream = ride_stream(
            winx,
            duration=duration,
            period=period,
            profile=None if trajectory else profile,
            trajectory=Path(trajectory) if trajectory else None,
        )
        qos = stream_profile(options.rate)
        self._states = self.create_publisher(JointState, RIDE_STATES.relative, qos)
        self._accel = self.create_publisher(AccelStamped, SEAT_ACCEL.relative, qos)
        self._pose = self.create_publisher(PoseStamped, SEAT_POSE.relative, qos)
        self.streamer = Streamer(
            self,
            source=trajectory or params or f'{ride} (optimum)',
            times=self.stream.times.tolist(),
            emit=self._sample,
            publishers=[self._states, self._accel, self._pose],
            options=options,
            status_topic=RIDE_STATUS.relative,
        )
        source = trajectory or f'profile {profile.vector.round(6).tolist()}'
        self.get_logger().info(
            f'ride: {len(self.stream.times)} samples every {period:g} s from {source}; '
            f'rate {options.rate:g}'
        )
        self.streamer.start()

    def _sample(self, index: int) -> Iterator[tuple[Publisher[Any], Any]]:
        stream = self.stream
        t = float(stream.times[index])
        effort = np.zeros(len(COORDINATES))  # the passive theta2, theta4 carry no drive
        effort[list(DRIVEN_INDEX)] = stream.drives[index]
        yield (
            self._states,
            joint_state(
                t,
                GROUND,
                COORDINATES,
                position=stream.q[index],
                velocity=stream.v[index],
                effort=effort,
            ),
        )
        linear, angular = stream.force[index], stream.angular_acceleration[index]
        yield (
            self._accel,
            AccelStamped(
                header=header(t, PASSENGER),
                accel=Accel(
                    linear=Vector3(x=linear[0], y=linear[1], z=linear[2]),
                    angular=Vector3(x=angular[0], y=angular[1], z=angular[2]),
                ),
            ),
        )
        position, orientation = stream.position[index], stream.orientation[index]
        yield (
            self._pose,
            PoseStamped(
                header=header(t, GROUND),
                pose=Pose(
                    position=Point(x=position[0], y=position[1], z=position[2]),
                    orientation=Quaternion(
                        x=orientation[0], y=orientation[1], z=orientation[2], w=orientation[3]
                    ),
                ),
            ),
        )


RUN = stream_run(RideReplay, RIDE_REPLAY.name)


def main(args: list[str] | None = None) -> int:
    """Run the ride replay until shut down; 1 on a bad file or parameter."""
    return run_nodes([RUN], args)


if __name__ == '__main__':
    sys.exit(main())
