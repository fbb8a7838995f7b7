"""Rate-0 replay plus recording of ChgtDirection04.c3d, against a bare rclpy pair, same messages.

Prints, for the kinestream graph (replay and recorder as separate processes,
as replay_c3d.py runs them): frames per second, the ratio to real time and the
dropped messages; then the ceiling of a bare rclpy publisher -> subscriber pair
(two processes, raw messages of the same sizes, reliable KEEP_ALL, EventsExecutor
subscriber) and the graph's rate as a fraction of it. Median of several runs.
Targets: >= 10x real time with zero loss, >= 0.5 of the bare ceiling.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from kinestream.core.bag.reader import bag_info, read_messages
from kinestream.core.capture.c3d import read_c3d
from kinestream.core.graph import ANALOGS, MARKERS, MOCAP_STATUS, PLATES
from kinestream.launch.processes import NodeProcesses

ROOT = Path(__file__).parents[1]
DATA = Path(os.environ.get('KINESTREAM_DATA', ROOT.parent / 'shared' / 'data'))
C3D = DATA / 'custom' / 'ChgtDirection04.c3d'
RUNS = 7
PASSES = 5  # the graph replays the capture this many times over in a run (repeat), as the bare pair
BARE_REPEAT = PASSES

BARE_PUBLISHER = """
import sys, time
import rclpy
from rclpy.qos import QoSProfile, HistoryPolicy, ReliabilityPolicy
from kinestream.core.capture.c3d import read_c3d
from kinestream.core.graph import ANALOGS, MARKERS, MOCAP_STATUS, PLATES
from kinestream.core.capture import messages as m
from kinestream_msgs.msg import MarkerFrame, ForcePlateFrame, AnalogFrame
from visualization_msgs.msg import MarkerArray
capture = read_c3d(sys.argv[1]); repeat = int(sys.argv[2])
rclpy.init()
node = rclpy.create_node('bare_publisher')
qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
kinds = [(MarkerFrame, '/bare/markers', m.marker_frame),
         (ForcePlateFrame, '/bare/force_plates', m.force_plate_frame),
         (AnalogFrame, '/bare/analogs', m.analog_frame)]
pubs = [(node.create_publisher(t, n, qos), f) for t, n, f in kinds]
viz = node.create_publisher(MarkerArray, '/bare/markers_viz', qos)
frames = [[f(capture, i, 'lab') for _, f in pubs] for i in range(capture.n_frames)]
views = [m.markers_view(capture, i, 'lab') for i in range(capture.n_frames)]
stride = m.view_stride(capture.point_rate, 30.0)
while any(p.get_subscription_count() < 1 for p, _ in pubs) or viz.get_subscription_count() < 1:
    time.sleep(0.01)
time.sleep(0.5)
for _ in range(repeat):
    for i, data in enumerate(frames):
        for (p, _), d in zip(pubs, data):
            p.publish(d)
        if i % stride == 0:
            viz.publish(views[i])
time.sleep(5)
"""


def graph_run(workdir: Path, index: int, *, preload_mb: float = 256.0) -> tuple[float, int, int]:
    """One replay + recorder run: frames per second, frames expected, messages dropped."""
    bag = workdir / f'graph_{index}_{preload_mb:g}'
    with NodeProcesses() as graph:
        graph.start(
            'recorder',
            {
                'output': str(bag),
                'finish_on_status': MOCAP_STATUS.name,
                'log_time': 'receive',
            },
        )
        graph.start(
            'replay',
            {
                'file': str(C3D),
                'rate': 0.0,
                'wait_for_subscribers': 1,
                'preload_mb': preload_mb,
                'repeat': PASSES,
            },
        )
        code = graph.finish(main='recorder')
    if code:
        msg = f'graph run {index} failed with exit code {code}'
        raise RuntimeError(msg)
    times = [m.log_time for m in read_messages(bag) if m.topic == MARKERS.name]
    n_frames = read_c3d(C3D).n_frames * PASSES
    counts = bag_info(bag).message_counts
    dropped = sum(
        max(0, n_frames - counts.get(t, 0)) for t in (MARKERS.name, PLATES.name, ANALOGS.name)
    )
    return (len(times) - 1) / ((times[-1] - times[0]) / 1e9), n_frames, dropped


def bare_run() -> float:
    """Frames per second of a bare rclpy pair moving the same messages."""
    import rclpy  # noqa: PLC0415
    from rclpy.context import Context  # noqa: PLC0415
    from rclpy.experimental import EventsExecutor  # noqa: PLC0415
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: PLC0415
    from visualization_msgs.msg import MarkerArray  # noqa: PLC0415

    from kinestream_msgs.msg import AnalogFrame, ForcePlateFrame, MarkerFrame  # noqa: PLC0415

    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node('bare_subscriber', context=context)
    qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
    arrivals: list[float] = []
    for kind, name in (
        (MarkerFrame, '/bare/markers'),
        (ForcePlateFrame, '/bare/force_plates'),
        (AnalogFrame, '/bare/analogs'),
        (MarkerArray, '/bare/markers_viz'),
    ):
        callback = (
            (lambda _: arrivals.append(time.monotonic()))
            if name == '/bare/markers'
            else (lambda _: None)
        )
        node.create_subscription(kind, name, callback, qos, raw=True)
    executor = EventsExecutor(context=context)
    executor.add_node(node)
    n_frames = read_c3d(C3D).n_frames * BARE_REPEAT
    publisher = subprocess.Popen([sys.executable, '-c', BARE_PUBLISHER, str(C3D), str(BARE_REPEAT)])
    deadline = time.monotonic() + 60
    while len(arrivals) < n_frames and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    publisher.kill()
    publisher.wait()
    node.destroy_node()
    rclpy.shutdown(context=context)
    if len(arrivals) < n_frames:
        msg = f'bare pair: {len(arrivals)} of {n_frames} frames in 60 s'
        raise RuntimeError(msg)
    return (n_frames - 1) / (arrivals[-1] - arrivals[0])


def main() -> int:
    """Run the benchmark and print its figures."""
    os.environ.setdefault('ROS_DOMAIN_ID', str(50 + os.getpid() % 40))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    capture = read_c3d(C3D)
    rate = capture.point_rate
    with tempfile.TemporaryDirectory() as tmp:
        runs = [graph_run(Path(tmp), i) for i in range(RUNS)]
        lazy = [graph_run(Path(tmp), i, preload_mb=0.0) for i in range(RUNS)]
    fps = statistics.median(r[0] for r in runs)
    lazy_fps = statistics.median(r[0] for r in lazy)
    dropped = sum(r[2] for r in runs + lazy)
    bare = statistics.median(bare_run() for _ in range(3))
    plates = len(capture.force_plates.plates) if capture.force_plates else 0
    analogs = len(capture.analogs.labels) if capture.analogs else 0
    print(
        f'{C3D.name}: {capture.n_frames} frames at {rate:g} Hz, '
        f'{len(capture.markers.labels)} markers, {plates} plates, {analogs} analog channels; '
        f'{os.cpu_count()} CPUs'
    )
    print(
        f'graph (replay -> recorder, rate 0): {fps:8.0f} frames/s  = {fps / rate:5.1f} x real time '
        f'(median of {RUNS} runs of {PASSES} passes: {", ".join(f"{r[0]:.0f}" for r in runs)})'
    )
    print(
        f'  frames serialized while streaming (captures over preload_mb): {lazy_fps:8.0f} frames/s'
        f'  = {lazy_fps / rate:5.1f} x real time'
    )
    print(f'dropped messages: {dropped} of {3 * capture.n_frames * PASSES * 2 * RUNS}')
    print(f'bare rclpy pair, same messages: {bare:8.0f} frames/s  = {bare / rate:5.1f} x real time')
    print(f'graph / bare ceiling: {fps / bare:.2f}')
    verdicts = {
        '>= 10 x real time': fps / rate >= 10,
        'zero loss': dropped == 0,
        '>= 0.5 of the ceiling': fps / bare >= 0.5,
    }
    print('targets: ' + '; '.join(f'{k}: {"met" if v else "NOT met"}' for k, v in verdicts.items()))
    return 0 if np.isfinite(fps) else 1


if __name__ == '__main__':
    sys.exit(main())
