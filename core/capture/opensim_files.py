"""Read OpenSim data files: marker trajectories (.trc) and tables (.mot, .sto).

A .trc file with a ground-reaction-force .mot file makes a
:class:`~kinestream.core.capture.records.Capture` like a C3D file does: markers at the
point rate, the force of each ``<prefix>force_v*`` / ``<prefix>force_p*`` /
``<prefix>torque_*`` column group as a force plate without geometry (type 0).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kinestream.core.capture.records import (
    Capture,
    ForcePlate,
    ForcePlates,
    Markers,
    unique_labels,
    windowed_sampling,
)
from kinestream.core.capture.units import length_scale
from kinestream.core.errors import CaptureError

if TYPE_CHECKING:
    import numpy.typing as npt

    FloatArray = npt.NDArray[np.float64]
    BoolArray = npt.NDArray[np.bool_]

TRC_HEADER_LINES = 5
AXES = ('x', 'y', 'z')


@dataclass(frozen=True, slots=True)
class Table:
    """A .mot or .sto table.

    Attributes:
        source: the file.
        header: header entries (``key=value`` lines, or ``key value`` in the
            older SIMM format); bare lines are kept under their text with value ''.
        columns: column names, the first is ``time``.
        data: (N, C) values, time in column 0.

    """

    source: Path
    header: dict[str, str]
    columns: tuple[str, ...]
    data: FloatArray

    @property
    def times(self) -> FloatArray:
        """(N,) time column, s."""
        return self.data[:, 0]

    @property
    def in_degrees(self) -> bool:
        """Whether the rotational columns are in degrees (header ``inDegrees``).

        Old SIMM motion files (``datacolumns`` header, no ``inDegrees``) are in degrees.
        """
        default = 'yes' if 'datacolumns' in self.header else 'no'
        return self.header.get('inDegrees', default).strip().lower() == 'yes'

    def column(self, name: str) -> FloatArray:
        """(N,) values of one column, by name."""
        try:
            return self.data[:, self.columns.index(name)]
        except ValueError as err:
            msg = f'{self.source}: no column {name!r}'
            raise CaptureError(msg) from err


def _lines(path: Path) -> list[str]:
    try:
        return path.read_text(encoding='utf-8', errors='replace').splitlines()
    except FileNotFoundError as err:
        msg = f'{path}: no such file'
        raise CaptureError(msg) from err


def _numbers(path: Path, rows: list[str], first_line: int, width: int) -> FloatArray:
    """Parse tab- or space-separated rows; empty cells become NaN.

    A table of ``width`` numbers in every row is read in one conversion; any
    other (empty cells, short or long rows, a cell that is not a number) row
    by row, which names the line at fault.
    """
    table = None
    # numpy's C reader, twice as fast as converting split tokens, without comments (a '#'
    # would end a row there); it refuses a cell that is not a number and a row short or
    # long, which the rows below name
    with contextlib.suppress(ValueError):
        table = np.loadtxt(rows, dtype=np.float64, comments=None, ndmin=2) if rows else None
    if table is not None and table.shape == (len(rows), width):
        return table
    data = np.full((len(rows), width), np.nan)
    for i, row in enumerate(rows):
        cells = row.split('\t') if '\t' in row else row.split()
        if len(cells) > width:
            cells = cells[:width]
        try:
            data[i, : len(cells)] = [float(c) if c.strip() else np.nan for c in cells]
        except ValueError as err:
            msg = f'{path}:{first_line + i + 1}: not a number in row: {err}'
            raise CaptureError(msg) from err
    return data


def read_table(path: Path | str) -> Table:
    """Read an OpenSim .mot or .sto file (both header formats).

    Raises:
        CaptureError: missing file, no ``endheader`` line, or a cell that is
            not a number; the message names the file and line.

    """
    path = Path(path)
    lines = _lines(path)
    try:
        end = next(i for i, line in enumerate(lines) if line.strip().lower() == 'endheader')
    except StopIteration as err:
        msg = f'{path}: no "endheader" line: not an OpenSim .mot/.sto file'
        raise CaptureError(msg) from err
    header: dict[str, str] = {}
    for line in lines[:end]:
        text = line.strip()
        if not text:
            continue
        key, sep, value = text.partition('=')
        if not sep:
            key, _, value = text.partition(' ')
        header[key.strip()] = value.strip()
    columns = tuple(
        lines[end + 1].split('\t') if '\t' in lines[end + 1] else lines[end + 1].split()
    )
    columns = tuple(c.strip() for c in columns if c.strip())
    if not columns or columns[0].lower() != 'time':
        msg = f'{path}:{end + 2}: first column is {columns[:1]}, expected "time"'
        raise CaptureError(msg)
    rows = [line for line in lines[end + 2 :] if line.strip()]
    data = _numbers(path, rows, end + 2, len(columns))
    return Table(source=path, header=header, columns=columns, data=data)


def _trc_data(path: Path, lines: list[str], names: list[str]) -> FloatArray:
    """(F, 2 + 3 M) Frame#, Time and each marker's x, y, z of the data rows; empty cells NaN.

    A row holds 2 + 3 M cells, M the markers line 4 names; an occluded marker's
    three are empty, their tabs present. Past them, only empty cells (a trailing
    tab). A row with fewer cells, more values, or a marker with some of its
    coordinates empty and others not has lost or gained a column: read on, every
    marker after it would be read shifted by an axis, so it is refused.

    Raises:
        CaptureError: such a row, or a cell that is not a number (file and line named).

    """
    width = 2 + 3 * len(names)
    expected = (
        f'expected {width} cells: Frame#, Time and x, y, z of each of the {len(names)} markers '
        "of line 4, an occluded marker's empty"
    )
    data = []
    for number, line in enumerate(lines[TRC_HEADER_LINES:], start=TRC_HEADER_LINES + 1):
        if not line.strip():
            continue
        cells = [c.strip() for c in (line.split('\t') if '\t' in line else line.split())]
        given = len(cells)
        while given > width and not cells[given - 1]:
            given -= 1  # empty cells past the markers: a trailing tab
        if given != width:
            msg = (
                f'{path}:{number}: {given} cells, a column '
                f'{"missing" if given < width else "too many"} ({expected})'
            )
            raise CaptureError(msg)
        for m, name in enumerate(names):
            empty = cells[2 + 3 * m : 5 + 3 * m].count('')
            if 0 < empty < len(AXES):
                msg = (
                    f'{path}:{number}: marker {name} has {len(AXES) - empty} of its x, y, z: '
                    f'a column missing or too many before it ({expected})'
                )
                raise CaptureError(msg)
        try:
            data.append([float(c) if c else np.nan for c in cells[:width]])
        except ValueError as err:
            msg = f'{path}:{number}: not a number in row: {err}'
            raise CaptureError(msg) from err
    return np.array(data, dtype=np.float64).reshape(len(data), width)


def read_trc(path: Path | str) -> tuple[FloatArray, float, Markers]:
    """Read an OpenSim .trc marker file.

    Returns:
        (frame times (F,) s, point rate Hz, markers in metres). Empty cells
        are occluded markers (NaN).

    Raises:
        CaptureError: missing file, malformed header, unknown Units, marker
            names that are not NumMarkers, or a data row that lost or gained a
            column (the file and line named).

    """
    path = Path(path)
    lines = _lines(path)
    if len(lines) < TRC_HEADER_LINES or not lines[0].startswith('PathFileType'):
        msg = f'{path}: not a .trc file (first line must start with PathFileType)'
        raise CaptureError(msg)
    keys = lines[1].split('\t')
    values = lines[2].split('\t')
    info = {k.strip(): v.strip() for k, v in zip(keys, values, strict=False)}
    try:
        rate = float(info['DataRate'])
        unit = info['Units']
    except (KeyError, ValueError) as err:
        msg = f'{path}:3: missing or malformed DataRate / Units: {err}'
        raise CaptureError(msg) from err
    scale = length_scale(unit)
    if scale is None:
        msg = f'{path}:3: Units is {unit!r}, not a length unit'
        raise CaptureError(msg)
    names = [c.strip() for c in lines[3].split('\t')[2:] if c.strip()]
    declared = info.get('NumMarkers', '')
    if declared.isdigit() and int(declared) != len(names):
        msg = f'{path}:4: {len(names)} marker names, but NumMarkers on line 3 is {declared}'
        raise CaptureError(msg)
    data = _trc_data(path, lines, names)
    positions = data[:, 2:].reshape(len(data), len(names), 3) * scale
    invalid = ~np.isfinite(positions).all(axis=2)
    positions[invalid] = np.nan
    markers = Markers(
        labels=unique_labels(names),
        positions=positions,
        residuals=np.full(invalid.shape, np.nan),
    )
    return data[:, 1].copy(), rate, markers


def grf_force_plates(table: Table, frame_times: FloatArray) -> ForcePlates:
    """Force plates from the column groups of a ground-reaction-force table.

    Each ``<prefix>force_vx`` column starts a group: force ``<prefix>force_v*``
    (N), point of application ``<prefix>force_p*`` (m) and torque
    ``<prefix>torque_*`` (N m, about that point), all in the lab frame. The
    moment about the lab origin is ``p x F + T``.

    Raises:
        CaptureError: a group lacks a column; the message names it.

    """
    prefixes = [c.removesuffix('force_vx') for c in table.columns if c.endswith('force_vx')]
    if not prefixes:
        msg = f'{table.source}: no "*force_vx" column: not a ground reaction force file'
        raise CaptureError(msg)
    sampling, kept = windowed_sampling(frame_times, table.times)
    plates = []
    for prefix in prefixes:

        def vector(stem: str, prefix: str = prefix) -> FloatArray:
            return np.stack([table.column(f'{prefix}{stem}{a}')[kept] for a in AXES], axis=1)

        force = vector('force_v')
        point = vector('force_p')
        torque = vector('torque_')
        valid: BoolArray = np.asarray(
            np.isfinite(point).all(axis=1) & np.isfinite(torque).all(axis=1)
        )
        plates.append(
            ForcePlate(
                name=prefix.rstrip('_') or 'ground',
                type=0,
                corners=np.zeros((0, 3)),
                force=force,
                moment=np.cross(point, force) + torque,
                center_of_pressure=np.where(valid[:, None], point, np.nan),
                free_moment=np.where(valid[:, None], torque, np.nan),
                cop_valid=valid,
            )
        )
    return ForcePlates(sampling=sampling, plates=tuple(plates))


def read_trc_capture(trc: Path | str, grf: Path | str | None = None) -> Capture:
    """A capture from a .trc marker file and, optionally, a GRF .mot file."""
    times, rate, markers = read_trc(trc)
    plates = grf_force_plates(read_table(grf), times) if grf is not None else None
    return Capture(
        source=Path(trc),
        point_rate=rate,
        first_frame=0,
        frame_times=times,
        markers=markers,
        force_plates=plates,
        analogs=None,
    )
