"""Errors as a user meets them: one clear line naming the file, field or node, no traceback."""

from __future__ import annotations

import subprocess
import sys
from typing import TYPE_CHECKING

import pytest
from conftest import run_script

if TYPE_CHECKING:
    from pathlib import Path


def kinestream(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, '-m', 'kinestream.launch.cli', *args],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def test_ride_profile_too_fast_is_named_not_an_overflow(tmp_path: Path, data: Path) -> None:
    profile = tmp_path / 'fast.json'
    profile.write_text('{"omega_s": 1e308}')
    ride = str(data / 'winx' / 'winx_ride.json')
    result = run_script('ride.py', '--ride', ride, '--params', str(profile), '--rate', '0')
    assert result.returncode == 1
    assert (
        f'ride_replay: {profile}: ride profile: alpha_s = 0.3, omega_s = 1e+308 rad/s: the jerk '
        'of the motion, alpha_s omega_s^3, overflows' in result.stderr
    )
    assert 'ride.py: ride_replay exited with 1' in result.stderr
    assert 'Traceback' not in result.stderr


def test_gait_pipeline_bad_model_stops_the_graph_without_tracebacks(
    tmp_path: Path, data: Path
) -> None:
    """The model is the GRF table: the nodes that read it say so; the others are stopped quietly
    (they once printed KeyboardInterrupt tracebacks from their imports)."""
    folder = data / 'opensim' / 'gait2392_id'
    model = folder / 'subject01_walk1_grf.mot'
    result = run_script(
        'gait_pipeline.py',
        *('--model', str(model), '--coordinates', str(folder / 'subject01_walk1_ik.mot')),
        *('--grf', str(folder / 'subject01_walk1_grf.mot')),
        *('--loads', str(folder / 'subject01_walk1_grf.xml')),
        *('--rate', '0', '--record', str(tmp_path / 'bag')),
    )
    assert result.returncode == 1
    assert f'{model}: not well-formed XML' in result.stderr
    assert 'gait_pipeline.py: ' in result.stderr
    assert ' exited with 1' in result.stderr
    assert 'Traceback' not in result.stderr
    assert 'KeyboardInterrupt' not in result.stderr


@pytest.mark.parametrize(
    ('command', 'text', 'message'),
    [
        (
            'ride',
            'ride_replay:\n  ros__parameters:\n    durations: 4.0\n',
            'durations: not an option of kinestream ride',
        ),
        (
            'ride',
            'ride_replay:\n  ros__parameters:\n    duration: soon\n',
            "duration: invalid float value: 'soon'",
        ),
        ('ride', 'duration: [1, 2]\n', 'duration: 2: a value too many for --duration'),
        ('ride', 'loop: 1\n', 'loop: 1: a value too many for --loop'),
        ('ride', 'envelope: lax\n', "envelope: invalid choice: 'lax'"),
        ('ride', 'duration: {at: 4}\n', "duration: {'at': 4} is not a parameter value"),
        ('record', 'output: out\nduration: soon\n', "duration: invalid float value: 'soon'"),
        ('gait', 'rate: fast\n', "rate: invalid float value: 'fast'"),
    ],
    ids=['unknown key', 'type', 'list', 'flag value', 'choice', 'mapping', 'record', 'gait'],
)
def test_cli_parameter_file_errors_name_the_file_and_key(
    tmp_path: Path, command: str, text: str, message: str
) -> None:
    params = tmp_path / 'params.yaml'
    params.write_text(text)
    result = kinestream(command, '--params', str(params))
    assert result.returncode == 1
    assert result.stderr.startswith(f'kinestream {command}: {params}: {message}'), result.stderr


def test_cli_command_line_wins_over_a_bad_file_entry(tmp_path: Path, data: Path) -> None:
    """The file's duration is not a number, but the command line gives one: it stands."""
    params = tmp_path / 'params.yaml'
    params.write_text(f'duration: soon\nride: {data / "winx" / "winx_ride.json"}\nrate: 0.0\n')
    result = kinestream('ride', '--params', str(params), '--duration', '0.5')
    assert result.returncode == 0, result.stderr
