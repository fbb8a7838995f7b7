"""mypy on the kinestream package as it is installed, from the source folders themselves.

The package's folders are not named as its modules (pyproject.toml's
``package-dir``: ``core/`` is ``kinestream.core``, ``launch_scripts/`` is
``kinestream.launch``), and mypy finds modules by folder name only. This
hands mypy every source file under the module name that mapping gives it
(mypy's build API takes the pairs), with the options of ``[tool.mypy]``, so
that errors name the files of the tree and every import resolves as Python
resolves it once installed.

    python tools/typecheck.py [ROOT]   # ROOT: the project (default: this file's parent's)

Exit code: 0 without errors, 1 with, 2 when mypy itself fails.
"""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

from mypy import build
from mypy.errors import CompileError
from mypy.main import process_options
from mypy.modulefinder import BuildSource


def sources(root: Path) -> list[BuildSource]:
    """Each .py file of the packages pyproject.toml lists, under its installed module name.

    Args:
        root: the project folder (with pyproject.toml).

    Returns:
        One BuildSource per module (packages by their ``__init__.py``).

    Raises:
        ValueError: a listed package without a folder, or a file outside the packages.

    """
    settings = tomllib.loads((root / 'pyproject.toml').read_text())['tool']['setuptools']
    folders = settings['package-dir']
    found = []
    for package in settings['packages']:
        # the folder of a package: its own mapping, or its nearest mapped parent's plus the rest
        parts = package.split('.')
        for k in range(len(parts), 0, -1):
            if (mapped := '.'.join(parts[:k])) in folders:
                folder = root / folders[mapped] / Path(*parts[k:])
                break
        else:
            folder = root / Path(*parts)
        if not (folder / '__init__.py').is_file():
            msg = f'pyproject.toml: package {package}: no {folder / "__init__.py"}'
            raise ValueError(msg)
        found.append(BuildSource(str(folder / '__init__.py'), package))
        found += [
            BuildSource(str(path), f'{package}.{path.stem}')
            for path in sorted(folder.glob('*.py'))
            if path.name != '__init__.py'
        ]
    return found


def main(argv: list[str] | None = None) -> int:
    """Type-check the package; print mypy's messages."""
    args = sys.argv[1:] if argv is None else argv
    root = Path(args[0] if args else Path(__file__).parents[1]).resolve()
    # mypy's own reading of [tool.mypy] (``strict`` included), for this file as a stand-in source
    _, options = process_options(['--config-file', str(root / 'pyproject.toml'), __file__])
    try:
        result = build.build(sources(root), options)
    except (CompileError, ValueError) as err:
        print(f'typecheck: {err}', file=sys.stderr)
        return 2
    for line in result.errors:
        print(line)
    modules = len(result.graph)
    print(f'typecheck: {len(result.errors)} error(s) in the package ({modules} modules read)')
    return 1 if result.errors else 0


if __name__ == '__main__':
    sys.exit(main())
