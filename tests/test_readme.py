"""The README's architecture section names what the tree holds, and nothing it does not."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).parents[1]
README = (ROOT / 'README.md').read_text()
SECTION = README[
    README.index('## Architecture\n') : README.index('\n## ', README.index('## Architecture\n') + 1)
]
NAMED = set(re.findall(r'`([^`]+)`', SECTION))


def test_readme_architecture_names_every_folder_of_core() -> None:
    folders = {p.parent.name for p in (ROOT / 'core').glob('*/__init__.py')}
    assert {f'{f}/' for f in folders} <= NAMED


def test_readme_architecture_names_every_node_and_launch_script() -> None:
    for folder in ('nodes', 'launch_scripts'):
        runnable = {
            p.stem
            for p in (ROOT / folder).glob('*.py')
            if re.search(r'^def main\(', p.read_text(), re.MULTILINE)
        }
        missing = {s for s in runnable if s not in NAMED and f'{s}.py' not in NAMED}
        assert not missing, folder


def test_readme_architecture_names_only_files_that_exist() -> None:
    files = {
        p.name
        for folder in ('core', 'nodes', 'launch_scripts', 'tools')
        for p in (ROOT / folder).rglob('*')
        if p.is_file()
    }
    packages = {p.parent.name for p in (ROOT / 'core').rglob('__init__.py')}
    for name in NAMED:
        if re.fullmatch(r'[a-z_]+\.(py|xml)', name):
            assert name in files, name
        elif re.fullmatch(r'[a-z_]+/', name):
            assert (ROOT / name).is_dir() or name[:-1] in packages, name
