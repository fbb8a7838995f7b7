"""The kinestream command as a user runs it: subcommands, parameter files, reports, export."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import Spinner, wait_for

from kinestream.core.bag.reader import read_decoded
from kinestream.core.capture.opensim_files import read_table

ROOT = Path(__file__).parents[2]
OPENSIM = ROOT / '.venv-opensim' / 'bin' / 'python'
COLUMNS = 'import opensim, sys; print(opensim.TimeSeriesTable(sys.argv[1]).getNumColumns())'
COMMANDS = (
    'replay',
    'record',
    'play',
    'gait',
    'ride',
    'ride-optimize',
    'music-build',
    'report',
    'info',
    'export',
)


def kinestream(*args: str, timeout: float = 180.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, '-m', 'kinestream.launch.cli', *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


@pytest.fixture(scope='module')
def ride_bag(tmp_path_factory: pytest.TempPathFactory, data: Path) -> Path:
    """A 4 s ride recorded through ``kinestream ride`` with a ROS 2 parameter file."""
    directory = tmp_path_factory.mktemp('cli')
    params = directory / 'ride.yaml'
    params.write_text(
        'ride_replay:\n  ros__parameters:\n    duration: 9.0\n    period: 0.02\n'
        f'    ride: {data / "winx" / "winx_ride.json"}\n'
        '    rate: 0.0\n'
    )
    bag = directory / 'bag'
    # the file's duration stands unless the command line says otherwise: 4 s wins over 9
    result = kinestream('ride', '--params', str(params), '--duration', '4', '--record', str(bag))
    assert result.returncode == 0, result.stderr
    assert 'ride safety: UNSAFE over 4.0 s at 50 Hz' in result.stdout
    return bag


def test_cli_is_installed_and_lists_its_subcommands() -> None:
    assert shutil.which('kinestream', path=str(Path(sys.executable).parent))
    result = kinestream('--help')
    assert result.returncode == 0
    for command in COMMANDS:
        assert f'  {command}' in result.stdout


@pytest.mark.parametrize('command', COMMANDS)
def test_cli_subcommand_help(command: str) -> None:
    result = kinestream(command, '--help')
    assert result.returncode == 0, result.stderr
    assert 'usage' in result.stdout


def test_cli_former_spelling_still_runs_the_command() -> None:
    result = kinestream('ride-optimise', '--help')
    assert result.returncode == 0, result.stderr
    assert 'usage: kinestream ride-optimize' in result.stdout


def test_cli_unknown_subcommand() -> None:
    assert kinestream('fly').returncode == 2


def test_cli_bad_parameter_file_is_named(tmp_path: Path) -> None:
    params = tmp_path / 'bad.yaml'
    params.write_text('ride_replay: [1, 2\n')
    result = kinestream('ride', '--params', str(params))
    assert result.returncode == 1
    assert 'bad.yaml' in result.stderr


def test_cli_info_on_every_kind(data: Path, ride_bag: Path) -> None:
    result = kinestream(
        'info',
        str(data / 'custom' / 'ChgtDirection04.c3d'),
        str(data / 'opensim' / 'gait2392_id' / 'subject01_walk1_ik.mot'),
        str(ride_bag),
    )
    assert result.returncode == 0, result.stderr
    assert 'frames:   203 at 200 Hz' in result.stdout
    assert 'force plates: 3 at 1000 Hz' in result.stdout
    assert 'rows:     211 at 60 Hz' in result.stdout
    assert '/ride/seat_accel' in result.stdout
    assert '50.00 Hz' in result.stdout


def test_cli_info_unknown_file(tmp_path: Path) -> None:
    path = tmp_path / 'notes.txt'
    path.write_text('hello')
    result = kinestream('info', str(path))
    assert result.returncode == 1
    assert 'notes.txt' in result.stderr


def test_cli_report_of_a_ride(ride_bag: Path, tmp_path: Path) -> None:
    out = tmp_path / 'report'
    result = kinestream('report', str(ride_bag), '--out', str(out))
    assert result.returncode == 0, result.stderr
    page = (out / 'report.html').read_text()
    for figure in ('ride.png', 'latency.png'):
        assert (out / figure).stat().st_size > 10_000
        assert f'href="{figure}"' in page
    assert 'data:image/png;base64,' in page
    assert 'http' not in page  # nothing from the internet
    assert kinestream('report', str(ride_bag), '--out', str(out)).returncode == 2  # never over


def test_cli_report_of_a_capture(data: Path, tmp_path: Path) -> None:
    bag = tmp_path / 'capture'
    result = kinestream(
        'replay',
        '--c3d',
        str(data / 'custom' / 'ChgtDirection04.c3d'),
        '--rate',
        '0',
        '--record',
        str(bag),
    )
    assert result.returncode == 0, result.stderr
    out = tmp_path / 'report'
    result = kinestream('report', str(bag), '--out', str(out))
    assert result.returncode == 0, result.stderr
    assert (out / 'markers.png').stat().st_size > 10_000
    assert 'markers.png' in (out / 'report.html').read_text()


def test_cli_export_round_trip(ride_bag: Path, tmp_path: Path) -> None:
    table_path = tmp_path / 'ride.mot'
    result = kinestream(
        'export', str(ride_bag), '--topic', '/ride/joint_states', '--out', str(table_path)
    )
    assert result.returncode == 0, result.stderr
    recorded = [m for _, _, m in read_decoded(ride_bag, topics=['/ride/joint_states'])]
    table = read_table(table_path)
    assert table.columns[1:] == tuple(recorded[0].name)
    assert not table.in_degrees
    np.testing.assert_allclose(
        table.data[:, 1:], [m.position for m in recorded], rtol=1e-9, atol=1e-12
    )
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in recorded]
    np.testing.assert_allclose(table.times, stamps, atol=1e-9)
    if OPENSIM.exists():  # OpenSim's own reader, where the bench venv has it
        check = subprocess.run(
            [
                str(OPENSIM),
                '-c',
                (
                    'import opensim, sys; t = opensim.TimeSeriesTable(sys.argv[1]); '
                    'print(t.getNumRows(), t.getNumColumns())'
                ),
                str(table_path),
            ],
            capture_output=True,
            text=True,
            timeout=120,
            check=False,
        )
        assert check.returncode == 0, check.stderr
        assert check.stdout.split() == [str(len(recorded)), str(len(recorded[0].name))]
    csv_path = tmp_path / 'safety.csv'
    result = kinestream('export', str(ride_bag), '--topic', '/ride/safety', '--out', str(csv_path))
    assert result.returncode == 0, result.stderr
    header = csv_path.read_text().splitlines()[0].split(',')
    assert header[:3] == ['time', 'level', 'acceleration[0]']


def test_cli_export_wrong_format_is_named(ride_bag: Path, tmp_path: Path) -> None:
    result = kinestream(
        'export', str(ride_bag), '--topic', '/ride/safety', '--out', str(tmp_path / 'x.sto')
    )
    assert result.returncode == 1
    assert 'export it to .csv' in result.stderr
    result = kinestream(
        'export', str(ride_bag), '--topic', '/nope', '--out', str(tmp_path / 'x.csv')
    )
    assert result.returncode == 1
    assert 'no topic /nope' in result.stderr


@pytest.fixture(scope='module')
def gait_bag(tmp_path_factory: pytest.TempPathFactory, data: Path) -> Path:
    """OpenSim's walking trial through inverse dynamics and static optimisation."""
    folder = data / 'opensim' / 'gait2392_id'
    bag = tmp_path_factory.mktemp('gait') / 'bag'
    result = kinestream(
        'gait',
        '--model', str(folder / 'OutputReference' / 'subject01_simbody.osim'),
        '--coordinates', str(folder / 'subject01_walk1_ik.mot'),
        '--grf', str(folder / 'subject01_walk1_grf.mot'),
        '--loads', str(folder / 'subject01_walk1_grf.xml'),
        '--muscles', 'polynomial', '--rate', '0', '--record', str(bag),
        '--compare', str(data / 'opensim' / 'opensim_run_inverse_dynamics.sto'),
        timeout=600,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    # a slow consumer at rate 0 loses nothing: every frame with its ground reactions
    worst = float(result.stdout.rsplit('largest torque difference:', 1)[1].split()[0])
    assert worst < 0.05  # N m, against OpenSim 4.6's ID tool
    return bag


def test_cli_report_of_a_gait_recording(gait_bag: Path, tmp_path: Path, data: Path) -> None:
    out = tmp_path / 'report'
    model = data / 'opensim' / 'gait2392_id' / 'OutputReference' / 'subject01_simbody.osim'
    result = kinestream('report', str(gait_bag), '--out', str(out), '--model', str(model))
    assert result.returncode == 0, result.stderr
    page = (out / 'report.html').read_text()
    for figure in ('kinematics.png', 'muscles.png', 'latency.png'):
        assert (out / figure).stat().st_size > 10_000
        assert f'href="{figure}"' in page
    assert 'late frames' in page
    assert 'dropped frames 0' in page


def test_cli_export_torques_and_muscle_forces(gait_bag: Path, tmp_path: Path) -> None:
    torques = tmp_path / 'torques.sto'
    result = kinestream(
        'export', str(gait_bag), '--topic', '/dynamics/joint_torques', '--out', str(torques)
    )
    assert result.returncode == 0, result.stderr
    table = read_table(torques)
    assert 'hip_flexion_r_moment' in table.columns
    assert 'pelvis_tx_force' in table.columns
    recorded = [m for _, _, m in read_decoded(gait_bag, topics=['/dynamics/joint_torques'])]
    np.testing.assert_allclose(
        table.data[:, 1:], [m.effort for m in recorded], rtol=1e-9, atol=1e-9
    )
    forces = tmp_path / 'forces.sto'
    result = kinestream('export', str(gait_bag), '--topic', '/muscles/forces', '--out', str(forces))
    assert result.returncode == 0, result.stderr
    table = read_table(forces)
    muscles = [m for _, _, m in read_decoded(gait_bag, topics=['/muscles/forces'])]
    assert table.columns[1:] == (*muscles[0].name, *muscles[0].actuator_name)
    np.testing.assert_allclose(
        table.data[:, 1 : 1 + len(muscles[0].name)],
        [m.force for m in muscles],
        rtol=1e-9,
        atol=1e-9,
    )
    if OPENSIM.exists():
        check = subprocess.run(
            [str(OPENSIM), '-c', COLUMNS, str(forces)],
            capture_output=True, text=True, timeout=120, check=False,
        )  # fmt: skip
        assert check.returncode == 0, check.stderr
        assert int(check.stdout) == len(table.columns) - 1


def test_cli_record_live_topics(data: Path, tmp_path: Path, ros_context: object) -> None:
    from subprocess import PIPE, Popen  # noqa: PLC0415

    from rclpy.node import Node  # noqa: PLC0415

    from kinestream_msgs.msg import RideSafety  # noqa: PLC0415

    ride = Popen(
        [sys.executable, '-m', 'kinestream.launch.cli', 'ride', '--ride',
         str(data / 'winx' / 'winx_ride.json'), '--loop'],
        stdout=PIPE, stderr=PIPE, text=True,
    )  # fmt: skip
    watcher = Node('verdict_watcher', context=ros_context)
    seen: list[RideSafety] = []
    watcher.create_subscription(RideSafety, '/ride/safety', seen.append, 10)
    spinner = Spinner(ros_context, [watcher])
    try:
        # the ride's node processes start in a few seconds (more on a loaded machine): record
        # once its verdicts flow, so that the 6 s recorded are 6 s of the ride
        wait_for(lambda: bool(seen), 60.0, 'the ride to publish /ride/safety', poll=0.05)
        bag = tmp_path / 'live'
        result = kinestream(
            'record', '--output', str(bag), '--topics', '/ride/safety', '--duration', '6'
        )
        assert result.returncode == 0, result.stderr
        assert '/ride/safety' in result.stdout
        verdicts = [m for _, _, m in read_decoded(bag, topics=['/ride/safety'])]
        assert len(verdicts) > 50  # 100 Hz for the seconds the ride was on while recording
    finally:
        spinner.stop()
        watcher.destroy_node()
        ride.terminate()
        ride.communicate(timeout=30)
