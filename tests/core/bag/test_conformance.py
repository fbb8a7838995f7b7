"""The MCAP format's conformance files, each read exactly as its JSON record list says.

../shared/data/mcap_conformance holds the 208 files of the MCAP suite (every
combination of chunking, indexes, statistics, summary and repeated records)
with, beside each, the JSON list of the records a reader must report. Every
one is read as a single .mcap file and, once reindexed, as a bag directory:
every message with its topic, type, encoding, log and publish times and data,
in log-time order (ties in file order), and every channel as a topic;
`kinestream info` describes it; recovery leaves the complete file as it is.
None holds CDR messages with ros2msg schemas, so decoding them is refused
with the file and topic named.
"""

from __future__ import annotations

import json
import shutil
from collections import Counter
from typing import TYPE_CHECKING, Any

import pytest
from conftest import DATA

from kinestream.core.bag.reader import bag_info, read_decoded, read_messages
from kinestream.core.bag.recover import recover
from kinestream.core.errors import BagError
from kinestream.core.reports.info import describe

if TYPE_CHECKING:
    from pathlib import Path

SUITE = DATA / 'mcap_conformance'
NAMES = sorted(p.stem for p in SUITE.glob('*.mcap'))


def test_conformance_suite_is_complete() -> None:
    assert len(NAMES) == 208


def expected(name: str) -> dict[str, Any]:
    """Channels (topic, type, encoding) and messages in log-time order, from the JSON records."""
    records = json.loads((SUITE / f'{name}.json').read_text())['records']
    schemas: dict[str, str] = {}
    channels: dict[str, tuple[str, str, str]] = {}
    messages = []
    for record in records:
        fields = dict(record['fields'])
        if record['type'] == 'Schema':
            schemas[fields['id']] = fields['name']
        elif record['type'] == 'Channel':
            schema = schemas[fields['schema_id']] if fields['schema_id'] != '0' else ''
            channels[fields['id']] = (fields['topic'], schema, fields['message_encoding'])
        elif record['type'] == 'Message':
            topic, schema, encoding = channels[fields['channel_id']]
            messages.append(
                (
                    topic,
                    schema,
                    encoding,
                    int(fields['log_time']),
                    int(fields['publish_time']),
                    bytes(int(b) for b in fields['data']),
                )
            )
    messages.sort(key=lambda m: m[3])  # stable: ties in file order
    return {'channels': set(channels.values()), 'messages': messages}


def read(bag: Path) -> dict[str, Any]:
    """Channels and messages of a recording as kinestream's reader gives them."""
    info = bag_info(bag)
    kinds = {t.name: (t.name, t.type, t.serialization_format) for t in info.topics}
    messages = [(*kinds[m.topic], m.log_time, m.publish_time, m.data) for m in read_messages(bag)]
    times = [m[3] for m in messages]
    assert info.start == min(times, default=0)
    assert info.duration == max(times, default=0) - min(times, default=0)
    assert info.message_counts == {topic: Counter(m[0] for m in messages)[topic] for topic in kinds}
    return {'channels': set(kinds.values()), 'messages': messages}


@pytest.mark.parametrize('name', NAMES)
def test_conformance_file_read_exactly(name: str) -> None:
    assert read(SUITE / f'{name}.mcap') == expected(name)


@pytest.mark.parametrize('name', NAMES)
def test_conformance_file_reindexed_read_exactly(name: str, tmp_path: Path) -> None:
    bag = tmp_path / name
    bag.mkdir()
    file = bag / f'{name}.mcap'
    shutil.copyfile(SUITE / f'{name}.mcap', file)
    recovery = recover(bag)
    assert recovery.repaired == ()  # complete, whatever its writer left out
    assert file.read_bytes() == (SUITE / f'{name}.mcap').read_bytes()
    assert read(bag) == expected(name)


@pytest.mark.parametrize('name', NAMES)
def test_conformance_file_info_lists_every_topic(name: str) -> None:
    text = describe(SUITE / f'{name}.mcap')
    want = expected(name)
    assert f'messages: {len(want["messages"])}' in text
    for topic, _, _ in want['channels']:
        assert topic in text


@pytest.mark.parametrize('name', [n for n in NAMES if expected(n)['messages']])
def test_conformance_file_decoding_refused_naming_file_and_topic(name: str) -> None:
    with pytest.raises(BagError, match=f'{name}.mcap: example: messages encoded as'):
        list(read_decoded(SUITE / f'{name}.mcap'))
