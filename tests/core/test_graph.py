"""The graph description: topics named once, who gives and takes them, what the launch derives.

The expected wait entries, recorded topics and completion rules are those the
launch scripts wrote by hand before the description, worked out here again
from the topology of each graph.
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

from kinestream.core import graph as graph_module
from kinestream.core.graph import (
    DIAGNOSTICS,
    INPUT,
    KINEMATICS,
    MARKERS,
    OUTPUT,
    REAL_TIME,
    SAFETY,
    STATUS,
    TOPICS,
    Graph,
    GraphNode,
    Qos,
    Topic,
    capture_graph,
    gait_graph,
    playback_graph,
    ride_graph,
    stream_qos,
)

GAIT_VARIANTS = [
    {'coordinates': c, 'window': 9, 'muscles': m, 'emg': e and not c}
    for c in (False, True)
    for m in (False, True)
    for e in (False, True)
]


def launched_graphs() -> list[Graph]:
    """Every graph a launch script runs, with and without a recorder."""
    graphs = [
        *(gait_graph(**variant) for variant in GAIT_VARIANTS),
        capture_graph(),
        ride_graph(),
        playback_graph([Topic(name='/a', type='std_msgs/msg/String')]),
    ]
    return graphs + [g.with_recorder() for g in graphs]


def test_topics_named_once_fully_qualified() -> None:
    names = [t.name for t in TOPICS]
    assert len(set(names)) == len(names)
    assert all(n.startswith('/') and n.count('/') >= 1 for n in names)
    assert all(t.type.count('/msg/') == 1 for t in TOPICS)
    assert MARKERS.name == '/mocap/markers'
    assert MARKERS.type == 'kinestream_msgs/msg/MarkerFrame'


def test_topics_as_msgs_readme_lists_them() -> None:
    table = (Path(__file__).parents[2] / 'msgs' / 'README.md').read_text()
    listed = dict(re.findall(r'^\| `(/[\w/]+)` \| `(\w+/\w+)`', table, flags=re.MULTILINE))
    assert len(listed) > 20
    types = {t.name: t.type for t in TOPICS}
    for name, package_type in listed.items():
        assert types[name] == package_type.replace('/', '/msg/', 1), name


def test_topic_relative_name_in_the_node_namespace() -> None:
    assert SAFETY.relative == 'ride/safety'
    assert KINEMATICS.relative == 'kinematics/joint_kinematics'
    assert DIAGNOSTICS.relative == '/diagnostics'  # at the root, as diagnostics tools expect


def test_qos_profiles_as_the_nodes_spelled_them() -> None:
    assert Qos(reliability='reliable', history='keep_all') == INPUT
    assert Qos(reliability='reliable', history='keep_last', depth=1000) == OUTPUT
    assert Qos(durability='transient_local', history='keep_last', depth=1) == STATUS
    assert Qos(history='keep_last', depth=100) == REAL_TIME
    statuses = [t for t in TOPICS if t.type == 'kinestream_msgs/msg/ReplayStatus']
    assert {t.name for t in statuses} == {
        '/mocap/replay_status',
        '/kinematics/replay_status',
        '/ride/replay_status',
        '/player/status',
    }
    assert all(t.qos == STATUS for t in statuses)


def test_stream_qos_keeps_all_at_rate_zero_only() -> None:
    assert stream_qos(0.0).history == 'keep_all'
    for rate in (0.5, 1.0, 4.0):
        assert stream_qos(rate) == Qos(depth=100)


@pytest.mark.parametrize('graph', launched_graphs(), ids=lambda g: g.streamer.process)
def test_graph_every_taken_topic_has_one_publisher(graph: Graph) -> None:
    for node in graph.processes:
        assert set(node.held) <= set(node.publishes)
        assert set(node.per_frame) <= set(node.publishes)
        for taken in node.subscribes:
            assert len(graph.publishers(taken)) == 1, (node.process, taken.name)
    processes = [n.process for n in graph.processes]
    assert len(set(processes)) == len(processes)


def test_graph_nodes_are_node_modules_named_once() -> None:
    nodes = [v for v in vars(graph_module).values() if isinstance(v, GraphNode)]
    assert len({n.process for n in nodes}) == len(nodes) == len({n.name for n in nodes}) == 13
    for node in nodes:
        assert importlib.util.find_spec(f'kinestream.nodes.{node.process}') is not None, node


def test_graph_node_unknown_process_raises() -> None:
    with pytest.raises(KeyError):
        ride_graph().node('inverse_dynamics')


def test_graph_takers_by_ros_name() -> None:
    graph = gait_graph(coordinates=False, window=9, muscles=True, emg=False).with_recorder()
    assert graph.takers(KINEMATICS) == ['inverse_dynamics', 'muscle_forces', 'recorder']
    assert graph.takers(KINEMATICS, besides='recorder') == ['inverse_dynamics', 'muscle_forces']
    assert graph.publishers(KINEMATICS) == ['inverse_kinematics']
    assert graph.publishers(graph.status) == ['replay']


def test_gait_graph_records_its_own_topics() -> None:
    # every topic the nodes compute, the streamed ones they take, and the status
    computed = {
        '/dynamics/joint_torques',
        '/dynamics/residuals',
        '/diagnostics',
        '/kinematics/joint_states',
        '/kinematics/joint_kinematics',
        '/kinematics/skeleton',
    }
    coordinates = gait_graph(coordinates=True, window=9, muscles=True, emg=False)
    assert [t.name for t in coordinates.recorded()] == sorted(
        {*computed, '/muscles/forces', '/mocap/force_plates', '/kinematics/replay_status'}
    )
    capture = gait_graph(coordinates=False, window=9, muscles=False, emg=False)
    # a capture's analogs, rotations, events and marker views are no business of the pipeline
    assert [t.name for t in capture.recorded()] == sorted(
        {*computed, '/mocap/markers', '/mocap/force_plates', '/mocap/replay_status'}
    )
    emg = gait_graph(coordinates=False, window=9, muscles=True, emg=True)
    assert [t.name for t in emg.recorded()] == sorted(
        {
            *computed,
            '/muscles/forces',
            '/emg/envelopes',
            '/mocap/markers',
            '/mocap/force_plates',
            '/mocap/analogs',
            '/mocap/replay_status',
        }
    )


def test_gait_graph_finish_derived_from_its_source() -> None:
    # replayed coordinates: torques, residuals and muscle forces, one per kinematic frame
    coordinates = gait_graph(coordinates=True, window=9, muscles=True, emg=False)
    assert coordinates.finish_derived() == [
        '/dynamics/joint_torques=/kinematics/joint_kinematics',
        '/dynamics/residuals=/kinematics/joint_kinematics',
        '/muscles/forces=/kinematics/joint_kinematics',
    ]
    # markers: the inverse kinematics gives window - 1 frames fewer than the replay
    capture = gait_graph(coordinates=False, window=9, muscles=False, emg=False)
    assert sorted(capture.finish_derived()) == sorted(
        f'{t}=/mocap/markers-8'
        for t in (
            '/dynamics/joint_torques',
            '/dynamics/residuals',
            '/kinematics/joint_kinematics',
            '/kinematics/joint_states',
        )
    )
    emg = gait_graph(coordinates=False, window=5, muscles=True, emg=True)
    assert sorted(emg.finish_derived()) == sorted(
        f'{t}=/mocap/markers-4'
        for t in (
            '/dynamics/joint_torques',
            '/dynamics/residuals',
            '/kinematics/joint_kinematics',
            '/kinematics/joint_states',
            '/muscles/forces',
            '/emg/envelopes',
        )
    )


def test_gait_graph_wait_nodes_name_the_takers() -> None:
    graph = gait_graph(coordinates=False, window=9, muscles=True, emg=True)
    recorded = graph.with_recorder()
    assert recorded.wait_nodes('replay') == [
        '/mocap/markers=inverse_kinematics,recorder',
        '/mocap/force_plates=inverse_dynamics,recorder',
        '/mocap/analogs=emg_envelope,recorder',
    ]
    assert recorded.wait_nodes('inverse_kinematics') == [
        '/kinematics/joint_states=recorder,skeleton',
        '/kinematics/joint_kinematics=inverse_dynamics,muscle_forces,recorder',
    ]
    assert recorded.wait_nodes('inverse_dynamics') == [
        '/dynamics/joint_torques=muscle_forces,recorder',
        '/dynamics/residuals=recorder',
        '/diagnostics=recorder',
    ]
    assert recorded.wait_nodes('skeleton') == ['/kinematics/skeleton=recorder']
    assert recorded.wait_nodes('muscle_forces') == ['/muscles/forces=recorder']
    assert recorded.wait_nodes('emg_envelope') == ['/emg/envelopes=recorder']
    # a loop records nothing: each waits for the nodes downstream only
    assert graph.wait_nodes('replay') == [
        '/mocap/markers=inverse_kinematics',
        '/mocap/force_plates=inverse_dynamics',
        '/mocap/analogs=emg_envelope',
    ]
    assert graph.wait_nodes('inverse_dynamics') == ['/dynamics/joint_torques=muscle_forces']
    assert graph.wait_nodes('skeleton') == []
    coordinates = gait_graph(coordinates=True, window=9, muscles=False, emg=False)
    assert coordinates.with_recorder().wait_nodes('coordinates_replay') == [
        '/kinematics/joint_states=recorder,skeleton',
        '/kinematics/joint_kinematics=inverse_dynamics,recorder',
        '/mocap/force_plates=inverse_dynamics,recorder',
    ]


def test_gait_graph_wait_graph_is_every_node_but_the_streamers_wait() -> None:
    recorded = gait_graph(coordinates=False, window=9, muscles=True, emg=False).with_recorder()
    # the topics the other nodes hold, in the graph's order of nodes; none of the replay's
    assert recorded.wait_graph() == [
        '/dynamics/joint_torques=muscle_forces,recorder',
        '/dynamics/residuals=recorder',
        '/diagnostics=recorder',
        '/kinematics/skeleton=recorder',
        '/muscles/forces=recorder',
        '/kinematics/joint_states=recorder,skeleton',
        '/kinematics/joint_kinematics=inverse_dynamics,muscle_forces,recorder',
    ]


def test_gait_graph_wait_ready_names_the_nodes_that_hold_topics_for_takers() -> None:
    graph = gait_graph(coordinates=False, window=9, muscles=True, emg=False)
    # without a recorder the skeleton's and the muscles' topics have no taker in the graph
    assert graph.wait_ready() == ['inverse_dynamics', 'inverse_kinematics']
    assert graph.with_recorder().wait_ready() == [
        'inverse_dynamics',
        'inverse_kinematics',
        'muscle_forces',
        'skeleton',
    ]


def test_ride_graph_as_launched() -> None:
    graph = ride_graph()
    assert graph.status.name == '/ride/replay_status'
    assert [t.name for t in graph.recorded()] == sorted(
        [
            '/ride/joint_states',
            '/ride/seat_accel',
            '/ride/seat_pose',
            '/ride/safety',
            '/diagnostics',
            '/ride/replay_status',
        ]
    )
    assert graph.finish_derived() == ['/ride/safety=/ride/seat_accel']
    recorded = graph.with_recorder()
    assert recorded.wait_nodes('ride_replay') == [
        '/ride/joint_states=recorder',
        '/ride/seat_accel=recorder,ride_safety',
        '/ride/seat_pose=recorder',
    ]
    # the verdicts and the diagnostics wait for the recorder (the first diagnostics, at the
    # first sample, were lost when the recorder's subscription came after them)
    assert recorded.wait_nodes('ride_safety') == ['/ride/safety=recorder', '/diagnostics=recorder']
    assert ride_graph().wait_nodes('ride_safety') == []  # nobody to wait for without a recorder


def test_capture_graph_records_every_stream() -> None:
    graph = capture_graph()
    mocap = [
        '/mocap/markers',
        '/mocap/force_plates',
        '/mocap/analogs',
        '/mocap/rotations',
        '/mocap/events',
        '/mocap/markers_viz',
    ]
    assert [t.name for t in graph.recorded()] == sorted([*mocap, '/mocap/replay_status'])
    assert graph.finish_derived() == []
    assert graph.with_recorder().wait_nodes('replay') == [f'{t}=recorder' for t in mocap]
    assert graph.wait_nodes('replay') == []


def test_playback_graph_records_the_played_topics_only() -> None:
    played = [
        Topic(name='/b', type='std_msgs/msg/String'),
        Topic(name='/a', type='std_msgs/msg/String'),
    ]
    graph = playback_graph(played)
    assert graph.status.name == '/player/status'
    assert [t.name for t in graph.recorded()] == ['/a', '/b']  # not the player's status
    assert graph.finish_derived() == []
    assert graph.with_recorder().wait_nodes('player') == ['/b=recorder', '/a=recorder']
