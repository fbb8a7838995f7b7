"""Markers to muscle forces in real time: each frame timed through the graph from outside.

For the CusToM side step (ChgtDirection04.c3d, 200 Hz, CusToM's own model)
and OpenSim's walk (subject01_walk1.trc, 60 Hz, gait2392), the gait pipeline
runs at rate 1 with ``--loop`` (IK -> ID -> muscle forces by static
optimisation, p = 2) for ``--seconds`` s. A subscriber in this process notes
when each frame arrives on /mocap/markers, /kinematics/joint_kinematics,
/dynamics/joint_torques and /muscles/forces. The inverse kinematics outputs
frame i only once frame i + h has come (h = (window - 1) / 2, the declared
lag of its central derivative window), so each output of frame i is timed
from the arrival of markers i + h: the latency beyond the declared lag.

Printed per trial: the stages (markers -> kinematics, kinematics -> torques,
torques -> forces, and markers -> forces) as median, p99 and max, ms; frames
dropped (outputs missing of each complete pass); whether the latency grows
(median and p99 of each fifth of the run); the muscle node's
own solve time; and what the machine had to spare (idle share of its cores
over the run, each node process's CPU, and the watch's own). Each graph runs twice: as node
processes, and all in one process (``--one-process``: one executor, the
messages never leave the process, the computations share one core). Target
at 200 Hz on two cores: no frame dropped, p99 beyond the lag <= 10 ms, not
growing.
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState

from kinestream.core import graph
from kinestream.core.bag.topics import header_stamp_ns
from kinestream.core.capture.c3d import read_c3d
from kinestream.core.model.custom_mat import read_custom_model
from kinestream.core.model.ik_setup import model_inverse_kinematics
from kinestream.launch.processes import node_processes
from kinestream.nodes.network import network_environment
from kinestream.nodes.qos_profiles import qos_profile
from kinestream_msgs.msg import JointKinematics, MarkerFrame, MuscleForces

ROOT = Path(__file__).parents[1]
DATA = Path(os.environ.get('KINESTREAM_DATA', ROOT.parent / 'shared' / 'data'))
WALK = DATA / 'opensim' / 'gait2392_id'
WINDOW = 9  # the inverse kinematics' derivative window, frames
TARGET_P99 = 10.0  # ms beyond the declared lag
STAGES = (
    ('markers -> kinematics', None, 'kinematics'),
    ('kinematics -> torques', 'kinematics', 'torques'),
    ('torques -> forces', 'torques', 'forces'),
    ('markers -> forces', None, 'forces'),
)


@dataclass(frozen=True, slots=True)
class Trial:
    """A gait pipeline run: its name, rate (Hz) and launch arguments."""

    name: str
    rate: float
    arguments: tuple[str, ...]


NODE_PROCESSES = (
    Trial(
        'CusToM side step (200 Hz)',
        200.0,
        (
            *('--c3d', str(DATA / 'custom' / 'ChgtDirection04.c3d')),
            *('--model', str(DATA / 'custom' / 'SideStep_Processed' / 'BiomechanicalModel.mat')),
            *('--plates', '1=LFoot,2=RFoot'),
        ),
    ),
    Trial(
        'OpenSim walk (60 Hz)',
        60.0,
        (
            *('--trc', str(WALK / 'subject01_walk1.trc')),
            *('--model', str(WALK / 'OutputReference' / 'subject01_simbody.osim')),
            *('--grf', str(WALK / 'subject01_walk1_grf.mot')),
            *('--loads', str(WALK / 'subject01_walk1_grf.xml')),
        ),
    ),
)
#: each graph as node processes, then all of it in one process (--one-process)
TRIALS = (
    *NODE_PROCESSES,
    *(
        replace(t, name=f'{t.name}, one process', arguments=(*t.arguments, '--one-process'))
        for t in NODE_PROCESSES
    ),
)


@dataclass(slots=True)
class Arrivals:
    """When each frame came on each topic, s (monotonic clock), pass by pass.

    A topic's passes are counted on its own stream (its stamps go back at each
    loop), so an output late by more than a pass still meets its own markers.
    """

    lock: threading.Lock = field(default_factory=threading.Lock)
    markers: list[dict[int, float]] = field(default_factory=list)  # per pass: stamp ns -> s
    outputs: dict[str, list[tuple[int, int, float]]] = field(default_factory=dict)
    solve: list[float] = field(default_factory=list)  # the muscle node's solve time, s
    last: dict[str, int] = field(default_factory=dict)  # each topic's last stamp, ns
    passes: dict[str, int] = field(default_factory=dict)  # each topic's pass so far

    def _pass(self, topic: str, stamp: int) -> int:
        if stamp <= self.last.get(topic, -1) or topic not in self.passes:
            self.passes[topic] = self.passes.get(topic, -1) + 1
        self.last[topic] = stamp
        return self.passes[topic]

    def marker(self, stamp: int) -> None:
        now = time.monotonic()
        with self.lock:
            if self._pass('markers', stamp) == len(self.markers):
                self.markers.append({})
            self.markers[-1][stamp] = now

    def output(self, topic: str, stamp: int) -> None:
        now = time.monotonic()
        with self.lock:
            self.outputs.setdefault(topic, []).append((self._pass(topic, stamp), stamp, now))


class Watch(Node):
    """The outside subscriber: notes the arrival of every frame of the four topics.

    The markers, kinematics and torques are taken serialized, their stamps
    read off the header (:func:`kinestream.core.bag.topics.header_stamp_ns`),
    so that the watch costs the two cores it shares with the graph as little
    as it can; the muscle forces are decoded for their solve time.
    """

    def __init__(self, context: Context, arrivals: Arrivals) -> None:
        super().__init__('latency_watch', context=context)
        self.arrivals = arrivals

        def noted(topic: str):  # noqa: ANN202 - a subscription callback
            return lambda data: arrivals.output(topic, header_stamp_ns(data))

        self.create_subscription(
            MarkerFrame,
            graph.MARKERS.name,
            lambda data: arrivals.marker(header_stamp_ns(data)),
            qos_profile(graph.MARKERS.qos),
            raw=True,
        )
        self.create_subscription(
            JointKinematics,
            graph.KINEMATICS.name,
            noted('kinematics'),
            qos_profile(graph.KINEMATICS.qos),
            raw=True,
        )
        self.create_subscription(
            JointState,
            graph.TORQUES.name,
            noted('torques'),
            qos_profile(graph.TORQUES.qos),
            raw=True,
        )
        self.create_subscription(
            MuscleForces, graph.MUSCLES.name, self._forces, qos_profile(graph.MUSCLES.qos)
        )

    def _forces(self, message: MuscleForces) -> None:
        stamp = message.header.stamp
        self.arrivals.output('forces', stamp.sec * 1_000_000_000 + stamp.nanosec)
        self.arrivals.solve.append(message.solve_time)


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of process ``pid`` so far, s (0 once it is gone)."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def idle_seconds() -> float:
    """Idle time of all cores since boot, s (/proc/stat, idle + iowait)."""
    fields = Path('/proc/stat').read_text().split('\n', 1)[0].split()[1:]
    return (int(fields[3]) + int(fields[4])) / os.sysconf('SC_CLK_TCK')


def percentiles(values: list[float]) -> str:
    """Median, p99 and max of ``values`` (s) in ms, or a dash."""
    if not values:
        return '      -        -        -'
    p50, p99, top = np.percentile(np.asarray(values) * 1e3, [50, 99, 100])
    return f'{p50:7.2f}  {p99:7.2f}  {top:7.2f}'


def report(trial: Trial, arrivals: Arrivals, spare: str) -> bool:
    """Print the trial's stages and drops; whether it met the target."""
    lag = (WINDOW - 1) // 2
    # the complete passes: not the first (the watch may have missed its start), not the last
    complete = range(1, len(arrivals.markers) - 1)
    arrival: dict[str, dict[tuple[int, int], float]] = {
        topic: {(p, s): t for p, s, t in rows} for topic, rows in arrivals.outputs.items()
    }
    anchors: dict[tuple[int, int], float] = {}
    for p in complete:
        stamps = sorted(arrivals.markers[p])
        for i in range(lag, len(stamps) - lag):
            anchors[p, stamps[i]] = arrivals.markers[p][stamps[i + lag]]
    print(f'\n{trial.name}: {len(complete)} complete passes of {len(arrivals.markers[1])} frames')
    print(f'  {"stage (beyond the declared lag)":34}  median      p99      max   ms')
    p99 = {}
    for label, start, end in STAGES:
        values = [
            t - (anchors[key] if start is None else arrival[start][key])
            for key, t in arrival.get(end, {}).items()
            if key in anchors and (start is None or key in arrival[start])
        ]
        p99[label] = float(np.percentile(values, 99)) * 1e3 if values else np.inf
        print(f'  {label:34} {percentiles(values)}')
    # of the passes each output stream went beyond (the last ones may not have come yet)
    drops, expected = {}, {}
    for topic, seen in arrival.items():
        done = {k for k in anchors if k[0] < arrivals.passes.get(topic, 0)}
        expected[topic] = len(done)
        drops[topic] = len(done - set(seen))
    print(
        '  frames dropped: '
        + ', '.join(f'{t} {n} of {expected[t]}' for t, n in drops.items())
        + ' (the passes each output went beyond)'
    )
    total = sorted(
        (anchors[k], t - anchors[k]) for k, t in arrival.get('forces', {}).items() if k in anchors
    )
    if total:
        fifths = np.array_split(np.array([d for _, d in total]) * 1e3, 5)
        print(
            '  markers -> forces by fifth of the run, median: '
            + ', '.join(f'{np.median(f):.2f}' for f in fifths)
            + '; p99: '
            + ', '.join(f'{np.percentile(f, 99):.2f}' for f in fifths)
            + ' ms'
        )
        # where in its pass each of the slowest 1% of frames is (frame index in the pass)
        late = sorted(
            ((t - anchors[k], k) for k, t in arrival.get('forces', {}).items() if k in anchors),
            reverse=True,
        )[: max(len(total) // 100, 1)]
        where = sorted({sorted(arrivals.markers[p]).index(stamp) for _, (p, stamp) in late})
        passes = sorted({p for _, (p, _) in late})
        print(f'  the slowest 1% of frames are in passes {passes} (of {len(complete)})')
        print(f'    at these frames of their pass: {where}')
    print(f'  muscle node solve time {percentiles(arrivals.solve)} ms (median, p99, max)')
    print(f'  machine: {spare}')
    met = all(n == 0 for n in drops.values()) and p99['markers -> forces'] <= TARGET_P99
    print(
        f'  target (no frame dropped, p99 <= {TARGET_P99:g} ms beyond the lag): '
        + ('met' if met else 'NOT met')
    )
    return met


def run(trial: Trial, seconds: float, context: Context) -> bool:
    """Run the trial's graph looped for ``seconds`` under the watch; whether it met the target."""
    arrivals = Arrivals()
    watch = Watch(context, arrivals)
    executor = EventsExecutor(context=context)
    executor.add_node(watch)
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    command = [
        sys.executable,
        *('-m', 'kinestream.launch.gait_pipeline', *trial.arguments),
        *('--muscles', 'polynomial', '--p', '2', '--window', str(WINDOW), '--rate', '1'),
        '--loop',
    ]
    launch = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 600.0
        while not arrivals.outputs.get('forces') and launch.poll() is None:
            if time.monotonic() > deadline:
                msg = f'{trial.name}: no muscle forces within 600 s'
                raise RuntimeError(msg)
            time.sleep(0.1)
        nodes = node_processes(launch.pid)
        cpu = {pid: cpu_seconds(pid) for pid in nodes}
        watched = cpu_seconds(os.getpid())
        idle, begun = idle_seconds(), time.monotonic()
        while launch.poll() is None and time.monotonic() < begun + seconds:
            time.sleep(0.2)
        span = time.monotonic() - begun
        spare = (idle_seconds() - idle) / span
        used = {
            nodes[pid].rsplit('.', 1)[-1]: (cpu_seconds(pid) - cpu[pid]) / span for pid in nodes
        }
        watch_share = (cpu_seconds(os.getpid()) - watched) / span
    finally:
        launch.send_signal(signal.SIGINT)
        _, stderr = launch.communicate(timeout=60)
        stop.set()
        spinner.join(10)
        executor.shutdown()
        watch.destroy_node()
    if launch.returncode not in {0, 130, -signal.SIGINT}:
        msg = f'{trial.name}: the graph exited with {launch.returncode}\n{stderr[-4000:]}'
        raise RuntimeError(msg)
    cores = os.cpu_count() or 1
    busy = ', '.join(f'{name} {share:.0%}' for name, share in sorted(used.items()))
    text = (
        f'{spare:.2f} of {cores} cores idle over {span:.0f} s; node CPU (of one core): {busy}; '
        f'the watch {watch_share:.0%}'
    )
    return report(trial, arrivals, text)


def machine_speed() -> str:
    """The side step's inverse kinematics in this process, ms a frame: how fast the host is now.

    Each frame solved back to back, then with the 5 ms of a 200 Hz frame between
    frames (as a node runs it: caches cold at each frame). On this VM the same
    code has taken from about 0.8 to 1.9 ms a frame between runs.
    """
    capture = read_c3d(DATA / 'custom' / 'ChgtDirection04.c3d')
    osim = read_custom_model(DATA / 'custom' / 'SideStep_Processed' / 'BiomechanicalModel.mat')
    ik = model_inverse_kinematics(osim.osim, capture.markers.labels)
    targets = capture.markers.positions[:, ik.columns]
    ik.solve(capture.markers.positions)  # the kernels loaded, the first frame remembered
    figures = []
    for pause in (0.0, 1.0 / 200.0):
        start, spent, previous = time.monotonic(), 0.0, None
        for i, frame in enumerate(targets):
            began = time.perf_counter()
            previous = ik.track(frame, previous)
            spent += time.perf_counter() - began
            if pause:
                time.sleep(max(start + (i + 1) * pause - time.monotonic(), 0.0))
        figures.append(spent / len(targets) * 1e3)
    return (
        f"the side step's IK in this process {figures[0]:.2f} ms a frame back to back, "
        f'{figures[1]:.2f} ms paced at 200 Hz'
    )


def main(argv: list[str] | None = None) -> int:
    """Run each trial; print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n', 1)[0])
    parser.add_argument('--seconds', type=float, default=60.0, help='looped run per trial, s')
    parser.add_argument('--trial', default='', help='only the trials whose name has this')
    args = parser.parse_args(argv)
    logging.disable(logging.WARNING)  # the capture's markers the model lacks, said once each
    environment, _ = network_environment(os.environ)
    os.environ.update(environment)
    context = Context()
    rclpy.init(context=context)
    try:
        print(
            f'latency, markers to muscle forces at rate 1 ({os.cpu_count()} cores, '
            f'window {WINDOW}: lag {(WINDOW - 1) // 2} frames), {args.seconds:g} s looped per trial'
        )
        for trial in [t for t in TRIALS if args.trial in t.name]:
            print(f'\nhost speed before {trial.name}: {machine_speed()}')
            run(trial, args.seconds, context)
    finally:
        rclpy.try_shutdown(context=context)
    return 0


if __name__ == '__main__':
    sys.exit(main())
