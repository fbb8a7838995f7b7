"""A graph starts once its own nodes have subscribed, whoever else is on its topics."""

from __future__ import annotations

import threading
from argparse import Namespace
from typing import TYPE_CHECKING

from conftest import Spinner, run_script, wait_for
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from kinestream.core.bag.reader import bag_info
from kinestream.core.graph import gait_graph
from kinestream.launch.processes import graph_members
from kinestream_msgs.msg import ForcePlateFrame, JointKinematics, MarkerFrame

if TYPE_CHECKING:
    from pathlib import Path

TIMEOUT = 180.0  # s
QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
TOPICS = {
    '/mocap/markers': MarkerFrame,
    '/mocap/force_plates': ForcePlateFrame,
    '/kinematics/joint_kinematics': JointKinematics,
    '/kinematics/joint_states': JointState,
    '/dynamics/joint_torques': JointState,
}


class Viewer(Node):
    """An outside subscriber on the graph's topics, there before the graph starts."""

    def __init__(self, context: object) -> None:
        super().__init__('viewer', context=context)
        self.lock = threading.Lock()
        self.counts = dict.fromkeys(TOPICS, 0)
        for topic, kind in TOPICS.items():
            self.create_subscription(kind, topic, self._count(topic), QOS)

    def _count(self, topic: str):
        def count(_: object) -> None:
            with self.lock:
                self.counts[topic] += 1

        return count


def test_gait_pipeline_with_a_viewer_first_loses_no_frame(
    ros_context, tmp_path: Path, data: Path
) -> None:
    """Real time, a viewer on every topic from the start: the IK and ID nodes get every frame."""
    viewer = Viewer(ros_context)
    spinner = Spinner(ros_context, [viewer])
    folder = data / 'opensim' / 'gait2392_id'
    bag = tmp_path / 'walk'
    try:
        result = run_script(
            'gait_pipeline.py',
            *('--model', str(folder / 'OutputReference' / 'subject01_simbody.osim')),
            *('--trc', str(folder / 'subject01_walk1.trc')),
            *('--grf', str(folder / 'subject01_walk1_grf.mot')),
            *('--loads', str(folder / 'subject01_walk1_grf.xml')),
            *('--rate', '1', '--record', str(bag)),
            timeout=TIMEOUT,
        )
        assert result.returncode == 0, result.stderr
        frames = 151  # subject01_walk1.trc
        # it was on the topics (what it got is its own business: the graph waits for no viewer)
        wait_for(lambda: viewer.counts['/mocap/markers'] > 0, 10.0, 'the viewer to see markers')
    finally:
        spinner.stop()
        viewer.destroy_node()
    counts = bag_info(bag).message_counts
    assert counts['/mocap/markers'] == frames
    assert counts['/kinematics/joint_kinematics'] == counts['/dynamics/joint_torques'] == frames - 8
    assert 'publishing anyway' not in result.stderr


def test_graph_members_give_the_streamer_the_graph_downstream(tmp_path: Path) -> None:
    """The streamer waits for its own takers and, by ``wait_graph``, for every other node's."""
    graph = gait_graph(coordinates=False, window=9, muscles=True, emg=False)
    for record in ('', str(tmp_path / 'never-written')):
        args = Namespace(record=record, max_bag_size=0, rate=1.0, loop=not record)
        members = graph_members(args, graph=graph, parameters={'file': 'capture.c3d'})
        streamer, values = members[-1]
        assert streamer == graph.streamer
        recorded = graph.with_recorder() if record else graph
        assert values['wait_nodes'] == recorded.wait_nodes('replay')
        waits = values['wait_graph']
        assert '/dynamics/joint_torques=muscle_forces' + (',recorder' if record else '') in waits
        assert (
            '/kinematics/joint_kinematics=inverse_dynamics,muscle_forces'
            + (',recorder' if record else '')
            in waits
        )
        assert values['wait_ready'] == recorded.wait_ready()
        # a node's own wait names the same takers the streamer waits for
        for node, node_values in members[:-1]:
            for entry in node_values.get('wait_nodes', []):
                assert entry in waits, (node.process, entry)
