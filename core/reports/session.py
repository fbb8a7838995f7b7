"""The report of a recording: PNG figures of every stream it holds, and one HTML page.

From a bag (read with the project's reader and CDR types), whichever of these
it has:

- ``markers.png``: each marker's presence frame by frame (/mocap/markers), gaps dark;
- ``kinematics.png``: joint angles (/kinematics/joint_states) and joint
  torques (/dynamics/joint_torques) over time;
- ``ride.png``: the seat's specific force per axis against the envelope's
  allowed levels, beyond-the-envelope spans shaded (/ride/safety);
- ``latency.png``: per-frame solve times of the muscle node and per-sample
  processing times of the ride monitor;
- any figure made elsewhere and given (the muscle report with its EMG panels).

``report.html`` holds them all, embedded (it needs no other file, and no
asset from the internet) and linked by name, with the bag's summary, stream
rates and gaps, and the latency and dropped-frame statistics. Files are
created, never overwritten.
"""

from __future__ import annotations

import base64
import html
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.figure import Figure

from kinestream.core.bag.reader import bag_info, read_decoded, read_messages
from kinestream.core.bag.summary import bag_summary
from kinestream.core.capture.timeline import stamp_seconds
from kinestream.core.errors import BagError
from kinestream.core.graph import MARKERS, MUSCLES, SAFETY, STATES, TORQUES
from kinestream.core.reports.info import runs, stream_stats

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence
    from pathlib import Path

    import numpy.typing as npt

    FloatArray = npt.NDArray[np.float64]

AXES = ('x (forward)', 'y (left)', 'z (up the spine)')
PAGE = 'report.html'


@dataclass(frozen=True, slots=True)
class Section:
    """One part of the page: a title, a figure (PNG) and lines of text."""

    title: str
    figure: Path | None
    text: tuple[str, ...] = ()


def _messages(bag: Path, topic: str) -> list[Any]:
    """The messages of ``topic``, decoded with the bag's schemas (older recordings read too)."""
    return [message for _, _, message in read_decoded(bag, topics=[topic])]


def _save(figure: Figure, path: Path) -> Path:
    with path.open('xb') as stream:
        figure.savefig(stream, format='png', dpi=110)
    return path


def markers_section(bag: Path, out: Path) -> Section | None:
    """Marker presence over time, if the bag has /mocap/markers."""
    frames = _messages(bag, MARKERS.name)
    if not frames:
        return None
    labels = list(frames[0].labels)
    valid = np.array([np.asarray(f.valid, dtype=bool) for f in frames])
    times = np.array([stamp_seconds(f.header) for f in frames])
    figure = Figure(figsize=(12, 0.12 * len(labels) + 1.8), layout='constrained')
    ax = figure.subplots()
    ax.imshow(
        valid.T,
        aspect='auto',
        interpolation='nearest',
        cmap='gray',
        extent=(times[0], times[-1], len(labels) - 0.5, -0.5),
    )
    ax.set_yticks(range(len(labels)), labels, fontsize=6)
    ax.set_xlabel('time, s')
    missing = int((~valid).sum())
    ax.set_title(f'markers present (white) and missing (black): {missing} marker-frames missing')
    worst = np.argsort(-(~valid).sum(axis=0))[:5]
    text = tuple(
        f'{labels[m]}: {int((~valid[:, m]).sum())} frames missing'
        for m in worst
        if (~valid[:, m]).any()
    )
    return Section('Markers and gaps', _save(figure, out / 'markers.png'), text)


def kinematics_section(bag: Path, out: Path) -> Section | None:
    """Joint angles and torques over time, if the bag has them."""
    states = _messages(bag, STATES.name)
    torques = _messages(bag, TORQUES.name)
    if not states and not torques:
        return None
    figure = Figure(figsize=(12, 8), layout='constrained')
    top, bottom = figure.subplots(2, 1, sharex=True)
    for ax, messages, field, label in (
        (top, states, 'position', 'joint angles, rad (m for translations)'),
        (bottom, torques, 'effort', 'joint torques, N m (N for translations)'),
    ):
        ax.set_ylabel(label)
        if not messages:
            ax.text(0.5, 0.5, 'not recorded', transform=ax.transAxes, ha='center')
            continue
        names = list(messages[0].name)
        times = np.array([stamp_seconds(m.header) for m in messages])
        values = np.array([getattr(m, field) for m in messages], dtype=np.float64)
        for k, name in enumerate(names):
            ax.plot(times, values[:, k], linewidth=0.8, label=name)
        ax.legend(fontsize=6, ncol=4, loc='upper right')
    bottom.set_xlabel('time, s')
    return Section('Joint angles and torques', _save(figure, out / 'kinematics.png'))


def _shade(ax: Any, times: FloatArray, mask: npt.NDArray[np.bool_], color: str) -> None:  # noqa: ANN401
    for start, length in runs(mask):
        ax.axvspan(times[start], times[start + length - 1], color=color, alpha=0.3, linewidth=0)


def ride_section(bag: Path, out: Path) -> Section | None:
    """The seat's specific force against the envelope, if the bag has /ride/safety."""
    verdicts = [v for v in _messages(bag, SAFETY.name) if not v.stale]
    if not verdicts:
        return None
    times = np.array([stamp_seconds(v.header) for v in verdicts])
    force = np.array([v.acceleration for v in verdicts], dtype=np.float64)
    # each side's allowed level for its binding exposure (the envelope's line now)
    allowed = np.array(
        [np.add(v.exposure_level, v.side_margin) for v in verdicts], dtype=np.float64
    )
    upper, lower = allowed[:, :3], -allowed[:, 3:]
    violated = np.array([v.side_violated for v in verdicts], dtype=bool)
    figure = Figure(figsize=(12, 8), layout='constrained')
    axes = figure.subplots(3, 1, sharex=True)
    for k, ax in enumerate(axes):
        ax.plot(times, force[:, k], color='black', linewidth=0.8, label='a - g')
        ax.plot(times, upper[:, k], color='tab:red', linewidth=0.8, label='allowed')
        ax.plot(times, lower[:, k], color='tab:red', linewidth=0.8)
        _shade(ax, times, violated[:, k] | violated[:, k + 3], 'tab:red')
        ax.set_ylabel(f'{AXES[k]}, g')
        ax.legend(fontsize=7, loc='upper right')
    axes[-1].set_xlabel('time, s')
    last = verdicts[-1]
    state = ['OK', 'WARN', 'ERROR'][last.level]
    figure.suptitle(f'{last.envelope}: beyond the envelope shaded; last verdict {state}')
    text = (
        f'last verdict: {state}: {last.message}',
        'time beyond the envelope, s: '
        + ', '.join(
            f'{side} {t:.2f}'
            for side, t in zip(
                ('x+', 'y+', 'z+', 'x-', 'y-', 'z-'), last.violated_time, strict=True
            )
        ),
        f'samples {last.samples}, unknown {last.unknown_samples}, rejected {last.rejected_samples}',
    )
    return Section('Seat acceleration and the envelope', _save(figure, out / 'ride.png'), text)


def _percentiles(values: FloatArray) -> str:
    return (
        f'median {np.median(values) * 1e3:.3f} ms, p99 {np.percentile(values, 99) * 1e3:.3f} ms, '
        f'max {values.max() * 1e3:.3f} ms over {values.size}'
    )


def latency_section(bag: Path, out: Path) -> Section | None:
    """Solve and processing times, late and dropped frames, of the nodes that report them."""
    muscles = _messages(bag, MUSCLES.name)
    verdicts = _messages(bag, SAFETY.name)
    series = []
    text = []
    if muscles:
        solve = np.array([m.solve_time for m in muscles])
        series.append(('muscle forces: solve time per frame', solve))
        text.append(f'muscle forces ({muscles[-1].method}): {_percentiles(solve)}')
        text.append(
            f'muscle forces: late frames {muscles[-1].late_frames}, dropped frames '
            f'{muscles[-1].dropped_frames}'
        )
    if verdicts:
        live = [v for v in verdicts if not v.stale]
        processing = np.array([v.processing_time for v in live])
        if processing.size:
            series.append(('ride monitor: processing time per sample', processing))
            text.append(f'ride monitor: {_percentiles(processing)}')
        text.append(f'ride monitor: {len(verdicts) - len(live)} stale verdicts (watchdog)')
    if not series:
        return None
    figure = Figure(figsize=(12, 3.2 * len(series)), layout='constrained')
    axes = figure.subplots(len(series), 1, squeeze=False)[:, 0]
    for ax, (label, values) in zip(axes, series, strict=True):
        ax.hist(values * 1e3, bins=60, color='tab:blue')
        ax.set_xlabel(f'{label}, ms')
        ax.set_ylabel('count')
    return Section('Latency and dropped frames', _save(figure, out / 'latency.png'), tuple(text))


def streams_text(bag: Path) -> tuple[str, ...]:
    """Per topic: messages, rate and gaps of the log times."""
    stamps: dict[str, list[int]] = {}
    for raw in read_messages(bag):
        stamps.setdefault(raw.topic, []).append(raw.log_time)
    lines = []
    for topic, values in sorted(stamps.items()):
        rate, gaps, longest = stream_stats(np.array(values, dtype=np.float64) / 1e9)
        lines.append(
            f'{topic}: {len(values)} messages, {rate:.2f} Hz, {gaps} gaps '
            f'(longest interval {longest:.3f} s)'
        )
    return tuple(lines)


def _embedded(path: Path) -> str:
    data = base64.b64encode(path.read_bytes()).decode('ascii')
    return f'<img alt="{html.escape(path.name)}" src="data:image/png;base64,{data}">'


def write_page(bag: Path, out: Path, sections: Sequence[Section]) -> Path:
    """``out/report.html``: the bag's summary and every section, figures embedded and linked."""
    parts = [
        '<!DOCTYPE html><html><head><meta charset="utf-8">',
        f'<title>kinestream report: {html.escape(bag.name)}</title>',
        (
            '<style>body{font-family:sans-serif;max-width:1200px;margin:auto}'
            'img{max-width:100%}pre{background:#f4f4f4;padding:8px}</style></head><body>'
        ),
        f'<h1>kinestream report: {html.escape(bag.name)}</h1>',
        f'<pre>{html.escape(bag_summary(bag))}</pre>',
        '<h2>Streams</h2><ul>',
        *(f'<li>{html.escape(line)}</li>' for line in streams_text(bag)),
        '</ul>',
    ]
    for section in sections:
        parts.append(f'<h2>{html.escape(section.title)}</h2>')
        if section.text:
            parts.append(
                '<ul>' + ''.join(f'<li>{html.escape(t)}</li>' for t in section.text) + '</ul>'
            )
        if section.figure is not None:
            name = html.escape(section.figure.name)
            parts.append(f'<p><a href="{name}">{name}</a></p>{_embedded(section.figure)}')
    parts.append('</body></html>')
    page = out / PAGE
    with page.open('x', encoding='utf-8') as stream:
        stream.write('\n'.join(parts))
    return page


def write_session_report(
    bag: Path,
    out: Path,
    *,
    extra: Callable[[Path], Sequence[Section]] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[Path, list[Path]]:
    """The report of ``bag`` into the new directory ``out``: the page and the figures.

    Args:
        bag: the recording.
        out: the directory to create (it must not exist).
        extra: makes more sections, given ``out`` once it exists (the muscle
            report, which needs the model).
        progress: called ``progress(done, total)`` after each section (a bar to draw).

    Raises:
        BagError: an unreadable recording, or one with no stream to report.
        FileExistsError: ``out`` exists.

    """
    bag_info(bag)  # a clear error on a directory that is not a bag
    out.mkdir(parents=True, exist_ok=False)
    makers: list[Callable[[], Sequence[Section | None]]] = [
        lambda: [markers_section(bag, out)],
        lambda: [kinematics_section(bag, out)],
        lambda: [ride_section(bag, out)],
        lambda: [latency_section(bag, out)],
    ]
    if extra is not None:
        makers.append(lambda: extra(out))
    sections: list[Section] = []
    for done, make in enumerate(makers, start=1):
        sections += [s for s in make() if s is not None]
        if progress is not None:
            progress(done, len(makers))
    if not sections:
        msg = f'{bag}: no stream this report knows (markers, kinematics, muscles, ride)'
        raise BagError(msg)
    page = write_page(bag, out, sections)
    return page, [s.figure for s in sections if s.figure is not None]
