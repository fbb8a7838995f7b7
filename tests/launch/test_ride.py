"""launch_scripts/ride.py as a user runs it: node processes, a real bag read back independently."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from kinestream.core.ride.envelope import EAGER_2016, evaluate
from kinestream.core.ride.seat import STANDARD_GRAVITY

ROOT = Path(__file__).parents[2]
TIMEOUT = 120  # s


def ride(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, str(ROOT / 'launch_scripts' / 'ride.py'), *args],
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
        check=False,
    )


def decoded(bag: Path, topic: str) -> list:
    """Every message of ``topic`` in the bag, decoded by mcap-ros2 (not the project's reader)."""
    messages = []
    for path in sorted(bag.glob('*.mcap')):
        with path.open('rb') as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            messages += [m for _, _, _, m in reader.iter_decoded_messages(topics=[topic])]
    return messages


def test_ride_records_and_summarises(tmp_path: Path, data: Path) -> None:
    bag = tmp_path / 'bag'
    result = ride(
        '--ride',
        str(data / 'winx' / 'winx_ride.json'),
        '--duration',
        '6',
        '--rate',
        '0',
        '--record',
        str(bag),
        '--summary',
    )
    assert result.returncode == 0, result.stderr
    assert 'ride safety: UNSAFE over 6.0 s at 100 Hz' in result.stdout
    assert 'monitor: ERROR' in result.stdout
    accels = decoded(bag, '/ride/seat_accel')
    verdicts = decoded(bag, '/ride/safety')
    assert len(accels) == len(verdicts) == 601
    force = np.array([[a.accel.linear.x, a.accel.linear.y, a.accel.linear.z] for a in accels])
    offline = evaluate(EAGER_2016, force / STANDARD_GRAVITY, 0.01)
    np.testing.assert_allclose(verdicts[-1].violated_time, offline.violated_seconds, atol=1e-9)
    online = np.array([v.side_violated for v in verdicts])
    np.testing.assert_array_equal(online, offline.violated)
    assert decoded(bag, '/diagnostics')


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
    result = ride(
        '--ride',
        str(data / 'winx' / 'winx_ride.json'),
        '--params',
        str(params),
        '--duration',
        '10',
        '--rate',
        '0',
        '--record',
        str(bag),
    )
    assert result.returncode == 0, result.stderr
    assert 'ride safety: SAFE over 10.0 s' in result.stdout
    verdicts = decoded(bag, '/ride/safety')
    assert not any(v.violation for v in verdicts)


def test_ride_singular_profile_fails_clearly(tmp_path: Path, data: Path) -> None:
    params = tmp_path / 'far.json'
    params.write_text('{"alpha_s": 0.45}')
    result = ride(
        '--ride',
        str(data / 'winx' / 'winx_ride.json'),
        '--params',
        str(params),
        '--rate',
        '0',
        '--record',
        str(tmp_path / 'bag'),
    )
    assert result.returncode == 1
    assert 'singularity' in result.stderr
    assert 'refusing the trajectory' in result.stderr


def test_ride_unknown_parameter_is_named(tmp_path: Path, data: Path) -> None:
    params = tmp_path / 'typo.json'
    params.write_text('{"omega_2": 1.0}')
    result = ride('--ride', str(data / 'winx' / 'winx_ride.json'), '--params', str(params))
    assert result.returncode == 1
    assert 'omega_2' in result.stderr
