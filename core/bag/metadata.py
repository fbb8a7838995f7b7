"""The rosbag2 ``metadata.yaml`` of a recording (format version 9, MCAP storage)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import yaml

from kinestream.core.errors import BagError

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

    from kinestream.core.bag.topics import FileStats, TopicInfo

METADATA = 'metadata.yaml'
VERSION = 9
ROS_DISTRO = 'kilted'


def metadata(topics: Sequence[TopicInfo], files: Sequence[FileStats]) -> dict[str, Any]:
    """The metadata of a recording made of ``files``, in their order."""
    counted = [f for f in files if f.count]
    start = min((f.start for f in counted), default=0)
    end = max((f.end for f in counted), default=0)
    totals: dict[str, int] = {}
    for stats in files:
        for topic, count in stats.topic_counts.items():
            totals[topic] = totals.get(topic, 0) + count
    return {
        'rosbag2_bagfile_information': {
            'version': VERSION,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': end - start},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': sum(f.count for f in files),
            'topics_with_message_count': [
                {
                    'topic_metadata': {
                        'name': t.name,
                        'type': t.type,
                        'serialization_format': t.serialization_format,
                        'offered_qos_profiles': list(t.offered_qos),
                        'type_description_hash': t.type_hash,
                    },
                    'message_count': totals.get(t.name, 0),
                }
                for t in topics
            ],
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [f.path for f in files],
            'files': [
                {
                    'path': f.path,
                    'starting_time': {'nanoseconds_since_epoch': f.start},
                    'duration': {'nanoseconds': f.end - f.start},
                    'message_count': f.count,
                }
                for f in files
            ],
            'custom_data': {},
            'ros_distro': ROS_DISTRO,
        }
    }


def write_metadata(bag: Path, data: dict[str, Any]) -> Path:
    """Write ``metadata.yaml`` into a bag directory; never overwrites one."""
    path = bag / METADATA
    try:
        with path.open('x', encoding='utf-8') as stream:
            yaml.safe_dump(data, stream, sort_keys=False)
    except FileExistsError as err:
        msg = f'{path}: exists already; a recording is never overwritten'
        raise BagError(msg) from err
    return path


def read_metadata(bag: Path) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping of a bag directory."""
    path = bag / METADATA
    try:
        with path.open(encoding='utf-8') as stream:
            data = yaml.safe_load(stream)
        info: dict[str, Any] = data['rosbag2_bagfile_information']
    except FileNotFoundError as err:
        msg = (
            f'{path}: no metadata; if the recorder was killed, '
            'rebuild it with kinestream-bag-reindex'
        )
        raise BagError(msg) from err
    except (yaml.YAMLError, KeyError, TypeError) as err:
        msg = f'{path}: not a rosbag2 metadata file: {err}'
        raise BagError(msg) from err
    return info
