"""Where MusIC databases are cached, and the key a database is cached under."""

from __future__ import annotations

import hashlib
import importlib.util
import os
import pickle
from pathlib import Path
from typing import TYPE_CHECKING

from kinestream.core.muscles.music.storage import DATABASE_FORMAT

if TYPE_CHECKING:
    from kinestream.core.muscles.recruitment.optimization import StaticOptimization

#: The modules whose source shapes a stored database (its node problems, its
#: layout, its key): the code version, hashed into the key.
SHAPING_MODULES = (
    'kinestream.core.muscles.music.build',
    'kinestream.core.muscles.music.cache',
    'kinestream.core.muscles.music.storage',
    'kinestream.core.muscles.recruitment.active_set',
    'kinestream.core.muscles.recruitment.blocks',
    'kinestream.core.muscles.recruitment.criteria',
    'kinestream.core.muscles.recruitment.highs',
    'kinestream.core.muscles.recruitment.min_max',
    'kinestream.core.muscles.recruitment.optimization',
    'kinestream.core.muscles.recruitment.programme',
    'kinestream.core.muscles.recruitment.solution',
    'kinestream.core.muscles.recruitment.sqp',
    'kinestream.core.muscles.hill',
    'kinestream.core.muscles.paths',
    'kinestream.core.model.actuators',
    'kinestream.core.model.functions',
    'kinestream.core.model.multibody',
    'kinestream.core.model.osim',
)


def default_cache() -> Path:
    """``$KINESTREAM_CACHE/music``, else ``$XDG_CACHE_HOME/kinestream/music`` (~/.cache)."""
    root = os.environ.get('KINESTREAM_CACHE')
    if root:
        return Path(root) / 'music'
    xdg = os.environ.get('XDG_CACHE_HOME') or str(Path.home() / '.cache')
    return Path(xdg) / 'kinestream' / 'music'


def module_source(name: str) -> Path:
    """The source file of module ``name`` (found without running it)."""
    spec = importlib.util.find_spec(name)
    if spec is None or spec.origin is None:
        msg = f'internal error: no source for module {name}'
        raise RuntimeError(msg)
    return Path(spec.origin)


def _code_digest() -> bytes:
    """A hash of the source files whose code shapes a database (the code version)."""
    digest = hashlib.sha256()
    for name in SHAPING_MODULES:
        digest.update(module_source(name).read_bytes())
    return digest.digest()


def database_key(
    optimization: StaticOptimization, density: tuple[int, int], reference_torque: float
) -> str:
    """The cache key: model, muscles, criterion, physiology, settings and code version.

    The code version is a hash of the modules that compute a database
    (:data:`SHAPING_MODULES`: the build, its storage, the recruitment, the
    muscles and their curves, the model), so that a change to any of them
    builds the databases anew.

    Args:
        optimization: the static optimisation the database stands in for.
        density: (k1, k2) grid values per axis.
        reference_torque: |tau_ref|, N m (or N).

    """
    paths = optimization.paths
    multibody = paths.multibody
    digest = hashlib.sha256()
    for part in (
        multibody.model.saveToString().encode(),
        pickle.dumps(
            (multibody.coordinates, multibody.ranges, multibody.locked, paths.muscles),
            protocol=5,
        ),
        repr(
            (
                optimization.criterion,
                optimization.tendons is not None,
                density,
                reference_torque,
                DATABASE_FORMAT,
            )
        ).encode(),
        _code_digest(),
    ):
        digest.update(hashlib.sha256(part).digest())
    return digest.hexdigest()[:32]
