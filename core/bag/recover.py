"""Recover a recording whose recorder died: repair its MCAP files, rebuild metadata.yaml.

An MCAP file without its summary and footer (the recorder was killed) is read
record by record up to its last complete chunk; those records (schemas,
channels, messages, metadata and attachments) are written to a complete file
that takes the original name, and the original is kept beside it as
``<name>.truncated``. Complete files are left as they are, whatever the MCAP
format let their writer leave out (summary, indexes, statistics). A file
that is not MCAP is refused, and nothing is written. metadata.yaml is then
rebuilt from the files themselves, like ``ros2 bag reindex`` does.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path

from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from kinestream.core.bag.metadata import METADATA, metadata, write_metadata
from kinestream.core.bag.storage import (
    DECOMPRESS_ERRORS,
    READ_ERRORS,
    FileContent,
    file_content,
    is_truncated,
    topic_info,
)
from kinestream.core.bag.topics import FileStats, TopicInfo
from kinestream.core.bag.writer import LIBRARY
from kinestream.core.errors import BagError


@dataclass(frozen=True, slots=True)
class Recovery:
    """What a recovery did.

    Attributes:
        bag: the bag directory.
        repaired: MCAP files rewritten from their complete chunks.
        messages: messages in the bag after recovery, per file name.

    """

    bag: Path
    repaired: tuple[str, ...]
    messages: dict[str, int]


@dataclass(frozen=True, slots=True)
class _Records:
    """The complete records of a truncated MCAP file."""

    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    messages: list[Message] = field(default_factory=list)
    kept: list[Metadata | Attachment] = field(default_factory=list)


def _read_complete(path: Path) -> _Records:
    """Every record of an MCAP file up to the first incomplete one."""
    records = _Records()
    with path.open('rb') as stream:
        try:
            for record in StreamReader(stream, skip_magic=False).records:
                if isinstance(record, Schema):
                    records.schemas[record.id] = record
                elif isinstance(record, Channel):
                    records.channels[record.id] = record
                elif isinstance(record, Message):
                    records.messages.append(record)
                elif isinstance(record, Metadata | Attachment):
                    records.kept.append(record)
        except (*READ_ERRORS, *DECOMPRESS_ERRORS):
            pass  # the truncated tail: every record before it was read
    return records


def _repair(path: Path) -> FileContent:
    """Rewrite a truncated MCAP file from its complete records."""
    records = _read_complete(path)
    schemas, channels = records.schemas, records.channels
    repaired = path.with_name(path.name + '.repaired')
    stats = FileStats(path=path.name)
    try:
        out = repaired.open('xb')
    except FileExistsError as err:
        msg = f'{repaired}: exists already (from a recovery that was interrupted?); remove it'
        raise BagError(msg) from err
    with out:
        writer = Writer(out, compression=CompressionType.ZSTD)
        writer.start(profile='ros2', library=LIBRARY)
        schema_ids = {
            sid: writer.register_schema(name=s.name, encoding=s.encoding, data=s.data)
            for sid, s in schemas.items()
        }
        ids = {
            cid: writer.register_channel(
                topic=c.topic,
                message_encoding=c.message_encoding,
                schema_id=schema_ids.get(c.schema_id, 0),
                metadata=c.metadata,
            )
            for cid, c in channels.items()
        }
        for m in sorted(records.messages, key=lambda m: m.log_time):
            if m.channel_id in ids:
                writer.add_message(
                    ids[m.channel_id], m.log_time, m.data, m.publish_time, m.sequence
                )
                stats.add(channels[m.channel_id].topic, m.log_time)
        for record in records.kept:
            if isinstance(record, Metadata):
                writer.add_metadata(record.name, record.metadata)
            else:
                writer.add_attachment(
                    record.create_time, record.log_time, record.name, record.media_type, record.data
                )
        writer.finish()  # type: ignore[no-untyped-call]
    path.rename(path.with_name(path.name + '.truncated'))
    repaired.rename(path)
    topics = {c.topic: topic_info(path, c, schemas.get(c.schema_id)) for c in channels.values()}
    return FileContent(topics=tuple(topics.values()), stats=stats)


def _file_index(path: Path) -> tuple[int, str]:
    stem = path.stem
    suffix = stem.rsplit('_', 1)[-1]
    return (int(suffix), stem) if suffix.isdigit() else (sys.maxsize, stem)


def recover(bag: Path | str) -> Recovery:
    """Repair the MCAP files of a bag and write its metadata.yaml.

    Every file is checked before any is repaired or metadata.yaml written.

    Raises:
        BagError: the directory has no MCAP file, has a metadata.yaml already,
            or holds a file that is not MCAP or cannot be read.

    """
    path = Path(bag)
    if (path / METADATA).exists():
        msg = f'{path / METADATA}: exists already; move it away to rebuild it'
        raise BagError(msg)
    if path.is_file():
        msg = f'{path}: a file; give the bag directory that holds it'
        raise BagError(msg)
    files = sorted(path.glob('*.mcap'), key=_file_index)
    if not files:
        msg = f'{path}: no .mcap file to recover'
        raise BagError(msg)
    truncated = [file for file in files if is_truncated(file)]  # refuses a file not MCAP
    complete = {file: file_content(file) for file in files if file not in truncated}
    topics: dict[str, TopicInfo] = {}
    stats: list[FileStats] = []
    for file in files:
        content = complete[file] if file in complete else _repair(file)
        for topic in content.topics:
            topics.setdefault(topic.name, topic)
        stats.append(content.stats)
    write_metadata(path, metadata(list(topics.values()), stats))
    repaired = tuple(file.name for file in truncated)
    return Recovery(bag=path, repaired=repaired, messages={s.path: s.count for s in stats})
