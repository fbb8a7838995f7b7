"""Where databases are cached, and that their key covers the code that shapes them."""

from __future__ import annotations

import pkgutil
from pathlib import Path
from typing import TYPE_CHECKING

import kinestream.core.muscles.music as music_package
import kinestream.core.muscles.recruitment as recruitment_package
from kinestream.core.muscles.music.cache import SHAPING_MODULES, default_cache, module_source

if TYPE_CHECKING:
    import pytest


def test_cache_key_covers_every_module_a_database_depends_on() -> None:
    recruitment = {
        f'{recruitment_package.__name__}.{m.name}'
        for m in pkgutil.iter_modules(recruitment_package.__path__)
    }
    assert recruitment <= set(SHAPING_MODULES)
    # of MusIC's own modules, all but the online ones (lookup and recruiter)
    music = {
        f'{music_package.__name__}.{m.name}' for m in pkgutil.iter_modules(music_package.__path__)
    }
    online = {f'{music_package.__name__}.{m}' for m in ('interpolation', 'recruiter')}
    assert music - online <= set(SHAPING_MODULES)
    assert len(set(SHAPING_MODULES)) == len(SHAPING_MODULES)
    core = Path(recruitment_package.__file__).parents[2]
    for name in SHAPING_MODULES:
        source = module_source(name)
        assert source.suffix == '.py'
        assert source.is_relative_to(core)
        assert source.with_suffix('').parts[-1] == name.rpartition('.')[2]


def test_cache_directory_follows_the_environment(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setenv('KINESTREAM_CACHE', str(tmp_path / 'k'))
    monkeypatch.setenv('XDG_CACHE_HOME', str(tmp_path / 'x'))
    assert default_cache() == tmp_path / 'k' / 'music'
    monkeypatch.delenv('KINESTREAM_CACHE')
    assert default_cache() == tmp_path / 'x' / 'kinestream' / 'music'
    monkeypatch.delenv('XDG_CACHE_HOME')
    monkeypatch.setenv('HOME', str(tmp_path / 'home'))
    assert default_cache() == tmp_path / 'home' / '.cache' / 'kinestream' / 'music'
