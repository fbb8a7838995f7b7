"""Read a recording in the rosbag2 layout back as serialized messages, in log-time order."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from kinestream.core.bag.metadata import read_metadata
from kinestream.core.bag.topics import QOS_DURATIONS, TopicInfo
from kinestream.core.errors import BagError

if TYPE_CHECKING:
    from collections.abc import Collection, Iterator


@dataclass(frozen=True, slots=True)
class RawMessage:
    """One recorded message: topic, log time (ns) and serialized CDR bytes."""

    topic: str
    log_time: int
    data: bytes


@dataclass(frozen=True, slots=True)
class BagInfo:
    """What metadata.yaml says of a recording."""

    path: Path
    topics: tuple[TopicInfo, ...]
    message_counts: dict[str, int]
    files: tuple[Path, ...]
    start: int
    duration: int


def _qos(profiles: Any) -> tuple[dict[str, Any], ...]:  # noqa: ANN401 - YAML content
    if isinstance(profiles, str):  # version 8 and older store a YAML string
        profiles = yaml.safe_load(profiles) or []
    return tuple(dict(p) for p in profiles)


def bag_info(bag: Path | str) -> BagInfo:
    """The topics, message counts and files of a recording, from its metadata.yaml."""
    path = Path(bag)
    info = read_metadata(path)
    try:
        topics = tuple(
            TopicInfo(
                name=t['topic_metadata']['name'],
                type=t['topic_metadata']['type'],
                offered_qos=_qos(t['topic_metadata'].get('offered_qos_profiles', [])),
                type_hash=t['topic_metadata'].get('type_description_hash', ''),
                serialization_format=t['topic_metadata'].get('serialization_format', 'cdr'),
            )
            for t in info['topics_with_message_count']
        )
        counts = {
            t['topic_metadata']['name']: int(t['message_count'])
            for t in info['topics_with_message_count']
        }
        files = tuple(path / f for f in info['relative_file_paths'])
        start = int(info['starting_time']['nanoseconds_since_epoch'])
        duration = int(info['duration']['nanoseconds'])
    except (KeyError, TypeError) as err:
        msg = f'{path / "metadata.yaml"}: missing field {err}'
        raise BagError(msg) from err
    if info.get('storage_identifier') != 'mcap':
        storage = info.get('storage_identifier')
        msg = f'{path / "metadata.yaml"}: storage_identifier is {storage!r}, not mcap'
        raise BagError(msg)
    return BagInfo(
        path=path, topics=topics, message_counts=counts, files=files, start=start, duration=duration
    )


def qos_durations_ns(profile: dict[str, Any]) -> dict[str, int]:
    """The deadline, lifespan and lease duration of a QoS profile, ns."""
    return {
        key: int(profile[key]['sec']) * 1_000_000_000 + int(profile[key]['nsec'])
        for key in QOS_DURATIONS
        if key in profile
    }


def read_messages(
    bag: Path | str, *, topics: Collection[str] | None = None
) -> Iterator[RawMessage]:
    """Every message of a recording, file after file, each file in log-time order."""
    info = bag_info(bag)
    for file in info.files:
        try:
            with file.open('rb') as stream:
                reader = make_reader(stream)
                for _, channel, message in reader.iter_messages(topics=topics, log_time_order=True):
                    yield RawMessage(channel.topic, message.log_time, message.data)
        except (OSError, McapError) as err:
            msg = f'{file}: cannot read MCAP file: {err}'
            raise BagError(msg) from err


def header_seconds(message: Any) -> float:  # noqa: ANN401 - a decoded message with a header
    """The header stamp of a decoded (rosbags or mcap-ros2) message, s."""
    return float(message.header.stamp.sec + message.header.stamp.nanosec * 1e-9)


def read_decoded(
    bag: Path | str, *, topics: Collection[str] | None = None
) -> Iterator[tuple[str, int, Any]]:
    """(topic, log time ns, message) of every message, decoded with the bag's own schemas.

    The definitions recorded with the messages decode them, so a bag made
    with an older version of a message type still reads (its fields are the
    ones it was recorded with).
    """
    info = bag_info(bag)
    for file in info.files:
        try:
            with file.open('rb') as stream:
                reader = make_reader(stream, decoder_factories=[DecoderFactory()])
                for _, channel, message, decoded in reader.iter_decoded_messages(
                    topics=topics, log_time_order=True
                ):
                    yield channel.topic, message.log_time, decoded
        except (OSError, McapError) as err:
            msg = f'{file}: cannot read MCAP file: {err}'
            raise BagError(msg) from err
