"""Several node modules in one process: refusals that name the module or node at fault."""

from __future__ import annotations

import subprocess
import sys
from typing import TYPE_CHECKING

from kinestream.core.graph import RECORDER
from kinestream.launch.processes import write_parameters
from kinestream.nodes.group import main

if TYPE_CHECKING:
    from pathlib import Path

TIMEOUT = 60.0  # s


def test_group_without_modules_prints_its_usage(capsys) -> None:
    assert main(['--ros-args']) == 2
    assert 'usage: python -m kinestream.nodes.group MODULE...' in capsys.readouterr().err


def test_group_unknown_module_is_named(capsys) -> None:
    assert main(['recorder', 'no_such_node', '--ros-args']) == 1
    assert 'group: no_such_node: not a node module of kinestream.nodes' in capsys.readouterr().err


def test_group_module_without_a_node_is_refused(capsys) -> None:
    assert main(['gate']) == 1
    assert 'group: gate: not a node module' in capsys.readouterr().err


def test_group_node_with_a_bad_parameter_is_named(tmp_path: Path) -> None:
    # the EMG node is made first; the recorder, given its parameters by node name, refuses
    # an output that exists
    parameters = tmp_path / 'parameters.yaml'
    parameters.write_text(f"recorder:\n  ros__parameters:\n    output: '{tmp_path}'\n")
    result = subprocess.run(
        [
            *(sys.executable, '-m', 'kinestream.nodes.group', 'emg_envelope', 'recorder'),
            *('--ros-args', '--params-file', str(parameters)),
        ],
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
        check=False,
    )
    assert result.returncode == 1
    assert f'recorder: parameter output: {tmp_path} exists already' in result.stderr
    assert 'Traceback' not in result.stderr


def test_group_string_parameters_stay_strings(tmp_path: Path) -> None:
    # 'n' and 'y' are booleans to ROS unless quoted: the file quotes every string as -p does
    (tmp_path / 'n').mkdir()
    parameters = tmp_path / 'parameters.yaml'
    write_parameters(parameters, [(RECORDER, {'output': 'n', 'topics': ['y', 'z']})])
    result = subprocess.run(
        [
            *(sys.executable, '-m', 'kinestream.nodes.group', 'recorder'),
            *('--ros-args', '--params-file', str(parameters)),
        ],
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
        check=False,
        cwd=tmp_path,
    )
    assert result.returncode == 1
    assert 'recorder: parameter output: n exists already' in result.stderr
    assert 'Traceback' not in result.stderr
