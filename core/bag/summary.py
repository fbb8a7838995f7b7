"""A printable summary of a recording: topics, types, message counts, duration, size, where."""

from __future__ import annotations

from pathlib import Path

from kinestream.core.bag.reader import bag_info

KIB = 1024


def _size(n_bytes: int) -> str:
    if n_bytes < KIB:
        return f'{n_bytes} B'
    size = n_bytes / KIB
    for unit in ('KiB', 'MiB'):
        if size < KIB:
            return f'{size:.1f} {unit}'
        size /= KIB
    return f'{size:.1f} GiB'


def bag_summary(bag: Path | str) -> str:
    """Several lines describing the recording at ``bag`` (from its metadata.yaml, or the file)."""
    info = bag_info(bag)
    path = Path(bag).resolve()
    files = path.iterdir() if path.is_dir() else [path]
    size = sum(f.stat().st_size for f in files if f.is_file())
    width = max((len(t.name) for t in info.topics), default=5)
    lines = [
        f'bag:      {path}',
        f'files:    {", ".join(f.name for f in info.files)}',
        f'size:     {_size(size)}',
        f'start:    {info.start / 1e9:.6f} s',
        f'duration: {info.duration / 1e9:.6f} s',
        f'messages: {sum(info.message_counts.values())}',
        'topics:',
    ]
    lines += [
        f'  {t.name:<{width}}  {info.message_counts.get(t.name, 0):>8}  {t.type}'
        for t in info.topics
    ]
    return '\n'.join(lines)
