"""Post-processing of a recording's muscle forces: a PNG report, by muscle group, with EMG.

Like CusToM's PostProcessingMuscles scripts: the forces of every muscle over
time, one panel per group (the joints a muscle crosses, per side: ``hip``,
``hip+knee``, ``knee+ankle``...), frames the muscles could not produce
shaded; and, where the capture has EMG, each channel's envelope
(:mod:`kinestream.core.muscles.emg`) beside the predicted activation of the muscles
it records (their mean, normalised to its peak like the envelope), with the
correlation of the two on the recording's frames.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure

from kinestream.core.bag.cdr import deserialize
from kinestream.core.bag.reader import read_messages
from kinestream.core.capture.timeline import stamp_seconds
from kinestream.core.errors import BagError
from kinestream.core.graph import MUSCLES
from kinestream.core.reports.info import runs

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence
    from pathlib import Path

    import numpy.typing as npt
    from matplotlib.axes import Axes

    from kinestream.core.muscles.emg import EmgMatch
    from kinestream.core.muscles.paths import MusclePaths

    FloatArray = npt.NDArray[np.float64]

SIDE_NAMES = {'r': 'right', 'l': 'left', '': ''}


@dataclass(frozen=True, slots=True)
class MuscleRecording:
    """The muscle forces of a recording, F frames of M muscles.

    Attributes:
        times: (F,) s, the capture's timeline (the messages' stamps).
        forces, activations: (F, M), forces in N.
        statuses: each frame's solver status.

    """

    method: str
    names: tuple[str, ...]
    times: FloatArray
    forces: FloatArray
    activations: FloatArray
    statuses: tuple[str, ...]


def read_muscle_forces(bag: Path, *, topic: str = MUSCLES.name) -> MuscleRecording:
    """The muscle forces recorded in ``bag`` on ``topic``.

    Raises:
        BagError: an unreadable recording (naming its file), no message on
            ``topic``, or muscles that change between messages.

    """
    messages = [deserialize(raw.data, MUSCLES.type) for raw in read_messages(bag, topics=[topic])]
    if not messages:
        msg = f'{bag}: no message on {topic}'
        raise BagError(msg)
    names = tuple(messages[0].name)
    for message in messages:
        if tuple(message.name) != names:
            msg = f'{bag}: {topic}: the muscles change between messages'
            raise BagError(msg)
    return MuscleRecording(
        method=str(messages[0].method),
        names=names,
        times=np.array([stamp_seconds(m.header) for m in messages]),
        forces=np.array([m.force for m in messages], dtype=np.float64).reshape(-1, len(names)),
        activations=np.array([m.activation for m in messages], dtype=np.float64).reshape(
            -1, len(names)
        ),
        statuses=tuple(str(m.status) for m in messages),
    )


def side_of(name: str) -> str:
    """'r', 'l' or '' from a muscle name's side.

    OpenSim's names end ``_r`` / ``_l``; CusToM's start ``R`` / ``L`` before a
    capital (RGluteusMinimus1).
    """
    if name[-2:] in {'_r', '_l'}:
        return name[-1]
    if len(name) > 1 and name[0] in 'RL' and name[1].isupper():
        return name[0].lower()
    return ''


def muscle_groups(paths: MusclePaths) -> dict[str, list[int]]:
    """Muscles grouped by the joints they cross and their side: {'hip+knee (right)': [...]}.

    A joint is the first word of its coordinates' names (``hip`` of
    ``hip_flexion_r``), in the model's order.
    """
    structure = paths.structure()
    coordinates = paths.multibody.coordinates
    stems: list[str] = []
    for coordinate in coordinates:
        stem = coordinate.split('_')[0]
        if stem not in stems:
            stems.append(stem)
    groups: dict[str, list[int]] = {}
    for m, name in enumerate(paths.names):
        crossed = {coordinates[j].split('_')[0] for j in np.flatnonzero(structure[m])}
        joints = '+'.join(s for s in stems if s in crossed) or 'none'
        side = SIDE_NAMES[side_of(name)]
        groups.setdefault(f'{joints} ({side})' if side else joints, []).append(m)
    return dict(sorted(groups.items(), key=lambda item: (item[0].split(' ')[-1], item[1][0])))


@dataclass(frozen=True, slots=True)
class EmgComparison:
    """A channel's envelope against the predicted activation of its muscles."""

    match: EmgMatch
    correlation: float  # Pearson, on the recording's frames within the EMG's span (NaN: flat)


def _spans(times: FloatArray, flagged: npt.NDArray[np.bool_]) -> list[tuple[float, float]]:
    """Contiguous runs of flagged frames, as (start, end) times half a period wide."""
    if not flagged.any():
        return []
    half = float(np.median(np.diff(times))) / 2 if len(times) > 1 else 0.005
    return [(times[a] - half, times[a + n - 1] + half) for a, n in runs(flagged)]


def write_report(
    recording: MuscleRecording,
    path: Path,
    *,
    groups: Mapping[str, Sequence[int]],
    emg: tuple[FloatArray, FloatArray, Sequence[EmgMatch]] | None = None,
    reference: tuple[str, FloatArray, FloatArray] | None = None,
    title: str = '',
) -> list[EmgComparison]:
    """Write the PNG report (never over an existing file); the EMG comparisons.

    Args:
        recording: the muscle forces.
        path: the PNG to create.
        groups: {label: muscle indices}, one panel each (:func:`muscle_groups`).
        emg: sample times (S,) s, envelopes (S, C) and the C channels' matches.
        reference: another solution of the same muscles to draw beside: its
            name, times (R,) s and forces (R, M), N (dashed, the same colours).
        title: the figure's title.

    Raises:
        FileExistsError: ``path`` exists.

    """
    comparisons = []
    panels = len(groups) + (len(emg[2]) if emg else 0)
    columns = 2
    rows = -(-panels // columns)
    # no pyplot: no GUI backend, no global state
    figure = Figure(figsize=(14, 2.6 * rows), layout='constrained')
    axes = figure.subplots(rows, columns, squeeze=False)
    cells: list[Axes] = list(axes.ravel())
    overflow = _spans(recording.times, np.array([s != 'solved' for s in recording.statuses]))
    for ax, (label, members) in zip(cells, groups.items(), strict=False):
        for m in members:
            (line,) = ax.plot(
                recording.times, recording.forces[:, m], linewidth=0.9, label=recording.names[m]
            )
            if reference is not None:
                ax.plot(
                    reference[1],
                    reference[2][:, m],
                    linewidth=0.7,
                    linestyle='--',
                    color=line.get_color(),
                )
        if reference is not None:
            ax.plot([], [], color='grey', linestyle='--', linewidth=0.7, label=reference[0])
        for start, end in overflow:
            ax.axvspan(start, end, color='tab:red', alpha=0.08, linewidth=0)
        ax.set_title(f'{label}: muscle forces', fontsize=9)
        ax.set_ylabel('N', fontsize=8)
        ax.legend(fontsize=5, ncol=3, loc='upper right', frameon=False)
    if emg is not None:
        emg_times, envelopes, matches = emg
        for k, match in enumerate(matches):
            ax = cells[len(groups) + k]
            predicted = recording.activations[:, list(match.muscles)].mean(axis=1)
            inside = (recording.times >= emg_times[0]) & (recording.times <= emg_times[-1])
            inside &= np.isfinite(predicted)
            sampled = np.interp(recording.times[inside], emg_times, envelopes[:, k])
            peak = predicted[inside].max(initial=0.0)
            shape = predicted / peak if peak > 0 else predicted
            varied = inside.sum() > 2 and np.ptp(sampled) > 0 and np.ptp(predicted[inside]) > 0  # noqa: PLR2004
            correlation = (
                float(np.corrcoef(sampled, predicted[inside])[0, 1]) if varied else float('nan')
            )
            comparisons.append(EmgComparison(match, correlation))
            ax.plot(emg_times, envelopes[:, k], color='black', linewidth=0.9, label='EMG envelope')
            names = ', '.join(recording.names[m] for m in match.muscles)
            ax.plot(recording.times, shape, color='tab:blue', linewidth=1.2, label=names)
            ax.set_ylim(0, 1.1)
            ax.set_title(f'{match.label}: r = {correlation:.2f}', fontsize=9)
            ax.set_ylabel('/ peak', fontsize=8)
            ax.legend(fontsize=6, loc='upper right', frameon=False)
    for ax in cells[:panels]:
        ax.set_xlabel('time (s)', fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in cells[panels:]:
        ax.set_visible(False)
    figure.suptitle(
        title or f'muscle forces ({recording.method}), {len(recording.times)} frames', fontsize=11
    )
    with path.open('xb') as stream:
        figure.savefig(stream, format='png', dpi=110)
    return comparisons
