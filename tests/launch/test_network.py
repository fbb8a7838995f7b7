"""The graph is reachable from this host only: loopback sockets, and nothing from another network.

Issue 14: with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST every Fast DDS UDP
socket was bound to 0.0.0.0, and a participant restricted to the machine's
external interface discovered the /ride topics and fed the safety monitor.
No test here sends anything beyond this machine: the sockets are read from
each process's own list, and the outside participant runs in a network
namespace made by the test, linked to the host by a veth pair of its own.
"""

from __future__ import annotations

import ipaddress
import json
import os
import shutil
import signal
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import pytest
from conftest import decoded, gentle_ride, wait_for

from kinestream.launch.processes import graph_environment, node_processes
from kinestream.nodes.network import DECISION_VARIABLE, PROFILE, PROFILE_VARIABLE, RANGE_VARIABLE
from kinestream.nodes.spin import NodeRun, run_nodes

if TYPE_CHECKING:
    from collections.abc import Iterator

INTRUDER = Path(__file__).with_name('intruder.py')
TIMEOUT = 60.0  # s
LOOPBACK = ipaddress.ip_network('127.0.0.0/8')
TABLES = ('udp', 'udp6', 'tcp', 'tcp6')


def process_sockets(pid: int) -> set[tuple[str, str, int]]:
    """(table, local address, port) of each socket the process holds, from its own /proc."""
    inodes = set()
    for fd in Path(f'/proc/{pid}/fd').iterdir():
        try:
            target = str(fd.readlink())
        except OSError:  # closed meanwhile
            continue
        if target.startswith('socket:['):
            inodes.add(target[len('socket:[') : -1])
    sockets = set()
    for table in TABLES:
        lines = Path(f'/proc/{pid}/net/{table}').read_text().splitlines()[1:]
        for line in lines:
            fields = line.split()
            if fields[9] not in inodes:
                continue
            address, port = fields[1].split(':')
            raw = bytes.fromhex(address)
            if len(raw) == 4:  # IPv4, little-endian words
                host = socket.inet_ntop(socket.AF_INET, struct.pack('<I', int(address, 16)))
            else:
                words = struct.unpack('<4I', raw)
                host = socket.inet_ntop(socket.AF_INET6, struct.pack('>4I', *words))
            sockets.add((table, host, int(port, 16)))
    return sockets


def not_loopback(sockets: set[tuple[str, str, int]]) -> set[tuple[str, str, int]]:
    return {s for s in sockets if ipaddress.ip_address(s[1]) not in LOOPBACK}


def watch_sockets(process: subprocess.Popen[str], nodes: set[str]) -> dict[str, set]:
    """Every socket each node process of ``process`` held, looked at until it exits."""
    seen: dict[str, set] = {}
    deadline = time.monotonic() + TIMEOUT
    while process.poll() is None:
        if time.monotonic() > deadline:
            pytest.fail(f'the graph did not finish within {TIMEOUT} s')
        for pid, module in node_processes(process.pid).items():
            try:
                seen.setdefault(module.rsplit('.', 1)[-1], set()).update(process_sockets(pid))
            except (FileNotFoundError, ProcessLookupError):  # it exited meanwhile
                continue
        time.sleep(0.1)
    assert nodes <= set(seen), f'node processes seen: {sorted(seen)}'
    return seen


def test_graph_sockets_are_bound_to_loopback_only(tmp_path: Path) -> None:
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        port = probe.getsockname()[1]
    process = gentle_ride(
        tmp_path, '--duration', '6', '--record', str(tmp_path / 'bag'), '--foxglove', str(port)
    )
    seen = watch_sockets(process, {'ride_replay', 'ride_safety', 'recorder', 'foxglove_bridge'})
    _, stderr = process.communicate()
    assert process.returncode == 0, stderr
    for node, sockets in seen.items():
        assert any(s[0] == 'udp' for s in sockets), f'{node}: no UDP socket: {sockets}'
        assert not_loopback(sockets) == set(), f'{node}: sockets beyond loopback'


def test_node_alone_sockets_are_bound_to_loopback_only() -> None:
    env = {k: v for k, v in os.environ.items() if k not in (PROFILE_VARIABLE, DECISION_VARIABLE)}
    node = subprocess.Popen(
        [sys.executable, '-m', 'kinestream.nodes.ride_safety'],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        udp: set = set()

        def participant() -> bool:
            udp.update(s for s in process_sockets(node.pid) if s[0] == 'udp')
            return len(udp) >= 3  # discovery, user data, sending

        wait_for(participant, TIMEOUT, "the node's participant", poll=0.1)
        sockets = process_sockets(node.pid)
    finally:
        node.send_signal(signal.SIGINT)
        _, stderr = node.communicate(timeout=TIMEOUT)
    assert not_loopback(sockets) == set(), stderr
    assert 'warning' not in stderr


def test_open_discovery_range_is_a_choice_with_a_warning(capsys, monkeypatch) -> None:
    for variable in (PROFILE_VARIABLE, DECISION_VARIABLE):  # set first: restored after the test
        monkeypatch.setenv(variable, '')
        monkeypatch.delenv(variable)
    monkeypatch.setenv(RANGE_VARIABLE, 'LOCALHOST')
    env = graph_environment()
    assert env[PROFILE_VARIABLE] == str(PROFILE)
    assert capsys.readouterr().err == ''
    for choice in ('SUBNET', 'SYSTEM_DEFAULT'):
        env = graph_environment(choice)
        assert env[RANGE_VARIABLE] == choice
        assert PROFILE_VARIABLE not in env
        assert f'{RANGE_VARIABLE}={choice}: the graph is open to the network' in (
            capsys.readouterr().err
        )
    # a node run alone, told SUBNET by the environment: no profile, the same warning
    monkeypatch.setenv(RANGE_VARIABLE, 'SUBNET')

    def refuse() -> None:
        msg = 'no node here'
        raise ValueError(msg)

    assert run_nodes([NodeRun(refuse, 'alone')], []) == 1
    assert os.environ[RANGE_VARIABLE] == 'SUBNET'
    assert PROFILE_VARIABLE not in os.environ
    assert 'alone: warning: ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET' in capsys.readouterr().err


def veth_subnet() -> ipaddress.IPv4Network:
    """A /30 in 10.200.0.0/16 that no interface of this host is on."""
    taken = subprocess.run(
        ['ip', '-4', '-o', 'addr'], capture_output=True, text=True, check=True
    ).stdout
    for third in range(os.getpid() % 200, 256):
        subnet = ipaddress.ip_network(f'10.200.{third}.0/30')
        if f'10.200.{third}.' not in taken:
            return subnet
    pytest.fail('no free /30 in 10.200.0.0/16 for the veth pair')


def ip(*args: str) -> None:
    result = subprocess.run(['ip', *args], capture_output=True, text=True, check=False)
    if result.returncode:
        pytest.fail(f'ip {" ".join(args)}: {result.stderr.strip()}')


@pytest.fixture
def namespace() -> Iterator[tuple[str, str]]:
    """A network namespace linked to the host by a veth pair: its name and the host's address."""
    if os.geteuid() != 0 or shutil.which('ip') is None:
        pytest.fail('this test makes a network namespace: it needs root and iproute2 (ip netns)')
    name = f'ks{os.getpid()}'
    subnet = veth_subnet()
    host, inside = (str(a) for a in list(subnet.hosts())[:2])
    ip('netns', 'add', name)
    try:
        ip('link', 'add', f'{name}h', 'type', 'veth', 'peer', 'name', f'{name}n')
        ip('link', 'set', f'{name}n', 'netns', name)
        ip('addr', 'add', f'{host}/30', 'dev', f'{name}h')
        ip('link', 'set', f'{name}h', 'up')
        ip('netns', 'exec', name, 'ip', 'addr', 'add', f'{inside}/30', 'dev', f'{name}n')
        ip('netns', 'exec', name, 'ip', 'link', 'set', f'{name}n', 'up')
        ip('netns', 'exec', name, 'ip', 'link', 'set', 'lo', 'up')
        yield name, host
    finally:
        subprocess.run(['ip', 'link', 'del', f'{name}h'], capture_output=True, check=False)
        subprocess.run(['ip', 'netns', 'del', name], capture_output=True, check=False)


def intruder(namespace: str, host: str, seconds: float) -> subprocess.Popen[str]:
    """The probe in the namespace: the whole network range, the host's veth as its peer."""
    env = {k: v for k, v in os.environ.items() if k not in (PROFILE_VARIABLE, DECISION_VARIABLE)}
    env |= {RANGE_VARIABLE: 'SUBNET', 'ROS_STATIC_PEERS': host}
    return subprocess.Popen(
        ['ip', 'netns', 'exec', namespace, sys.executable, str(INTRUDER), 'probe', str(seconds)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def report(process: subprocess.Popen[str]) -> dict:
    stdout, stderr = process.communicate(timeout=TIMEOUT)
    assert process.returncode == 0, stderr
    return json.loads(stdout.strip().splitlines()[-1])


def test_graph_is_out_of_reach_of_another_network(namespace, tmp_path: Path) -> None:
    name, host = namespace
    # the control: a participant as rmw_fastrtps's own LOCALHOST makes it (sockets on 0.0.0.0)
    # is found and fed from the namespace; so the probe would find a graph that could be
    env = {k: v for k, v in os.environ.items() if k not in (PROFILE_VARIABLE, DECISION_VARIABLE)}
    control = subprocess.Popen(
        [sys.executable, str(INTRUDER), 'host', '30'],
        env=env | {RANGE_VARIABLE: 'LOCALHOST'},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    probe = report(intruder(name, host, 30.0))
    assert report(control)['received'] == probe['sent'] == 20
    assert 'host_control' in probe['nodes']
    # the graph, kinestream's way: nothing of it is seen or fed from the namespace
    bag = tmp_path / 'bag'
    graph = gentle_ride(tmp_path, '--duration', '12', '--record', str(bag))
    try:
        wait_for(bag.is_dir, TIMEOUT, 'the graph (the recorder taking its topics)')
        probe = report(intruder(name, host, 8.0))
        _, stderr = graph.communicate(timeout=TIMEOUT)
    finally:
        if graph.poll() is None:
            graph.send_signal(signal.SIGINT)
            graph.communicate(timeout=TIMEOUT)
    assert graph.returncode == 0, stderr
    assert probe == {'nodes': [], 'subscribers': 0, 'sent': 0}
    accels = decoded(bag, '/ride/seat_accel')
    verdicts = [v for v in decoded(bag, '/ride/safety') if not v.stale]
    assert len(verdicts) == len(accels) == 1201
    assert verdicts[-1].rejected_samples == 0
    assert max(v.header.stamp.sec for v in verdicts) < 1_000_000
