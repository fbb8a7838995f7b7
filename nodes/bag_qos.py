"""QoS profiles as rosbag2 writes them in metadata (v9 dicts), to and from rclpy."""

from __future__ import annotations

from typing import TYPE_CHECKING

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from kinestream.core.bag.reader import qos_durations_ns

if TYPE_CHECKING:
    from kinestream.core.bag.topics import QosDict

NS = 1_000_000_000


def _duration(value: Duration) -> dict[str, int]:
    ns = value.nanoseconds
    return {'sec': ns // NS, 'nsec': ns % NS}


def qos_to_dict(profile: QoSProfile) -> QosDict:
    """A QoS profile in rosbag2's metadata form."""
    return {
        'history': profile.history.name.lower(),
        'depth': int(profile.depth),
        'reliability': profile.reliability.name.lower(),
        'durability': profile.durability.name.lower(),
        'deadline': _duration(profile.deadline),
        'lifespan': _duration(profile.lifespan),
        'liveliness': profile.liveliness.name.lower(),
        'liveliness_lease_duration': _duration(profile.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': bool(profile.avoid_ros_namespace_conventions),
    }


def qos_from_dict(profile: QosDict) -> QoSProfile:
    """An rclpy QoS profile from rosbag2's metadata form."""
    durations = qos_durations_ns(profile)
    kwargs = {
        key: Duration(nanoseconds=value)
        for key, value in durations.items()
        if 0 < value < 2**63 - 1
    }
    return QoSProfile(
        history=HistoryPolicy[str(profile.get('history', 'keep_last')).upper()],
        depth=int(profile.get('depth', 10)) or 10,
        reliability=ReliabilityPolicy[str(profile.get('reliability', 'reliable')).upper()],
        durability=DurabilityPolicy[str(profile.get('durability', 'volatile')).upper()],
        liveliness=LivelinessPolicy[str(profile.get('liveliness', 'automatic')).upper()],
        avoid_ros_namespace_conventions=bool(profile.get('avoid_ros_namespace_conventions', False)),
        **kwargs,
    )
