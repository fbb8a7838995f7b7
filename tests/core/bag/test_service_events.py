"""A bag that rosbag2 recorded, with service events: read, described and exported to CSV.

The events' CDR data are decoded independently here with rosbags (types
registered from the .srv text the bag holds) and compared with the CSV.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from kinestream.core.bag.reader import bag_info, read_decoded
from kinestream.core.bag.recover import recover
from kinestream.core.errors import BagError
from kinestream.core.reports.export import export_topic
from kinestream.core.reports.info import describe

BAG = Path(__file__).parent / 'rosbag2' / 'bag_with_topics_and_service_events'
MCAP = BAG / 'bag_with_topics_and_service_events.mcap'
EVENTS = '/test_service1/_service_event'
EVENT = 'test_msgs/srv/BasicTypes_Event'


def rosbags_events(topic: str) -> list[tuple[int, object]]:
    """(log time, event) of a service-event topic, decoded by rosbags from the bag's .srv text."""
    store = get_typestore(Stores.ROS2_KILTED)
    with MCAP.open('rb') as stream:
        reader = make_reader(stream)
        raw = list(reader.iter_messages(topics=[topic]))
    request, response = raw[0][0].data.decode().split('\n---\n')
    types = get_types_from_msg(request, 'test_msgs/msg/BasicTypes_Request')
    types |= get_types_from_msg(response, 'test_msgs/msg/BasicTypes_Response')
    types |= get_types_from_msg(
        'service_msgs/msg/ServiceEventInfo info\n'
        'test_msgs/msg/BasicTypes_Request[<=1] request\n'
        'test_msgs/msg/BasicTypes_Response[<=1] response',
        'test_msgs/msg/BasicTypes_Event',
    )
    store.register(types)
    return [
        (m.log_time, store.deserialize_cdr(m.data, 'test_msgs/msg/BasicTypes_Event'))
        for _, _, m in raw
    ]


def test_service_events_bag_info_and_describe() -> None:
    info = bag_info(BAG)
    assert {t.name: t.type for t in info.topics}[EVENTS] == EVENT
    assert info.message_counts[EVENTS] == 4
    assert EVENT in describe(BAG)


def test_service_events_decoded_as_the_event_rosbag2_recorded() -> None:
    decoded = list(read_decoded(BAG, topics=[EVENTS]))
    expected = rosbags_events(EVENTS)
    assert [t for _, t, _ in decoded] == [t for t, _ in expected]
    for (_, _, ours), (_, theirs) in zip(decoded, expected, strict=True):
        assert ours.info.event_type == theirs.info.event_type
        assert ours.info.stamp.sec == theirs.info.stamp.sec
        assert ours.info.stamp.nanosec == theirs.info.stamp.nanosec
        assert ours.info.sequence_number == theirs.info.sequence_number
        assert list(ours.info.client_gid) == theirs.info.client_gid.tolist()  # unsigned chars
        assert len(ours.request) == len(theirs.request)
        assert len(ours.response) == len(theirs.response)


def test_service_events_export_csv_of_their_fields(tmp_path: Path) -> None:
    out = tmp_path / 'events.csv'
    assert export_topic(BAG, EVENTS, out) == 4
    with out.open() as stream:
        rows = list(csv.DictReader(stream))
    expected = rosbags_events(EVENTS)
    for row, (log_time, event) in zip(rows, expected, strict=True):
        assert float(row['time']) == log_time * 1e-9
        assert float(row['info.event_type']) == event.info.event_type
        assert float(row['info.stamp.nanosec']) == event.info.stamp.nanosec
        assert float(row['info.sequence_number']) == event.info.sequence_number
        gid = [float(row[f'info.client_gid[{k}]']) for k in range(16)]
        assert gid == event.info.client_gid.tolist()
        for part in ('request', 'response'):
            values = getattr(event, part)
            column = f'{part}[0].int64_value'
            if values:
                assert float(row[column]) == values[0].int64_value
            else:  # the event of the other side: no value, NaN
                assert np.isnan(float(row[column]))
    assert {r['info.event_type'] for r in rows} == {'0.0', '3.0'}  # request sent, response received


def test_service_events_export_refuses_an_unparsable_schema(tmp_path: Path) -> None:
    # the same bag with the request and response of the events' schema no longer apart
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'metadata.yaml').write_bytes((BAG / 'metadata.yaml').read_bytes())
    (bag / MCAP.name).write_bytes(MCAP.read_bytes().replace(b'\n---\n', b'\n+++\n'))
    with pytest.raises(BagError, match=f'{EVENTS}: {EVENT}: the recorded schema is not a .srv'):
        export_topic(bag, EVENTS, tmp_path / 'events.csv')


def test_service_events_with_the_sectioned_schema_of_later_rosbag2(tmp_path: Path) -> None:
    # later rosbag2 writes the .srv in a section of its own after an SRV: line, followed by
    # its dependencies, and marks it 'unknown' when there are none; the same events rewritten so
    with MCAP.open('rb') as stream:
        raw = list(make_reader(stream).iter_messages(topics=[EVENTS]))
    srv = raw[0][0].data.decode()
    bag = tmp_path / 'bag'
    bag.mkdir()
    with (bag / 'bag_0.mcap').open('xb') as out:
        writer = Writer(out)
        writer.start(profile='ros2')
        schema = writer.register_schema(
            EVENT, 'unknown', f'{"=" * 80}\nSRV: test_msgs/srv/BasicTypes\n{srv}'.encode()
        )
        channel = writer.register_channel(EVENTS, 'cdr', schema)
        for _, _, m in raw:
            writer.add_message(channel, m.log_time, m.data, m.publish_time, m.sequence)
        writer.finish()
    recover(bag)
    decoded = [m for _, _, m in read_decoded(bag)]
    expected = [m for _, m in rosbags_events(EVENTS)]
    assert [m.info.sequence_number for m in decoded] == [m.info.sequence_number for m in expected]
    assert [len(m.request) for m in decoded] == [len(m.request) for m in expected]
