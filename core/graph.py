"""The node graph in one place: every topic once (name, type, QoS) and who gives and takes it.

A :class:`Topic` is named once here, with its message type and the QoS its
computing publisher offers (:class:`Qos`, plain data; ``kinestream.nodes.qos_profiles``
turns it into rclpy's). A streamer (the capture, coordinates and ride replays,
the bag player) offers :func:`stream_qos` at its rate on whatever it streams.

A :class:`GraphNode` is one node process: what it publishes, what it takes,
which of its topics carry one message per frame of the stream and how many
frames it gives nothing for (:attr:`GraphNode.lag`). A :class:`Graph` is a
streamer and the nodes computing from its stream; from it the launch scripts
derive what they pass the nodes (:meth:`Graph.wait_nodes`) and the recorder
(:meth:`Graph.recorded`, :meth:`Graph.finish_derived`). The graphs of the
launch scripts are built by :func:`gait_graph`, :func:`capture_graph`,
:func:`ride_graph` and :func:`playback_graph`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Literal, NamedTuple

if TYPE_CHECKING:
    from collections.abc import Iterable

Reliability = Literal['reliable', 'best_effort']
Durability = Literal['volatile', 'transient_local']
History = Literal['keep_last', 'keep_all']


class Qos(NamedTuple):
    """A QoS profile as plain data (ROS 2's policies; rclpy's defaults for the rest).

    Attributes:
        reliability: ``reliable`` or ``best_effort``.
        durability: ``volatile``, or ``transient_local`` (late subscribers get the last ``depth``).
        history: ``keep_last`` (``depth`` messages) or ``keep_all`` (every unacknowledged one).
        depth: messages kept with ``keep_last``; rclpy's default 10 with ``keep_all``.

    """

    reliability: Reliability = 'reliable'
    durability: Durability = 'volatile'
    history: History = 'keep_last'
    depth: int = 10


#: Subscriptions of the computing nodes, and streams at rate 0: every message, none lost.
INPUT = Qos(history='keep_all')
#: Topics computed by a node: the last 1000 for subscribers that fall behind.
OUTPUT = Qos(depth=1000)
#: Status topics (kinestream_msgs/ReplayStatus): the last one, for late subscribers too.
STATUS = Qos(durability='transient_local', depth=1)
#: Streams at a rate above 0, and views: the last 100 (a slow subscriber misses messages).
REAL_TIME = Qos(depth=100)
#: Subscriptions of live views (the dashboard): the last 1000, never holding a publisher back.
VIEWER = Qos(depth=1000)


def stream_qos(rate: float) -> Qos:
    """The QoS a streamer offers at ``rate`` (0: as fast as its subscribers take it)."""
    return INPUT if rate == 0.0 else REAL_TIME


@dataclass(frozen=True, slots=True, kw_only=True)
class Topic:
    """A topic of the graph.

    Attributes:
        name: fully qualified (the graph runs in the root namespace), e.g. ``/mocap/markers``.
        type: message type, ``package/msg/Type``.
        qos: what its computing publisher offers (a streamer offers :func:`stream_qos`).
        namespaced: whether nodes name it relative to their namespace (every topic
            but ``/diagnostics``, which ROS's diagnostics tools expect at the root).

    """

    name: str
    type: str
    qos: Qos = OUTPUT
    namespaced: bool = True

    @property
    def relative(self) -> str:
        """The name a node gives: relative to its namespace when :attr:`namespaced`."""
        return self.name.lstrip('/') if self.namespaced else self.name


def _status(name: str) -> Topic:
    return Topic(name=name, type='kinestream_msgs/msg/ReplayStatus', qos=STATUS)


MARKERS = Topic(name='/mocap/markers', type='kinestream_msgs/msg/MarkerFrame', qos=REAL_TIME)
PLATES = Topic(
    name='/mocap/force_plates', type='kinestream_msgs/msg/ForcePlateFrame', qos=REAL_TIME
)
ANALOGS = Topic(name='/mocap/analogs', type='kinestream_msgs/msg/AnalogFrame', qos=REAL_TIME)
ROTATIONS = Topic(name='/mocap/rotations', type='kinestream_msgs/msg/RotationFrame', qos=REAL_TIME)
EVENTS = Topic(name='/mocap/events', type='kinestream_msgs/msg/CaptureEvent', qos=REAL_TIME)
MARKERS_VIZ = Topic(
    name='/mocap/markers_viz', type='visualization_msgs/msg/MarkerArray', qos=REAL_TIME
)
MOCAP_STATUS = _status('/mocap/replay_status')
STATES = Topic(name='/kinematics/joint_states', type='sensor_msgs/msg/JointState')
KINEMATICS = Topic(name='/kinematics/joint_kinematics', type='kinestream_msgs/msg/JointKinematics')
SKELETON = Topic(
    name='/kinematics/skeleton', type='visualization_msgs/msg/MarkerArray', qos=REAL_TIME
)
KINEMATICS_STATUS = _status('/kinematics/replay_status')
TORQUES = Topic(name='/dynamics/joint_torques', type='sensor_msgs/msg/JointState')
RESIDUALS = Topic(name='/dynamics/residuals', type='sensor_msgs/msg/JointState')
ENVELOPES = Topic(name='/emg/envelopes', type='kinestream_msgs/msg/AnalogFrame')
MUSCLES = Topic(name='/muscles/forces', type='kinestream_msgs/msg/MuscleForces')
DIAGNOSTICS = Topic(
    name='/diagnostics', type='diagnostic_msgs/msg/DiagnosticArray', namespaced=False
)
#: A node's name, published once its gate has opened (every taker of the topics it holds
#: subscribed and matched, as its own process sees them); a streamer waits for these too.
READY = Topic(name='/graph/ready', type='std_msgs/msg/String', qos=STATUS)
RIDE_STATES = Topic(name='/ride/joint_states', type='sensor_msgs/msg/JointState', qos=REAL_TIME)
SEAT_ACCEL = Topic(name='/ride/seat_accel', type='geometry_msgs/msg/AccelStamped', qos=REAL_TIME)
SEAT_POSE = Topic(name='/ride/seat_pose', type='geometry_msgs/msg/PoseStamped', qos=REAL_TIME)
RIDE_STATUS = _status('/ride/replay_status')
SAFETY = Topic(name='/ride/safety', type='kinestream_msgs/msg/RideSafety')
PLAYER_STATUS = _status('/player/status')

#: Every named topic of the graph (a played bag's own topics aside).
TOPICS = (
    MARKERS,
    PLATES,
    ANALOGS,
    ROTATIONS,
    EVENTS,
    MARKERS_VIZ,
    MOCAP_STATUS,
    STATES,
    KINEMATICS,
    SKELETON,
    KINEMATICS_STATUS,
    TORQUES,
    RESIDUALS,
    ENVELOPES,
    MUSCLES,
    DIAGNOSTICS,
    RIDE_STATES,
    SEAT_ACCEL,
    SEAT_POSE,
    RIDE_STATUS,
    SAFETY,
    PLAYER_STATUS,
    READY,
)


@dataclass(frozen=True, slots=True, kw_only=True)
class GraphNode:
    """A node process of a graph.

    Attributes:
        process: its module, ``kinestream.nodes.<process>``, and its process name.
        name: its ROS node name (what :meth:`Graph.wait_nodes` names it by).
        publishes: every topic it may publish, in order (a streamer: its stream).
        subscribes: every topic it takes.
        held: of ``publishes``, those it holds until the graph's takers have
            subscribed (:mod:`kinestream.nodes.gate`); a streamer holds its stream.
        per_frame: of ``publishes``, those with one message per frame of the stream
            it computes from (derived topics the recorder waits for).
        lag: frames of the stream it gives no ``per_frame`` message for (the
            inverse kinematics' derivative window less one).
        status: a streamer's status topic (kinestream_msgs/ReplayStatus); None otherwise.
        frames: a streamer's topic with one message per frame of its stream, the
            one the derived topics are counted against; None otherwise.

    """

    process: str
    name: str
    publishes: tuple[Topic, ...] = ()
    subscribes: tuple[Topic, ...] = ()
    held: tuple[Topic, ...] = ()
    per_frame: tuple[Topic, ...] = ()
    lag: int = 0
    status: Topic | None = None
    frames: Topic | None = None


def _streamer(
    process: str, name: str, stream: tuple[Topic, ...], status: Topic, frames: Topic | None = None
) -> GraphNode:
    return GraphNode(
        process=process, name=name, publishes=stream, held=stream, status=status, frames=frames
    )


MOCAP_REPLAY = _streamer(
    'replay',
    'mocap_replay',
    (MARKERS, PLATES, ANALOGS, ROTATIONS, EVENTS, MARKERS_VIZ),
    MOCAP_STATUS,
    MARKERS,
)
COORDINATES_REPLAY = _streamer(
    'coordinates_replay',
    'coordinate_replay',
    (STATES, KINEMATICS, PLATES),
    KINEMATICS_STATUS,
    KINEMATICS,
)
RIDE_REPLAY = _streamer(
    'ride_replay', 'ride_replay', (RIDE_STATES, SEAT_ACCEL, SEAT_POSE), RIDE_STATUS, SEAT_ACCEL
)
INVERSE_DYNAMICS = GraphNode(
    process='inverse_dynamics',
    name='inverse_dynamics',
    publishes=(TORQUES, RESIDUALS, DIAGNOSTICS),
    subscribes=(KINEMATICS, PLATES),
    held=(TORQUES, RESIDUALS, DIAGNOSTICS),
    per_frame=(TORQUES, RESIDUALS),
)
SKELETON_VIEW = GraphNode(
    process='skeleton',
    name='skeleton',
    publishes=(SKELETON,),
    subscribes=(STATES,),
    held=(SKELETON,),
)
MUSCLE_FORCES = GraphNode(
    process='muscle_forces',
    name='muscle_forces',
    publishes=(MUSCLES,),
    subscribes=(KINEMATICS, TORQUES),
    held=(MUSCLES,),
    per_frame=(MUSCLES,),
)
EMG_ENVELOPE = GraphNode(
    process='emg_envelope',
    name='emg_envelope',
    publishes=(ENVELOPES,),
    subscribes=(ANALOGS,),
    held=(ENVELOPES,),
    per_frame=(ENVELOPES,),
)
RIDE_SAFETY = GraphNode(
    process='ride_safety',
    name='ride_safety',
    publishes=(SAFETY, DIAGNOSTICS),
    subscribes=(SEAT_ACCEL, RIDE_STATUS),
    held=(SAFETY, DIAGNOSTICS),
    per_frame=(SAFETY,),
)
#: The inverse kinematics node, without its lag: a graph takes :func:`inverse_kinematics`.
INVERSE_KINEMATICS = GraphNode(
    process='inverse_kinematics',
    name='inverse_kinematics',
    publishes=(STATES, KINEMATICS),
    subscribes=(MARKERS,),
    held=(STATES, KINEMATICS),
    per_frame=(STATES, KINEMATICS),
)
#: The recorder, without its topics: a graph takes it with :meth:`Graph.with_recorder`.
RECORDER = GraphNode(process='recorder', name='recorder')
#: The bag player, without its stream: :func:`playback_graph` gives it the recording's.
PLAYER = GraphNode(process='player', name='player', status=PLAYER_STATUS)
#: The viewers, which take whatever topics they find and hold nobody back.
DASHBOARD = GraphNode(process='dashboard', name='dashboard')
FOXGLOVE_BRIDGE = GraphNode(process='foxglove_bridge', name='foxglove_bridge')


def inverse_kinematics(*, window: int) -> GraphNode:
    """The inverse kinematics node with a derivative window of ``window`` frames (odd)."""
    return replace(INVERSE_KINEMATICS, lag=window - 1)


@dataclass(frozen=True, slots=True, kw_only=True)
class Graph:
    """A streamer and the nodes that compute from its stream.

    Attributes:
        streamer: the node that streams a timeline and reports on its status topic.
        nodes: the other node processes, in the order they are started.
        every_stream_recorded: a recording holds the whole stream; else only the
            streamed topics some node of the graph takes (the gait pipeline's own).
        status_recorded: a recording holds the status topic too (not a played
            bag's: it is recorded again as it was).

    """

    streamer: GraphNode
    nodes: tuple[GraphNode, ...] = ()
    every_stream_recorded: bool = True
    status_recorded: bool = True

    @property
    def processes(self) -> tuple[GraphNode, ...]:
        """The streamer, then the other nodes."""
        return (self.streamer, *self.nodes)

    @property
    def status(self) -> Topic:
        """The streamer's status topic."""
        if self.streamer.status is None:
            msg = f'{self.streamer.process}: a streamer without a status topic'
            raise ValueError(msg)
        return self.streamer.status

    def node(self, process: str) -> GraphNode:
        """The node of process ``process``; KeyError if the graph has none."""
        for node in self.processes:
            if node.process == process:
                return node
        raise KeyError(process)

    def publishers(self, topic: Topic) -> list[str]:
        """The processes that publish ``topic`` (a streamer its status too)."""
        return [n.process for n in self.processes if topic in n.publishes or topic == n.status]

    def takers(self, topic: Topic, *, besides: str = '') -> list[str]:
        """The ROS names of the nodes that take ``topic``, but process ``besides``, sorted."""
        return sorted(
            n.name for n in self.processes if n.process != besides and topic in n.subscribes
        )

    def recorded(self) -> tuple[Topic, ...]:
        """What a recording of the graph holds, by name: its stream, computed topics and status.

        The stream is every topic the streamer publishes, or only those the
        nodes take when not :attr:`every_stream_recorded`; the status when
        :attr:`status_recorded`.
        """
        taken = {t for n in self.nodes for t in n.subscribes}
        stream = [t for t in self.streamer.publishes if self.every_stream_recorded or t in taken]
        computed = [t for n in self.nodes for t in n.publishes]
        status = [self.status] if self.status_recorded else []
        return tuple(sorted({*stream, *computed, *status}, key=lambda t: t.name))

    def with_recorder(self) -> Graph:
        """The graph with a recorder (process and node ``recorder``) taking :meth:`recorded`."""
        recorder = replace(RECORDER, subscribes=self.recorded())
        return replace(self, nodes=(*self.nodes, recorder))

    @property
    def lag(self) -> int:
        """The frames of the stream the graph's per-frame topics may lack: its longest lag."""
        return max((n.lag for n in self.nodes), default=0)

    def finish_derived(self) -> list[str]:
        """The recorder's ``finish_derived`` entries: ``derived=frames[-K]``, sorted.

        Every per-frame topic computed in the graph, against the stream's frames
        (:attr:`GraphNode.frames` of the streamer), K the graph's :attr:`lag`
        (none without one): a recording is complete with at least frames - K
        messages of each, a lower bound for those computed without the lag.
        """
        derived = sorted({t.name for n in self.nodes for t in n.per_frame})
        if not derived:
            return []
        if self.streamer.frames is None:
            msg = f'{self.streamer.process}: topics derived from a stream without frames'
            raise ValueError(msg)
        frames = self.streamer.frames.name
        source = f'{frames}-{self.lag}' if self.lag else frames
        return [f'{topic}={source}' for topic in derived]

    def wait_nodes(self, process: str) -> list[str]:
        """``topic=node,...``: for each topic ``process`` holds, the other nodes that take it.

        What the node waits for before it publishes (:mod:`kinestream.nodes.gate`):
        its own graph, by name, so that a viewer subscribed first changes nothing.
        """
        entries = []
        for topic in self.node(process).held:
            takers = self.takers(topic, besides=process)
            if takers:
                entries.append(f'{topic.name}={",".join(takers)}')
        return entries

    def wait_graph(self) -> list[str]:
        """``topic=node,...``: the :meth:`wait_nodes` of every node but the streamer.

        What the streamer waits for besides its own takers, so that the stream
        begins once every node of the graph has started (subscribed to its inputs).
        """
        return [entry for node in self.nodes for entry in self.wait_nodes(node.process)]

    def wait_ready(self) -> list[str]:
        """The ROS names of the nodes but the streamer that hold topics until their takers come.

        Each announces on :data:`READY` when its gate opens; the streamer waits
        for them (``wait_ready``): a node whose own view of the graph lags
        discovery would otherwise queue the stream's first frames until it
        caught up.
        """
        return sorted(node.name for node in self.nodes if self.wait_nodes(node.process))


def gait_graph(*, coordinates: bool, window: int, muscles: bool, emg: bool) -> Graph:
    """The gait pipeline: a replay, inverse kinematics and dynamics, skeleton, muscles, EMG.

    Args:
        coordinates: replay OpenSim coordinates (no inverse kinematics) rather than a capture.
        window: the inverse kinematics' derivative window, frames (without ``coordinates``).
        muscles: with the muscle-force node.
        emg: with the EMG envelope node (a capture with EMG channels).

    """
    nodes = [INVERSE_DYNAMICS, SKELETON_VIEW]
    if muscles:
        nodes.append(MUSCLE_FORCES)
    if not coordinates:
        nodes.append(inverse_kinematics(window=window))
        if emg:
            nodes.append(EMG_ENVELOPE)
    return Graph(
        streamer=COORDINATES_REPLAY if coordinates else MOCAP_REPLAY,
        nodes=tuple(nodes),
        every_stream_recorded=False,
    )


def capture_graph() -> Graph:
    """A capture replayed, every topic of it recorded."""
    return Graph(streamer=MOCAP_REPLAY)


def ride_graph() -> Graph:
    """The ride replay and the safety monitor judging its seat accelerations."""
    return Graph(streamer=RIDE_REPLAY, nodes=(RIDE_SAFETY,))


def playback_graph(topics: Iterable[Topic]) -> Graph:
    """A recording's ``topics`` played back (the bag player's stream)."""
    stream = tuple(topics)
    return Graph(streamer=replace(PLAYER, publishes=stream, held=stream), status_recorded=False)
