"""core/ is plain Python and numpy: importing all of it never loads rclpy."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

CORE = Path(__file__).parents[2] / 'core'


def test_core_imports_without_rclpy() -> None:
    modules = sorted(
        'kinestream.core.' + '.'.join(p.relative_to(CORE).with_suffix('').parts)
        for p in CORE.rglob('*.py')
        if p.name != '__init__.py'
    )
    code = (
        'import importlib, sys\n'
        f'for name in {modules!r}:\n'
        '    importlib.import_module(name)\n'
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rpyutils')))\n"
    )
    result = subprocess.run(
        [sys.executable, '-c', code], capture_output=True, text=True, check=True, timeout=60
    )
    assert result.stdout.strip() == '[]'
