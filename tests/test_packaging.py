"""One way to import every module: the installed package names, for every tool."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from importlib.metadata import entry_points
from pathlib import Path

ROOT = Path(__file__).parents[1]
SETTINGS = tomllib.loads((ROOT / 'pyproject.toml').read_text())['tool']['setuptools']


def test_packaging_lists_every_folder_of_the_package() -> None:
    folders = SETTINGS['package-dir']
    found = set()
    for package, folder in folders.items():
        for init in (ROOT / folder).rglob('__init__.py'):
            relative = init.parent.relative_to(ROOT / folder)
            found.add('.'.join([package, *relative.parts]))
    assert found == set(SETTINGS['packages'])


def test_packaging_every_node_is_a_console_script() -> None:
    scripts = {e.name: e.value for e in entry_points(group='console_scripts')}
    nodes = [
        p.stem
        for p in (ROOT / 'nodes').glob('*.py')
        if re.search(r'^def main\(', p.read_text(), re.MULTILINE)
    ]
    assert nodes
    for node in nodes:
        name = f'kinestream-{node.replace("_", "-")}'
        assert scripts.get(name) == f'kinestream.nodes.{node}:main', name
        assert (Path(sys.executable).parent / name).is_file(), name


def test_packaging_typecheck_reads_the_folders_under_their_module_names() -> None:
    result = subprocess.run(
        [sys.executable, str(ROOT / 'tools' / 'typecheck.py'), str(ROOT)],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    assert not (ROOT / 'build' / 'mypy').exists()  # no tree of links
