"""Read a recording in the rosbag2 layout back as serialized messages, in log-time order.

A recording is a bag directory (its metadata.yaml lists its MCAP files) or a
single MCAP file, read as a bag of that one file whose topics and counts come
from the file itself, as ``ros2 bag info FILE.mcap`` reads one.
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml
from mcap.exceptions import McapError
from mcap.records import Schema
from mcap_ros2._vendor.rosidl_adapter.parser import InvalidSpecification, InvalidValue
from mcap_ros2.decoder import DecoderFactory

from kinestream.core.bag.metadata import read_metadata
from kinestream.core.bag.msgdefs import SERVICE_EVENT, service_event_definition
from kinestream.core.bag.storage import file_content, read_file
from kinestream.core.bag.topics import QOS_DURATIONS, TopicInfo
from kinestream.core.errors import BagError

if TYPE_CHECKING:
    from collections.abc import Callable, Collection, Iterator

    from mcap.records import Channel


#: A field (or constant) of type char in a ros2msg definition, array or not.
CHAR_FIELD = re.compile(r'^(\s*)char(?=[\[\s])', re.MULTILINE)


@dataclass(frozen=True, slots=True)
class RawMessage:
    """One recorded message: topic, log and publish times (ns) and serialized CDR bytes."""

    topic: str
    log_time: int
    data: bytes
    publish_time: int


@dataclass(frozen=True, slots=True)
class BagInfo:
    """What metadata.yaml (or a single MCAP file) says of a recording."""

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


def _file_info(path: Path) -> BagInfo:
    content = file_content(path)
    stats = content.stats
    return BagInfo(
        path=path,
        topics=content.topics,
        message_counts={t.name: stats.topic_counts.get(t.name, 0) for t in content.topics},
        files=(path,),
        start=stats.start,
        duration=stats.end - stats.start,
    )


def bag_info(bag: Path | str) -> BagInfo:
    """The topics, message counts and files of a recording, from its metadata.yaml.

    Raises:
        BagError: no metadata.yaml (or an unreadable one) in a directory, or a
            single file that is not a complete MCAP file.

    """
    path = Path(bag)
    if path.is_file() or path.suffix.lower() == '.mcap':
        return _file_info(path)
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
    for file in bag_info(bag).files:
        for _, channel, message in read_file(file, topics=topics):
            yield RawMessage(channel.topic, message.log_time, message.data, message.publish_time)


def _decoder(file: Path, channel: Channel, schema: Schema | None) -> Callable[[bytes], Any]:
    """The decoder of a channel's messages, from the schema recorded with them.

    A service event (``pkg/srv/Name_Event``) is decoded as the event message
    that rosbag2 recorded (see :func:`~kinestream.core.bag.msgdefs.service_event_definition`).
    """
    where = f'{file}: {channel.topic}'
    # rosbag2 marks the schema of a service event without message dependencies 'unknown'
    event = SERVICE_EVENT.match(schema.name) if schema is not None else None
    encodings = ('ros2msg', 'unknown') if event else ('ros2msg',)
    if channel.message_encoding != 'cdr' or schema is None or schema.encoding not in encodings:
        found = f'a {schema.encoding!r} schema' if schema is not None else 'no schema'
        msg = (
            f'{where}: messages encoded as {channel.message_encoding!r} with {found}; '
            'only CDR messages with ros2msg schemas decode'
        )
        raise BagError(msg)
    type_name = schema.name
    try:
        name, text = schema.name, schema.data.decode()
        if event:
            name, text = service_event_definition(event, text)
        # ROS 2's char is an unsigned byte (rosidl: unsigned char); mcap-ros2 would read it signed
        text = CHAR_FIELD.sub(r'\1uint8', text)
        schema = Schema(id=schema.id, name=name, encoding='ros2msg', data=text.encode())
        decoder = DecoderFactory().decoder_for(channel.message_encoding, schema)
    except BagError as err:
        msg = f'{where}: {err}'
        raise BagError(msg) from err
    except (McapError, InvalidSpecification, InvalidValue, ValueError, NotImplementedError) as err:
        # the vendored rosidl parser raises its own errors on a definition it cannot parse
        msg = f'{where}: the recorded definition of {type_name} does not parse: {err}'
        raise BagError(msg) from err
    assert decoder is not None  # CDR with a ros2msg schema, checked above
    return decoder


def read_decoded(
    bag: Path | str, *, topics: Collection[str] | None = None
) -> Iterator[tuple[str, int, Any]]:
    """(topic, log time ns, message) of every message, decoded with the bag's own schemas.

    The definitions recorded with the messages decode them, so a bag made
    with an older version of a message type still reads (its fields are the
    ones it was recorded with).

    Raises:
        BagError: a file cannot be read, or a topic's messages cannot be
            decoded (not CDR, no ros2msg schema, a definition that does not
            parse, or data that does not match it).

    """
    for file in bag_info(bag).files:
        decoders: dict[int, Callable[[bytes], Any]] = {}
        for schema, channel, message in read_file(file, topics=topics):
            decode = decoders.get(channel.id)
            if decode is None:
                decode = decoders[channel.id] = _decoder(file, channel, schema)
            try:
                decoded = decode(message.data)
            except (McapError, ValueError, struct.error, IndexError, NotImplementedError) as err:
                msg = (
                    f'{file}: {channel.topic}: the message logged at {message.log_time} ns '
                    f'does not decode with the definition recorded with it: {err}'
                )
                raise BagError(msg) from err
            yield channel.topic, message.log_time, decoded
