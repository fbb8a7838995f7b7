"""The shipped Foxglove layouts: every panel placed and configured, every message path real."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from kinestream.nodes.interfaces import message_class

LAYOUTS = Path(__file__).parents[1] / 'layouts'
# the graph's topics and their types (msgs/README.md)
TOPICS = {
    '/mocap/markers_viz': 'visualization_msgs/msg/MarkerArray',
    '/kinematics/skeleton': 'visualization_msgs/msg/MarkerArray',
    '/mocap/force_plates': 'kinestream_msgs/msg/ForcePlateFrame',
    '/kinematics/joint_states': 'sensor_msgs/msg/JointState',
    '/dynamics/joint_torques': 'sensor_msgs/msg/JointState',
    '/muscles/forces': 'kinestream_msgs/msg/MuscleForces',
    '/emg/envelopes': 'kinestream_msgs/msg/AnalogFrame',
    '/ride/seat_pose': 'geometry_msgs/msg/PoseStamped',
    '/ride/seat_accel': 'geometry_msgs/msg/AccelStamped',
    '/ride/safety': 'kinestream_msgs/msg/RideSafety',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}
STEP = re.compile(r'(?P<field>\w+)(?:\[(?P<index>\d+)\])?$')


def leaves(tree: object) -> list[str]:
    """The panel ids of a layout's mosaic tree."""
    if isinstance(tree, str):
        return [tree]
    assert isinstance(tree, dict)
    return leaves(tree['first']) + leaves(tree['second'])


def paths(config: dict) -> list[str]:
    """The message paths and topics a panel's configuration names."""
    found = [p['value'] for p in config.get('paths', [])]
    found += [config[key] for key in ('path', 'topicPath', 'topicToRender') if key in config]
    found += list(config.get('topics', {}))
    return found


def resolve(path: str) -> None:
    """Fail unless ``/topic.field[k].field...`` names a field of the topic's message type."""
    topic, _, rest = path.partition('.')
    assert topic in TOPICS, f'{path}: no such topic in the graph'
    kind = TOPICS[topic].replace('/msg/', '/')
    for step in filter(None, rest.split('.')):
        match = STEP.match(step)
        assert match, f'{path}: cannot read {step!r}'
        fields = message_class(kind.replace('/', '/msg/', 1)).get_fields_and_field_types()
        field = match['field']
        assert field in fields, f'{path}: {kind} has no field {field}'
        kind = fields[field]
        if match['index'] is not None:
            array = re.fullmatch(r'sequence<(.+)>|(.+)\[(\d+)\]', kind)
            assert array, f'{path}: {field} is not an array'
            kind = array[1] or array[2]
            if array[3] is not None:
                assert int(match['index']) < int(array[3]), f'{path}: index out of range'
        if '/' not in kind:  # a primitive: nothing further
            return


@pytest.mark.parametrize('name', ['ride', 'gait'])
def test_layout_panels_and_paths(name: str) -> None:
    layout = json.loads((LAYOUTS / f'{name}.json').read_text())
    placed = leaves(layout['layout'])
    assert sorted(placed) == sorted(layout['configById'])
    for config in layout['configById'].values():
        for path in paths(config):
            resolve(path)


def test_ride_layout_shows_the_safety_state_in_colour() -> None:
    layout = json.loads((LAYOUTS / 'ride.json').read_text())
    indicator = layout['configById']['Indicator!safety']
    assert indicator['path'] == '/ride/safety.level'
    assert {rule['rawValue'] for rule in indicator['rules']} == {'0', '1', '2'}
