"""Records that describe a recording: topics with their QoS, files with their statistics."""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from typing import Any

import yaml

QosDict = dict[str, Any]

#: Duration fields of a QoS profile that rosbag2 writes as {sec, nsec}.
QOS_DURATIONS = ('deadline', 'lifespan', 'liveliness_lease_duration')


@dataclass(frozen=True, slots=True)
class TopicInfo:
    """A recorded topic.

    Attributes:
        name: topic name.
        type: message type, ``package/msg/Type``.
        offered_qos: QoS profiles offered by its publishers, in rosbag2's v9
            metadata form (history, depth, reliability, durability, deadline,
            lifespan, liveliness, liveliness_lease_duration,
            avoid_ros_namespace_conventions).
        type_hash: the type description hash (``RIHS01_...``), '' if unknown.
        serialization_format: ``cdr``.

    """

    name: str
    type: str
    offered_qos: tuple[QosDict, ...] = ()
    type_hash: str = ''
    serialization_format: str = 'cdr'

    def qos_yaml(self) -> str:
        """The offered QoS profiles as the YAML string rosbag2 stores in MCAP channel metadata."""
        return str(yaml.safe_dump(list(self.offered_qos), sort_keys=False))


@dataclass(slots=True)
class FileStats:
    """Statistics of one storage file of a recording (log times in ns)."""

    path: str
    start: int = 0
    end: int = 0
    count: int = 0
    topic_counts: dict[str, int] = field(default_factory=dict)

    def add(self, topic: str, log_time: int) -> None:
        """Count one message."""
        if self.count == 0 or log_time < self.start:
            self.start = log_time
        self.end = max(self.end, log_time)
        self.count += 1
        self.topic_counts[topic] = self.topic_counts.get(topic, 0) + 1


def header_stamp_ns(data: bytes | memoryview) -> int:
    """Stamp, ns, of a CDR-serialized message whose first field is a std_msgs/Header."""
    little = data[1] & 1
    sec, nanosec = struct.unpack_from('<iI' if little else '>iI', data, 4)
    return int(sec) * 1_000_000_000 + int(nanosec)


def first_element_stamp_ns(data: bytes | memoryview) -> int | None:
    """Stamp, ns, of the first element of a CDR message's leading sequence of stamped messages.

    For a message that starts with a sequence whose elements start with a
    std_msgs/Header (a visualization_msgs/MarkerArray: its first marker's
    stamp); None when the sequence is empty.
    """
    little = data[1] & 1
    (count,) = struct.unpack_from('<I' if little else '>I', data, 4)
    if not count:
        return None
    # the element follows its 4-byte count: its header's stamp is 4-aligned there
    sec, nanosec = struct.unpack_from('<iI' if little else '>iI', data, 8)
    return int(sec) * 1_000_000_000 + int(nanosec)
