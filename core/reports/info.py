"""What a file holds, for people: a capture (C3D, .trc), a table (.mot, .sto) or a bag.

Captures: frames, rate, duration, markers and their gaps (runs of frames a
marker is missing), force plates, analog channels. Tables: columns, rate,
duration, non-finite values. Bags (a bag directory, or a single .mcap file):
per topic its type, messages, rate (from the log times), span and gaps
(intervals longer than twice the median).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kinestream.core.bag.reader import bag_info, read_messages
from kinestream.core.bag.summary import bag_summary
from kinestream.core.capture.files import read_capture
from kinestream.core.capture.opensim_files import read_table
from kinestream.core.errors import CaptureError

if TYPE_CHECKING:
    import numpy.typing as npt

    from kinestream.core.capture.records import Capture

    FloatArray = npt.NDArray[np.float64]

GAP_FACTOR = 2.0  # an interval this many times the median is a gap
LISTED = 5  # worst markers or gaps listed


def runs(missing: npt.NDArray[np.bool_]) -> list[tuple[int, int]]:
    """(first, length) of each run of true values in ``missing`` (N,)."""
    edges = np.diff(np.concatenate([[0], missing.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return list(zip(starts.tolist(), (ends - starts).tolist(), strict=True))


def capture_info(capture: Capture) -> str:
    """A capture's summary."""
    frames = len(capture.frame_times)
    duration = frames / capture.point_rate
    lines = [
        f'capture:  {capture.source}',
        (
            f'frames:   {frames} at {capture.point_rate:g} Hz ({duration:.3f} s), first frame '
            f'{capture.first_frame}'
        ),
    ]
    markers = capture.markers
    missing = ~markers.valid  # (N, M)
    gaps = [runs(missing[:, m]) for m in range(len(markers.labels))]
    lines.append(
        f'markers:  {len(markers.labels)}; {int(missing.sum())} marker-frames missing in '
        f'{sum(len(g) for g in gaps)} gaps'
    )
    worst = sorted(range(len(gaps)), key=lambda m: -int(missing[:, m].sum()))[:LISTED]
    for m in worst:
        if gaps[m]:
            longest = max(length for _, length in gaps[m])
            lines.append(
                f'  {markers.labels[m]}: {int(missing[:, m].sum())} frames missing, '
                f'{len(gaps[m])} gaps, longest {longest} frames '
                f'({longest / capture.point_rate:.3f} s)'
            )
    plates = capture.force_plates
    if plates is None:
        lines.append('force plates: none')
    else:
        lines.append(
            f'force plates: {len(plates.plates)} at {plates.sampling.rate:g} Hz: '
            + ', '.join(f'{p.name} (type {p.type})' for p in plates.plates)
        )
    analogs = capture.analogs
    if analogs is None:
        lines.append('analogs:  none')
    else:
        lines.append(
            f'analogs:  {len(analogs.labels)} channels at {analogs.sampling.rate:g} Hz: '
            + ', '.join(analogs.labels[:8])
            + (' ...' if len(analogs.labels) > 8 else '')  # noqa: PLR2004 - listed
        )
    return '\n'.join(lines)


def table_info(path: Path) -> str:
    """A .mot or .sto table's summary."""
    table = read_table(path)
    times = table.times
    steps = np.diff(times)
    rate = 1 / float(np.median(steps)) if steps.size else float('nan')
    bad = ~np.isfinite(table.data[:, 1:])
    lines = [
        f'table:    {path}',
        (
            f'rows:     {len(times)} at {rate:g} Hz, {times[0]:.3f} .. {times[-1]:.3f} s'
            f'{" (degrees)" if table.in_degrees else ""}'
        ),
        f'columns:  {len(table.columns) - 1}: '
        + ', '.join(table.columns[1:9])
        + (' ...' if len(table.columns) > 9 else ''),  # noqa: PLR2004 - listed
    ]
    if bad.any():
        columns = [table.columns[1 + c] for c in np.flatnonzero(bad.any(axis=0))]
        lines.append(f'non-finite: {int(bad.sum())} values in {", ".join(columns[:LISTED])}')
    gaps = int(np.sum(steps > GAP_FACTOR * np.median(steps))) if steps.size else 0
    if gaps:
        lines.append(f'gaps:     {gaps} intervals over {GAP_FACTOR:g}x the median step')
    return '\n'.join(lines)


def stream_stats(times: FloatArray) -> tuple[float, int, float]:
    """Rate (Hz, from the median interval), gaps (intervals over twice it), longest interval (s)."""
    steps = np.diff(np.sort(times))
    if not steps.size:
        return float('nan'), 0, 0.0
    median = float(np.median(steps))
    rate = 1 / median if median > 0 else float('inf')
    return rate, int(np.sum(steps > GAP_FACTOR * median)), float(steps.max())


def bag_details(bag: Path) -> str:
    """A bag's summary, with per-topic rates, spans and gaps from its log times."""
    info = bag_info(bag)
    stamps: dict[str, list[int]] = {t.name: [] for t in info.topics}
    for message in read_messages(bag):
        stamps.setdefault(message.topic, []).append(message.log_time)
    lines = [bag_summary(bag), 'streams (log time):']
    width = max((len(t) for t in stamps), default=5)
    for topic, values in stamps.items():
        times = np.array(values, dtype=np.float64) / 1e9
        if not times.size:
            lines.append(f'  {topic:<{width}}  no messages')
            continue
        rate, gaps, longest = stream_stats(times)
        lines.append(
            f'  {topic:<{width}}  {rate:9.2f} Hz  {times.min():.3f} .. {times.max():.3f} s  '
            f'{gaps} gaps (longest interval {longest:.3f} s)'
        )
    return '\n'.join(lines)


def describe(path: Path | str) -> str:
    """The summary of a capture (.c3d, .trc), a table (.mot, .sto) or a bag (a directory, .mcap).

    Raises:
        CaptureError: an unknown kind of file, or a reader's error naming the file.
        BagError: an unreadable recording.

    """
    path = Path(path)
    suffix = path.suffix.lower()
    if path.is_dir() or suffix == '.mcap':
        return bag_details(path)
    if suffix in {'.c3d', '.trc'}:
        return capture_info(read_capture(path))
    if suffix in {'.mot', '.sto'}:
        return table_info(path)
    msg = f'{path}: not a capture (.c3d, .trc), a table (.mot, .sto) or a bag (a directory, .mcap)'
    raise CaptureError(msg)
