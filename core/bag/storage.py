"""One MCAP file of a recording, read however the MCAP format allowed it to be written.

The summary section is optional, and so are the schemas, channels,
statistics and chunk indexes in it; schemas and channels may sit inside
chunks or outside them. A file whose summary holds everything needed to find
its messages (statistics that count every message, chunk indexes, every
counted channel with its schema) is read through that index, chunk by chunk;
any other file is read record by record from its start. Either way the
messages come in log-time order, ties in file order, as mcap's own readers
give them.

A file that does not start with the MCAP magic is refused as not MCAP; one
that starts with it but does not end with it was cut off (its recorder
killed, a copy interrupted) and is refused with the command that recovers
what it holds (:mod:`kinestream.core.bag.recover`).
"""

from __future__ import annotations

import io
import struct
from dataclasses import dataclass
from typing import IO, TYPE_CHECKING

import yaml
import zstandard
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader

from kinestream.core.bag.metadata import METADATA
from kinestream.core.bag.topics import FileStats, TopicInfo
from kinestream.core.errors import BagError

if TYPE_CHECKING:
    from collections.abc import Collection, Iterator
    from pathlib import Path

    from mcap.reader import McapReader
    from mcap.summary import Summary

MAGIC = b'\x89MCAP0\r\n'
#: What mcap and its decompressors raise on a record they cannot read.
READ_ERRORS = (McapError, OSError, ValueError, EOFError, struct.error, RuntimeError)
DECOMPRESS_ERRORS = (zstandard.ZstdError,)

#: A message with the schema (None: schemaless) and channel it was written on, as mcap gives them.
Entry = tuple[Schema | None, Channel, Message]


@dataclass(frozen=True, slots=True)
class FileContent:
    """What one MCAP file holds: a topic per channel, and its message statistics."""

    topics: tuple[TopicInfo, ...]
    stats: FileStats


def truncated_error(path: Path) -> BagError:
    """The error for an MCAP file that ends before its footer, with the command that recovers it."""
    bag = path.parent
    first = f' (move {bag / METADATA} away first)' if (bag / METADATA).exists() else ''
    msg = (
        f'{path}: truncated: the file ends before its MCAP footer and summary, as when the '
        f'recorder is killed; `kinestream-bag-reindex {bag}` recovers the messages it holds{first}'
    )
    return BagError(msg)


def is_truncated(path: Path) -> bool:
    """Whether an MCAP file was cut off: it starts as MCAP but does not end with the magic.

    Raises:
        BagError: the file cannot be read, or is not an MCAP file.

    """
    try:
        with path.open('rb') as stream:
            head = stream.read(len(MAGIC))
            size = stream.seek(0, io.SEEK_END)
            stream.seek(max(size - len(MAGIC), 0))
            tail = stream.read()
    except OSError as err:
        msg = f'{path}: cannot read: {err.strerror}'
        raise BagError(msg) from err
    if head != MAGIC[: len(head)]:
        msg = f'{path}: not an MCAP file (it starts with {head!r}, not the MCAP magic)'
        raise BagError(msg)
    return size < 2 * len(MAGIC) or tail != MAGIC


def topic_info(path: Path, channel: Channel, schema: Schema | None) -> TopicInfo:
    """The recorded topic of an MCAP channel (rosbag2's channel metadata: QoS, type hash).

    Raises:
        BagError: the channel's ``offered_qos_profiles`` is not a YAML list of profiles.

    """
    text = channel.metadata.get('offered_qos_profiles', '')
    try:
        qos = yaml.safe_load(text) if text else []
    except yaml.YAMLError as err:
        msg = f'{path}: channel {channel.topic}: offered_qos_profiles is not YAML: {err}'
        raise BagError(msg) from err
    if not isinstance(qos, list) or not all(isinstance(q, dict) for q in qos):
        msg = f'{path}: channel {channel.topic}: offered_qos_profiles is not a list of profiles'
        raise BagError(msg)
    return TopicInfo(
        name=channel.topic,
        type=schema.name if schema is not None else '',
        offered_qos=tuple(qos),
        type_hash=channel.metadata.get('topic_type_hash', ''),
        serialization_format=channel.message_encoding,
    )


def _unreadable(path: Path, err: Exception) -> BagError:
    return BagError(f'{path}: cannot read MCAP file: {err or type(err).__name__}')


def _checked(path: Path) -> None:
    if is_truncated(path):
        raise truncated_error(path)


def _summary(path: Path, reader: McapReader) -> Summary | None:
    """The file's summary when it is complete (see the module docstring), else None."""
    try:
        summary = reader.get_summary()
    except (*READ_ERRORS, *DECOMPRESS_ERRORS) as err:
        raise _unreadable(path, err) from err
    if summary is None or summary.statistics is None:
        return None
    counts = summary.statistics.channel_message_counts
    complete = (
        sum(counts.values()) == summary.statistics.message_count
        and all(c in summary.channels for c in counts)
        and all(
            c.schema_id == 0 or c.schema_id in summary.schemas for c in summary.channels.values()
        )
    )
    return summary if complete else None


class _Scan:
    """The records of a file from its start: schemas and channels as they come, messages."""

    def __init__(self, path: Path, stream: IO[bytes]) -> None:
        self.path = path
        self.stream = stream
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}

    def schema(self, channel: Channel) -> Schema | None:
        if channel.schema_id == 0:
            return None
        if channel.schema_id not in self.schemas:
            msg = (
                f'{self.path}: channel {channel.topic} has schema {channel.schema_id}, '
                'which the file does not define before its messages'
            )
            raise BagError(msg)
        return self.schemas[channel.schema_id]

    def messages(self) -> Iterator[Entry]:
        """Every message in file order (channels and schemas are collected on the way)."""
        self.stream.seek(0)
        try:
            for record in StreamReader(self.stream, skip_magic=False).records:
                if isinstance(record, Schema):
                    self.schemas[record.id] = record
                elif isinstance(record, Channel):
                    self.channels[record.id] = record
                elif isinstance(record, Message):
                    channel = self.channels.get(record.channel_id)
                    if channel is None:
                        msg = (
                            f'{self.path}: a message on channel {record.channel_id}, '
                            'which the file does not define before it'
                        )
                        raise BagError(msg)
                    yield self.schema(channel), channel, record
        except (*READ_ERRORS, *DECOMPRESS_ERRORS) as err:
            raise _unreadable(self.path, err) from err


def file_content(path: Path) -> FileContent:
    """The topics and message statistics of one MCAP file, from its summary or its records.

    Raises:
        BagError: the file is missing, not MCAP, truncated or unreadable.

    """
    _checked(path)
    with path.open('rb') as stream:
        summary = _summary(path, make_reader(stream))
        if summary is not None:
            assert summary.statistics is not None  # a complete summary has them
            statistics = summary.statistics
            stats = FileStats(
                path=path.name,
                start=statistics.message_start_time,
                end=statistics.message_end_time,
                count=statistics.message_count,
            )
            for cid, n in statistics.channel_message_counts.items():
                topic = summary.channels[cid].topic
                stats.topic_counts[topic] = stats.topic_counts.get(topic, 0) + n
            channels = summary.channels.values()
            schemas = summary.schemas
        else:
            scan = _Scan(path, stream)
            stats = FileStats(path=path.name)
            for _, channel, message in scan.messages():
                stats.add(channel.topic, message.log_time)
            channels = scan.channels.values()
            schemas = scan.schemas
    topics: dict[str, TopicInfo] = {}
    for channel in channels:
        schema = schemas.get(channel.schema_id) if channel.schema_id else None
        topics.setdefault(channel.topic, topic_info(path, channel, schema))
    return FileContent(topics=tuple(topics.values()), stats=stats)


def read_file(path: Path, *, topics: Collection[str] | None = None) -> Iterator[Entry]:
    """The messages of one MCAP file (on ``topics`` only, if given), in log-time order.

    Raises:
        BagError: the file is missing, not MCAP, truncated or unreadable.

    """
    _checked(path)
    with path.open('rb') as stream:
        reader = make_reader(stream)
        summary = _summary(path, reader)
        if summary is not None and summary.statistics is not None:
            if not summary.statistics.message_count:
                return
            if summary.chunk_indexes:
                try:
                    yield from reader.iter_messages(topics=topics, log_time_order=True)
                except (*READ_ERRORS, *DECOMPRESS_ERRORS) as err:
                    raise _unreadable(path, err) from err
                return
        entries = [
            entry
            for entry in _Scan(path, stream).messages()
            if topics is None or entry[1].topic in topics
        ]
        entries.sort(key=lambda entry: entry[2].log_time)  # stable: ties stay in file order
        yield from entries
