"""Recover a recording whose recorder died: repair its MCAP files, rebuild metadata.yaml.

An MCAP file without its summary and footer (the recorder was killed) is read
record by record up to its last complete chunk; those records are written to a
complete file that takes the original name, and the original is kept beside it
as ``<name>.truncated``. Complete files are left as they are. metadata.yaml is
then rebuilt from the files themselves, like ``ros2 bag reindex`` does.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import yaml
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from kinestream.core.bag.metadata import METADATA, metadata, write_metadata
from kinestream.core.bag.topics import FileStats, TopicInfo
from kinestream.core.bag.writer import LIBRARY
from kinestream.core.errors import BagError

if TYPE_CHECKING:
    from collections.abc import Sequence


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


def _topic(channel: Channel, schema: Schema | None) -> TopicInfo:
    qos = yaml.safe_load(channel.metadata.get('offered_qos_profiles', '') or '[]') or []
    return TopicInfo(
        name=channel.topic,
        type=schema.name if schema is not None else '',
        offered_qos=tuple(qos),
        type_hash=channel.metadata.get('topic_type_hash', ''),
        serialization_format=channel.message_encoding,
    )


def _complete(path: Path) -> tuple[list[TopicInfo], FileStats] | None:
    """Topics and statistics of a complete MCAP file, None if it has no valid summary."""
    try:
        with path.open('rb') as stream:
            summary = make_reader(stream).get_summary()
    except (McapError, OSError, ValueError, EOFError):
        return None
    if summary is None or summary.statistics is None:
        return None
    stats = summary.statistics
    topics = [_topic(c, summary.schemas.get(c.schema_id)) for c in summary.channels.values()]
    counts = {summary.channels[cid].topic: n for cid, n in stats.channel_message_counts.items()}
    return topics, FileStats(
        path=path.name,
        start=stats.message_start_time,
        end=stats.message_end_time,
        count=stats.message_count,
        topic_counts=counts,
    )


def _repair(path: Path) -> tuple[list[TopicInfo], FileStats]:
    """Rewrite a truncated MCAP file from its complete records."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    messages: list[Message] = []
    with path.open('rb') as stream:
        try:
            for record in StreamReader(stream, skip_magic=False).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    messages.append(record)
        except (McapError, EOFError, ValueError, OSError):
            pass  # the truncated tail: every record before it was read
    repaired = path.with_name(path.name + '.repaired')
    stats = FileStats(path=path.name)
    with repaired.open('xb') as out:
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
        for m in sorted(messages, key=lambda m: m.log_time):
            if m.channel_id in ids:
                writer.add_message(
                    ids[m.channel_id], m.log_time, m.data, m.publish_time, m.sequence
                )
                stats.add(channels[m.channel_id].topic, m.log_time)
        writer.finish()  # type: ignore[no-untyped-call]
    path.rename(path.with_name(path.name + '.truncated'))
    repaired.rename(path)
    return [_topic(c, schemas.get(c.schema_id)) for c in channels.values()], stats


def _file_index(path: Path) -> tuple[int, str]:
    stem = path.stem
    suffix = stem.rsplit('_', 1)[-1]
    return (int(suffix), stem) if suffix.isdigit() else (sys.maxsize, stem)


def recover(bag: Path | str) -> Recovery:
    """Repair the MCAP files of a bag and write its metadata.yaml.

    Raises:
        BagError: the directory has no MCAP file, or has a metadata.yaml already.

    """
    path = Path(bag)
    if (path / METADATA).exists():
        msg = f'{path / METADATA}: exists already; move it away to rebuild it'
        raise BagError(msg)
    files = sorted(path.glob('*.mcap'), key=_file_index)
    if not files:
        msg = f'{path}: no .mcap file to recover'
        raise BagError(msg)
    topics: dict[str, TopicInfo] = {}
    stats: list[FileStats] = []
    repaired: list[str] = []
    for file in files:
        found = _complete(file)
        if found is None:
            found = _repair(file)
            repaired.append(file.name)
        for topic in found[0]:
            topics.setdefault(topic.name, topic)
        stats.append(found[1])
    write_metadata(path, metadata(list(topics.values()), stats))
    return Recovery(bag=path, repaired=tuple(repaired), messages={s.path: s.count for s in stats})


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``kinestream-bag-reindex BAG_DIR``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument('bag', type=Path, help='bag directory')
    args = parser.parse_args(argv)
    try:
        result = recover(args.bag)
    except BagError as err:
        print(f'error: {err}', file=sys.stderr)
        return 1
    for name, count in result.messages.items():
        state = 'repaired' if name in result.repaired else 'complete'
        print(f'{name}: {count} messages ({state})')
    print(f'wrote {result.bag / METADATA}')
    return 0
