"""Build the ROS 2 interface packages of msgs/ with rosidl and install them into a venv.

Usage: python msgs/build.py --venv .venv [--build-dir build]

Works around the two defects of the ROS 2 wheels described in
shared/docs/ros2-from-pypi.md: exported CMake files that name the wheel
builder's include paths are rewritten to this interpreter's, then every
package is configured, built and installed into the venv prefix.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
from pathlib import Path

PACKAGES = ('kinestream_msgs',)
WHEEL_BUILDER = re.compile(r'/opt/python/cp3\d+-cp3\d+')


def venv_paths(venv: Path) -> tuple[str, str]:
    """Return (Python include dir, numpy include dir) of the venv's interpreter."""
    code = (
        'import sysconfig, numpy; '
        'print(sysconfig.get_paths()["include"]); print(numpy.get_include())'
    )
    out = subprocess.run(
        [str(venv / 'bin' / 'python'), '-c', code],
        check=True,
        capture_output=True,
        text=True,
        env={**os.environ, '_ROS_WHEELS_BOOTSTRAP_COMPLETE': '1'},
    ).stdout.split()
    return out[0], out[1]


def patch_cmake_exports(venv: Path) -> int:
    """Rewrite the wheel builder's include paths in the venv's exported CMake files."""
    py_include, np_include = venv_paths(venv)
    patched = 0
    for path in (venv / 'share').glob('*/cmake/*.cmake'):
        text = path.read_text()
        if '/opt/python/' not in text:
            continue
        new = re.sub(WHEEL_BUILDER.pattern + r'/include/python3\.\d+', py_include, text)
        new = re.sub(
            WHEEL_BUILDER.pattern + r'/lib/python3\.\d+/site-packages/numpy/_core/include',
            np_include,
            new,
        )
        if new != text:
            path.write_text(new)
            patched += 1
    return patched


def build(venv: Path, build_dir: Path, package: str) -> None:
    """Configure, build and install one interface package into the venv prefix."""
    prefix = str(venv)
    env = {
        **os.environ,
        '_ROS_WHEELS_BOOTSTRAP_COMPLETE': '1',
        'LD_LIBRARY_PATH': str(venv / 'lib'),
        'AMENT_PREFIX_PATH': prefix,
        'CMAKE_PREFIX_PATH': prefix,
        'PATH': f'{venv / "bin"}:{os.environ.get("PATH", "")}',
    }
    source = Path(__file__).resolve().parent / package
    target = build_dir / package
    subprocess.run(
        [
            'cmake',
            '-S',
            str(source),
            '-B',
            str(target),
            f'-DCMAKE_INSTALL_PREFIX={prefix}',
            f'-DPython3_EXECUTABLE={venv / "bin" / "python"}',
            '-DBUILD_TESTING=OFF',
            '-DCMAKE_BUILD_TYPE=Release',
        ],
        check=True,
        env=env,
    )
    subprocess.run(['cmake', '--build', str(target), '-j2'], check=True, env=env)
    subprocess.run(['cmake', '--install', str(target)], check=True, env=env)


def main(argv: list[str] | None = None) -> int:
    """Build and install every interface package of msgs/ into the venv; 0 on success."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--venv', type=Path, required=True)
    parser.add_argument('--build-dir', type=Path, default=Path('build'))
    args = parser.parse_args(argv)
    venv = args.venv.resolve()
    patched = patch_cmake_exports(venv)
    print(f'msgs/build.py: rewrote wheel-builder paths in {patched} CMake files')
    for package in PACKAGES:
        build(venv, args.build_dir.resolve(), package)
    return 0


if __name__ == '__main__':
    sys.exit(main())
