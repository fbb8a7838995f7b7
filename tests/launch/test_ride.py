"""launch_scripts/ride.py as a user runs it: node processes, a real bag read back independently."""

from __future__ import annotations

import json
import signal
import socket
import struct
import sys
import time
from subprocess import PIPE, Popen
from typing import TYPE_CHECKING

import numpy as np
import pytest
from conftest import decoded, run_script
from websockets.sync.client import connect

from kinestream.core.bag.cdr import deserialize
from kinestream.core.ride.envelope import EAGER_2016, evaluate
from kinestream.core.ride.parameters import STANDARD_GRAVITY

if TYPE_CHECKING:
    import subprocess
    from pathlib import Path


def ride(data: Path, *args: str, record: Path | None = None) -> subprocess.CompletedProcess[str]:
    """ride.py on the shared WINX description at rate 0 (recording into ``record``)."""
    recording = ['--record', str(record)] if record is not None else []
    ride_file = str(data / 'winx' / 'winx_ride.json')
    return run_script('ride.py', '--ride', ride_file, '--rate', '0', *recording, *args)


def test_ride_records_and_summarises(tmp_path: Path, data: Path) -> None:
    bag = tmp_path / 'bag'
    result = ride(data, '--duration', '6', '--summary', record=bag)
    assert result.returncode == 0, result.stderr
    assert 'ride safety: UNSAFE over 6.0 s at 100 Hz' in result.stdout
    assert 'monitor: ERROR' in result.stdout
    accels = decoded(bag, '/ride/seat_accel')
    # one verdict per sample, the last one included (the watchdog may add stale ones, before
    # the first sample: the recorder waits for the last sample's stamp, not for a count)
    verdicts = [v for v in decoded(bag, '/ride/safety') if not v.stale]
    assert len(accels) == len(verdicts) == 601
    assert verdicts[-1].samples == 601
    force = np.array([[a.accel.linear.x, a.accel.linear.y, a.accel.linear.z] for a in accels])
    offline = evaluate(EAGER_2016, force / STANDARD_GRAVITY, 0.01)
    np.testing.assert_allclose(verdicts[-1].violated_time, offline.violated_seconds, atol=1e-9)
    online = np.array([v.side_violated for v in verdicts])
    np.testing.assert_array_equal(online, offline.violated)
    assert decoded(bag, '/diagnostics')
    # the recording replayed as a sampled trajectory: the same ride again, within the spline's error
    again = tmp_path / 'again'
    result = ride(data, '--trajectory', str(bag), record=again)
    assert result.returncode == 0, result.stderr
    replayed = decoded(again, '/ride/seat_accel')
    assert len(replayed) == len(accels)
    force_again = np.array(
        [[a.accel.linear.x, a.accel.linear.y, a.accel.linear.z] for a in replayed]
    )
    np.testing.assert_allclose(force_again[10:-10], force[10:-10], atol=0.05)  # m/s^2 of ~50


def test_ride_at_rate_0_is_never_stale(tmp_path: Path, data: Path) -> None:
    # 2501 samples: the replay pauses for its subscribers' acknowledgements after 2000
    # messages of a topic (at 19.99 s), which the watchdog took for a stale stream
    bag = tmp_path / 'bag'
    result = ride(data, '--duration', '25', record=bag)
    assert result.returncode == 0, result.stderr
    verdicts = decoded(bag, '/ride/safety')
    assert [v for v in verdicts if not v.stale][-1].samples == 2501
    # the watchdog's only word: before the first sample, when nothing is known yet
    assert [v.message for v in verdicts if v.stale and v.samples] == []
    messages = {d.status[0].message for d in decoded(bag, '/diagnostics')}
    assert {m for m in messages if 'stale' in m} <= {'acceleration stream stale: no sample yet'}
    # the monitor's time beyond the envelope: each sample once, fewer than the sides' sum, as
    # the offline evaluation of the recorded accelerations counts it
    accels = decoded(bag, '/ride/seat_accel')
    force = np.array([[a.accel.linear.x, a.accel.linear.y, a.accel.linear.z] for a in accels])
    beyond = evaluate(EAGER_2016, force / STANDARD_GRAVITY, 0.01).beyond_seconds
    final = [v for v in verdicts if not v.stale][-1]
    assert final.beyond_time == pytest.approx(beyond, abs=1e-9)
    last = next(line for line in result.stdout.splitlines() if line.startswith('monitor:'))
    assert f'beyond the envelope: {beyond:.2f} s on some side' in last
    assert beyond < sum(final.violated_time)


def test_ride_slower_than_real_time_is_never_stale(tmp_path: Path, data: Path) -> None:
    # at rate 0.25 a sample comes every 4 periods of wall time, past the real-time limit of 3
    bag = tmp_path / 'bag'
    result = ride(data, '--duration', '1', '--rate', '0.25', record=bag)
    assert result.returncode == 0, result.stderr
    verdicts = decoded(bag, '/ride/safety')
    assert [v for v in verdicts if not v.stale][-1].samples == 101
    assert [v.message for v in verdicts if v.stale and v.samples] == []


def test_ride_params_safe_profile(tmp_path: Path, data: Path) -> None:
    params = tmp_path / 'gentle.json'
    # the full envelope's optimum found by differential evolution (bench/ride.py)
    params.write_text(
        json.dumps(
            {
                'alpha_s': 0.2629,
                'omega_s': 1.7463,
                'omega_1': 1.416,
                'omega_5': 0.1463,
                'omega_6': 3.6377,
            }
        )
    )
    bag = tmp_path / 'bag'
    result = ride(data, '--params', str(params), '--duration', '10', record=bag)
    assert result.returncode == 0, result.stderr
    assert 'ride safety: SAFE over 10.0 s' in result.stdout
    verdicts = decoded(bag, '/ride/safety')
    assert not any(v.violation for v in verdicts)


def test_ride_singular_profile_fails_clearly(tmp_path: Path, data: Path) -> None:
    params = tmp_path / 'far.json'
    params.write_text('{"alpha_s": 0.45}')
    result = ride(data, '--params', str(params), record=tmp_path / 'bag')
    assert result.returncode == 1
    assert 'singularity' in result.stderr
    assert 'refusing the trajectory' in result.stderr


def test_ride_unknown_parameter_is_named(tmp_path: Path, data: Path) -> None:
    params = tmp_path / 'typo.json'
    params.write_text('{"omega_2": 1.0}')
    result = ride(data, '--params', str(params))
    assert result.returncode == 1
    assert 'omega_2' in result.stderr


def safety_channel(ws) -> dict:
    """The channel of /ride/safety, from the server's advertisements."""
    while True:
        message = ws.recv(timeout=30)
        if isinstance(message, str) and json.loads(message).get('op') == 'advertise':
            for advertised in json.loads(message)['channels']:
                if advertised['topic'] == '/ride/safety':
                    return advertised


def test_ride_live_in_foxglove(data: Path) -> None:
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        port = probe.getsockname()[1]
    ride_file = str(data / 'winx' / 'winx_ride.json')
    process = Popen(
        [
            sys.executable,
            '-m',
            'kinestream.launch.ride',
            '--ride',
            ride_file,
            '--loop',
            '--foxglove',
            str(port),
        ],
        stdout=PIPE,
        stderr=PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                ws = connect(f'ws://127.0.0.1:{port}', subprotocols=['foxglove.sdk.v1'])
                break
            except OSError:
                if time.monotonic() > deadline or process.poll() is not None:
                    raise
                time.sleep(0.2)
        with ws:
            safety_channel(ws)
        # subscribe on a connection made once the channel exists: foxglove-sdk 0.30 can answer
        # a subscription to a channel advertised a moment before with "unknown channel"
        with connect(f'ws://127.0.0.1:{port}', subprotocols=['foxglove.sdk.v1']) as ws:
            channel = safety_channel(ws)
            subscription = {'id': 1, 'channelId': channel['id']}
            ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [subscription]}))
            while True:
                frame = ws.recv(timeout=30)
                if isinstance(frame, bytes) and frame[0] == 1:
                    assert struct.unpack_from('<I', frame, 1)[0] == 1
                    verdict = deserialize(bytes(frame[13:]), channel['schemaName'])
                    assert verdict.level in {0, 1, 2}
                    break
    finally:
        process.send_signal(signal.SIGINT)
        process.communicate(timeout=30)
    assert process.returncode == 130
