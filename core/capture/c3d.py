"""Read a C3D file into a :class:`~kinestream.core.capture.records.Capture`.

Two readers: ezc3d first; where it refuses a file (the MIPS processor
format, a parameter it finds malformed, ...) or reads none of the analog
samples the header announces (a file without ANALOG:RATE), the pure-Python
``c3d`` package. The frames, labels and values are those of the reader that
read the file. What the parameters lack comes from the file's 512-byte
header: the frame rate where POINT:RATE is absent, and the events where
there is no EVENT group. The analog rate is the analog samples per frame
(the header's, as both readers lay the data out) times the point rate:
ANALOG:RATE says the same where the file has it. Segment poses (the ROTATION
group) are read here from their own data section (the c3d package does not
read them, ezc3d drops their reliability).

Units come from the file's own parameters (POINT:UNITS, mm when the file has
none; ANALOG:UNITS; FORCE_PLATFORM geometry in the point unit, forces in
FORCE_PLATFORM:UNITS, N when absent) and are converted to SI. Force-plate
wrenches, centres of pressure and free moments are ezc3d's (FORCE_PLATFORM:TYPE
1 to 4), in the lab frame; for a file the c3d package reads, they are
computed here from the plate channels as ezc3d computes them. But for a
type 1 plate ezc3d gives the moment about the centre with the opposite sign
of its types 2 to 4: it is taken as they are, the moment of the force at the
centre of pressure plus the free moment.
"""

from __future__ import annotations

import struct
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import c3d as c3d_package
import ezc3d
import numpy as np

from kinestream.core.capture.records import (
    Analogs,
    Capture,
    Events,
    ForcePlate,
    ForcePlates,
    Markers,
    Rotations,
    SubSampling,
    uniform_sampling,
    unique_labels,
)
from kinestream.core.capture.units import length_scale, to_si
from kinestream.core.errors import CaptureError

if TYPE_CHECKING:
    import numpy.typing as npt

    FloatArray = npt.NDArray[np.float64]
    #: group -> name -> value: numbers as float64 arrays whose axes are the
    #: parameter's dimensions (first dimension fastest in the file), strings as lists
    Parameters = dict[str, dict[str, FloatArray | list[str]]]

C3D_MAGIC = 0x50
INTEL, DEC, MIPS = 84, 85, 86
PROCESSORS = {INTEL: 'Intel', DEC: 'DEC', MIPS: 'MIPS (SGI)'}
#: Which reader reads a file: ezc3d, else the c3d package (auto); or only one of them.
READERS = ('auto', 'ezc3d', 'c3d')
BLOCK = 512
#: Normal force below which a plate is taken as unloaded (centre of pressure undefined), N.
COP_THRESHOLD = 10.0
UINT16_MAX = 0xFFFF
#: Point unit of a file without POINT:UNITS (the markers and the plate geometry).
DEFAULT_POINT_UNIT = 'mm'
#: Force unit of the plates of a file without FORCE_PLATFORM:UNITS (as ezc3d takes it).
DEFAULT_FORCE_UNIT = 'N'
#: Header events at most (their slots in the 512-byte header).
HEADER_EVENTS = 18
#: Channels of a plate by FORCE_PLATFORM:TYPE.
PLATE_CHANNELS = {1: 6, 2: 6, 3: 8, 4: 6}
#: Floats per segment pose in the ROTATION data section: a 4 x 4 matrix, column by column,
#: then its reliability (negative: invalid).
ROTATION_WORDS = 17


class _UnreadableError(Exception):
    """A reader refuses a file; the message is its reason, without the file name."""


@dataclass(frozen=True, slots=True)
class C3dHeader:
    """What the 512-byte header of a C3D file says.

    Attributes:
        processor: processor format of the file (parameter section byte 4):
            84 Intel, 85 DEC, 86 MIPS (SGI).
        first_frame: first frame number as stored (1-based by the standard;
            some writers put 0).
        last_frame: last frame number as stored; 65535 when the number does
            not fit a 16-bit word.
        analog_samples: analog samples per point frame, every channel together.
        frame_rate: point frame rate, Hz.
        event_times: (E,) time of each header event, s from the first frame of
            the acquisition (frame 1 at 0 s), as stored.
        event_labels: label of each header event (up to 4 characters), length E.

    """

    processor: int
    first_frame: int
    last_frame: int
    analog_samples: int
    frame_rate: float
    event_times: FloatArray
    event_labels: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class _Wrench:
    """A plate's loads over S samples, in the file's units, lab frame (as ezc3d gives them).

    force, moment (about the surface centre), center_of_pressure, free_moment: (S, 3).
    """

    force: FloatArray
    moment: FloatArray
    center_of_pressure: FloatArray
    free_moment: FloatArray


@dataclass(frozen=True, slots=True)
class _Read:
    """What one reader gives of a file, in the file's units.

    Attributes:
        parameters: every parameter of the file.
        first_frame: the first frame, 0-based.
        positions: (F, M, 3) marker coordinates.
        residuals: (F, M) residuals; negative where the marker is invalid.
        analogs: (S, C) analog values after the file's scales and offsets.
        platforms: the plates' loads as the reader computes them; None when
            it does not (then they are computed here).

    """

    parameters: Parameters
    first_frame: int
    positions: FloatArray
    residuals: FloatArray
    analogs: FloatArray
    platforms: tuple[_Wrench, ...] | None


def _clean(text: str) -> str:
    """A string of a C3D file without its padding (spaces, NULs)."""
    return text.replace('\x00', ' ').strip()


def _floats(raw: bytes, processor: int) -> FloatArray:
    """32-bit floats of a C3D file in its processor's format, as float64."""
    if processor == MIPS:
        return np.frombuffer(raw, dtype='>f4').astype(np.float64)
    if processor == DEC:
        # DEC F-floating: 16-bit little-endian words, the high word first, exponent bias 128
        words = np.frombuffer(raw, dtype='<u2').reshape(-1, 2)[:, ::-1]
        return np.ascontiguousarray(words).view('<f4').reshape(-1).astype(np.float64) / 4.0
    return np.frombuffer(raw, dtype='<f4').astype(np.float64)


def read_header(path: Path) -> C3dHeader:
    """The header of a C3D file (and its processor format, from the parameter section).

    Raises:
        CaptureError: the file is missing, too short, not a C3D file, or of an
            unknown processor format.

    """
    try:
        with path.open('rb') as stream:
            header = stream.read(BLOCK)
            if len(header) < 2 or header[1] != C3D_MAGIC:  # noqa: PLR2004
                found = f'0x{header[1]:02x}' if len(header) > 1 else 'nothing'
                msg = f'{path}: not a C3D file (byte 2 is {found}, a C3D file has 0x50)'
                raise CaptureError(msg)
            stream.seek((header[0] - 1) * BLOCK)
            parameters = stream.read(4)
    except FileNotFoundError as err:
        msg = f'{path}: no such file'
        raise CaptureError(msg) from err
    except IsADirectoryError as err:
        msg = f'{path}: is a directory, not a C3D file'
        raise CaptureError(msg) from err
    if len(header) < BLOCK or len(parameters) < 4:  # noqa: PLR2004
        msg = f'{path}: truncated C3D file (no parameter section)'
        raise CaptureError(msg)
    processor = parameters[3]
    if processor not in PROCESSORS:
        msg = (
            f'{path}: unknown processor format {processor} in the parameter section '
            '(84 Intel, 85 DEC or 86 MIPS)'
        )
        raise CaptureError(msg)
    order = '>' if processor == MIPS else '<'
    _, analog_samples, first, last = struct.unpack_from(f'{order}4H', header, 2)
    (count,) = struct.unpack_from(f'{order}H', header, 300)
    count = min(count, HEADER_EVENTS)
    return C3dHeader(
        processor=processor,
        first_frame=first,
        last_frame=last,
        analog_samples=analog_samples,
        frame_rate=float(_floats(header[20:24], processor)[0]),
        event_times=_floats(header[304 : 304 + 4 * count], processor),
        event_labels=tuple(
            _clean(header[396 + 4 * i : 400 + 4 * i].decode('latin-1')) for i in range(count)
        ),
    )


def _numbers(parameters: Parameters, group: str, name: str) -> FloatArray | None:
    value = parameters.get(group, {}).get(name)
    return value if isinstance(value, np.ndarray) else None


def _count(parameters: Parameters, group: str, name: str) -> int:
    """A parameter's first value as an integer, 0 when absent or empty."""
    value = _numbers(parameters, group, name)
    return int(value.reshape(-1)[0]) if value is not None and value.size else 0


def _positive(parameters: Parameters, group: str, name: str) -> float | None:
    """A parameter's first value when it is positive, else None (absent, empty, 0)."""
    value = _numbers(parameters, group, name)
    first = float(value.reshape(-1)[0]) if value is not None and value.size else 0.0
    return first if first > 0 else None


def _strings(parameters: Parameters, group: str, name: str) -> list[str]:
    """A string parameter with its continuations (LABELS2, LABELS3, ...); empty when absent."""
    entries = parameters.get(group, {})
    out: list[str] = []
    key, index = name, 2
    while isinstance(value := entries.get(key), list):
        out += value
        key, index = f'{name}{index}', index + 1
    return out


def _padded(values: list[str], count: int, default: list[str]) -> list[str]:
    """The first ``count`` of ``values``, the entries of ``default`` past their end."""
    return values[:count] + default[len(values) : count]


def _labels(parameters: Parameters, group: str, count: int, default: str) -> tuple[str, ...]:
    """``count`` unique labels of a group, ``{default}_{i}`` past the file's own."""
    labels = _strings(parameters, group, 'LABELS')
    return unique_labels(_padded(labels, count, [f'{default}_{i + 1}' for i in range(count)]))


def announced_frames(header: C3dHeader, parameters: Parameters) -> int | None:
    """Number of point frames the file's header announces, None when it cannot say.

    A last frame of 65535 means more frames than a 16-bit word holds: then
    TRIAL:ACTUAL_END_FIELD (two 16-bit words), when present, says where the data ends.
    """
    last = header.last_frame
    if last == UINT16_MAX:
        end = _numbers(parameters, 'TRIAL', 'ACTUAL_END_FIELD')
        if end is None or end.size < 2:  # noqa: PLR2004
            return None
        words = end.reshape(-1).astype(np.int64) % (UINT16_MAX + 1)
        last = int(words[0]) + (int(words[1]) << 16)
    return last - header.first_frame + 1


def _ezc3d_parameters(c3d: Any) -> Parameters:  # noqa: ANN401 - an ezc3d.c3d
    return {
        group: {
            name: [_clean(text) for text in entry['value']]
            if isinstance(entry['value'], list)
            else np.asarray(entry['value'], dtype=np.float64)
            for name, entry in entries.items()
            if name != '__METADATA__'
        }
        for group, entries in c3d['parameters'].items()
    }


def _read_ezc3d(path: Path, header: C3dHeader, *, force_plates: bool) -> _Read:
    try:
        c3d = ezc3d.c3d(str(path), extract_forceplat_data=force_plates)
    except (OSError, RuntimeError, ValueError, IndexError) as err:
        raise _UnreadableError(str(err)) from err
    analogs = np.asarray(c3d['data']['analogs'], dtype=np.float64)[0].T
    if header.analog_samples and not analogs.size:
        msg = (
            f'it reads none of the {header.analog_samples} analog samples per frame '
            'the header announces'
        )
        raise _UnreadableError(msg)
    points = c3d['data']['points']
    parameters = _ezc3d_parameters(c3d)
    types = _numbers(parameters, 'FORCE_PLATFORM', 'TYPE')
    kinds = types.reshape(-1).astype(np.int64).tolist() if types is not None else []
    return _Read(
        parameters=parameters,
        first_frame=int(c3d['header']['points']['first_frame']),
        positions=np.asarray(points[:3], dtype=np.float64).transpose(2, 1, 0),
        residuals=np.asarray(c3d['data']['meta_points']['residuals'], dtype=np.float64)[0].T,
        analogs=analogs,
        platforms=tuple(
            _ezc3d_wrench(p, kind)
            for p, kind in zip(c3d['data'].get('platform', []), kinds, strict=False)
        )
        if force_plates
        else None,
    )


def _ezc3d_wrench(platform: Any, kind: int) -> _Wrench:  # noqa: ANN401 - an ezc3d platform
    """A plate's loads as ezc3d computes them, the moment of a type 1 plate but for its sign."""
    moment = np.asarray(platform['moment'], dtype=np.float64).T
    return _Wrench(
        force=np.asarray(platform['force'], dtype=np.float64).T,
        # ezc3d's type 1 moment is force x (centre of pressure - centre) - free moment
        moment=-moment if kind == 1 else moment,
        center_of_pressure=np.asarray(platform['center_of_pressure'], dtype=np.float64).T,
        free_moment=np.asarray(platform['Tz'], dtype=np.float64).T,
    )


def _c3d_package_value(param: Any) -> FloatArray | list[str]:  # noqa: ANN401 - a c3d.Param
    dimensions = list(param.dimensions)
    size = param.bytes_per_element
    if size == -1:
        if len(dimensions) <= 1:
            return [_clean(param.string_value)]
        return [_clean(str(text)) for text in np.asarray(param.string_array).reshape(-1)]
    if 0 in dimensions:
        return np.zeros(dimensions)
    if not dimensions:
        if size == 4:  # noqa: PLR2004
            return np.array([param.float_value], dtype=np.float64)
        value = param.int8_value if size == 1 else param.int16_value
        return np.array([value], dtype=np.float64)
    array = param.float_array if size == 4 else param.int_array  # noqa: PLR2004
    # the package's arrays have the dimensions reversed (C order of a Fortran layout)
    return np.asarray(array, dtype=np.float64).T


def _read_c3d_package(path: Path) -> _Read:
    try:
        with path.open('rb') as stream, warnings.catch_warnings():
            # its notes on headers it finds inconsistent; what it reads is checked after
            warnings.simplefilter('ignore')
            reader = c3d_package.Reader(stream)
            frames = list(reader.read_frames(copy=True))
            parameters = {
                group: {name: _c3d_package_value(p) for name, p in entries.param_items()}
                for group, entries in reader.group_items()
            }
            first = int(reader.first_frame)
    except (
        ArithmeticError,
        AssertionError,
        AttributeError,
        IndexError,
        KeyError,
        TypeError,
        ValueError,
        struct.error,
    ) as err:
        raise _UnreadableError(str(err) or type(err).__name__) from err
    if not frames:
        msg = 'it reads no frame'
        raise _UnreadableError(msg)
    points = np.stack([p for _, p, _ in frames]).astype(np.float64)
    analogs = (
        np.concatenate([a.T for _, _, a in frames]).astype(np.float64)
        if frames[0][2].size
        else np.zeros((0, 0))
    )
    return _Read(
        parameters=parameters,
        first_frame=max(first - 1, 0),  # 0-based, as ezc3d counts it
        positions=points[:, :, :3],
        residuals=points[:, :, 3],
        analogs=analogs,
        platforms=None,
    )


def _read(path: Path, header: C3dHeader, *, force_plates: bool, reader: str) -> _Read:
    processor = PROCESSORS[header.processor]
    reasons = []
    if reader != 'c3d':
        try:
            return _read_ezc3d(path, header, force_plates=force_plates)
        except _UnreadableError as err:
            if reader == 'ezc3d':
                msg = f'{path}: ezc3d cannot read this C3D file ({processor} format): {err}'
                raise CaptureError(msg) from err
            reasons.append(f'ezc3d: {err}')
    try:
        return _read_c3d_package(path)
    except _UnreadableError as err:
        if reader == 'c3d':
            msg = f'{path}: the c3d package cannot read this C3D file ({processor} format): {err}'
            raise CaptureError(msg) from err
        reasons.append(f'the c3d package: {err}')
        msg = (
            f'{path}: neither ezc3d nor the c3d package can read this C3D file '
            f'({processor} format): {"; ".join(reasons)}'
        )
        raise CaptureError(msg) from err


def _markers(read: _Read, scale: float) -> Markers:
    n_markers = read.positions.shape[1]
    positions = read.positions * scale
    invalid = ~np.isfinite(positions).all(axis=2) | (read.residuals < 0)
    positions[invalid] = np.nan
    residuals = np.where(invalid, np.nan, read.residuals * scale)
    return Markers(
        labels=_labels(read.parameters, 'POINT', n_markers, 'point'),
        positions=positions,
        residuals=residuals,
    )


def plate_axes(corners: FloatArray) -> FloatArray:
    """(3, 3) a plate's axes in the lab frame, as columns, from its (4, 3) corners.

    x from the middle of corners 2-3 to that of 4-1, y from that of 3-4 to
    that of 1-2, z = x cross y (the C3D corner order).
    """
    x = (corners[3] + corners[0] - corners[1] - corners[2]) / 2
    y = (corners[0] + corners[1] - corners[2] - corners[3]) / 2
    z = np.cross(x, y)
    y = np.cross(z, x)
    axes = np.stack([x, y, z], axis=1)
    return np.asarray(axes / np.linalg.norm(axes, axis=0))


def _plate_parameter(path: Path, parameters: Parameters, name: str, index: int) -> FloatArray:
    """FORCE_PLATFORM:``name`` of plate ``index`` (its last axis), in the file's units."""
    value = _numbers(parameters, 'FORCE_PLATFORM', name)
    if value is None or value.ndim < 2 or value.shape[-1] <= index:  # noqa: PLR2004
        shape = 'absent' if value is None else f'of shape {value.shape}'
        msg = f'{path}: FORCE_PLATFORM:{name} is {shape}, with nothing for plate {index + 1}'
        raise CaptureError(msg)
    return value[..., index]


def _platform_wrench(path: Path, read: _Read, index: int) -> _Wrench:
    """Loads of plate ``index`` from its channels, as ezc3d computes them (file units, lab frame).

    Plate axes from its corners (x from corner 2 to 1, y from corner 4 to 1
    made normal to x, z = x cross y). Type 1: force, centre of pressure and
    free moment channels. Types 2 to 4: force and moment channels about the
    transducer's origin (CAL_MATRIX applied for type 4); type 3 (Kistler):
    eight force channels and the sensor offsets of ORIGIN, with the
    FPCOPPOLY corrections of the centre of pressure. ORIGIN's z is taken
    below the surface (its sign flipped when positive); a type 1 plate's x
    and y are 0.
    """
    parameters = read.parameters
    types = _numbers(parameters, 'FORCE_PLATFORM', 'TYPE')
    kind = int(types.reshape(-1)[index]) if types is not None and types.size > index else 0
    if kind not in PLATE_CHANNELS:
        msg = f'{path}: force plate {index + 1} is of FORCE_PLATFORM:TYPE {kind}; 1 to 4 are read'
        raise CaptureError(msg)
    channels = _plate_parameter(path, parameters, 'CHANNEL', index).astype(np.int64) - 1
    n_channels = PLATE_CHANNELS[kind]
    if (
        channels.shape[0] < n_channels
        or not (
            (channels[:n_channels] >= 0) & (channels[:n_channels] < read.analogs.shape[1])
        ).all()
    ):
        msg = (
            f'{path}: FORCE_PLATFORM:CHANNEL of plate {index + 1} is {channels + 1}: '
            f'a type {kind} plate needs {n_channels} of the {read.analogs.shape[1]} analog channels'
        )
        raise CaptureError(msg)
    ch = read.analogs[:, channels[:n_channels]]
    corners = _plate_parameter(path, parameters, 'CORNERS', index).T
    origin = _plate_parameter(path, parameters, 'ORIGIN', index).copy()
    if kind == 1:
        origin[:2] = 0.0
    if origin[2] > 0:
        origin = -origin
    x = corners[0] - corners[1]
    z = np.cross(x, corners[0] - corners[3])
    y = np.cross(z, x)
    axes = np.stack([v / np.linalg.norm(v) for v in (x, y, z)], axis=1)
    centre = corners.mean(axis=0)
    zeros = np.zeros(ch.shape[0])
    if kind == 1:
        force = ch[:, :3] @ axes.T
        cop = np.column_stack([ch[:, 3], ch[:, 4], zeros]) @ axes.T
        free = np.column_stack([zeros, zeros, ch[:, 5]]) @ axes.T
        return _Wrench(
            force=force,
            moment=np.cross(cop, force) + free,
            center_of_pressure=cop + centre,
            free_moment=free,
        )
    if kind == 3:  # noqa: PLR2004 - Kistler: fx12, fx34, fy14, fy23, fz1 to fz4
        force = np.column_stack([ch[:, 0] + ch[:, 1], ch[:, 2] + ch[:, 3], ch[:, 4:8].sum(axis=1)])
        a, b, az = origin
        moment = np.column_stack(
            [
                b * (ch[:, 4] + ch[:, 5] - ch[:, 6] - ch[:, 7]),
                a * (ch[:, 5] + ch[:, 6] - ch[:, 4] - ch[:, 7]),
                b * (ch[:, 1] - ch[:, 0]) + a * (ch[:, 2] - ch[:, 3]),
            ]
        ) + np.cross(force, [0.0, 0.0, az])
    else:
        raw = ch[:, :6]
        if kind == 4:  # noqa: PLR2004
            raw = raw @ _calibration(path, parameters, index).T
        force = raw[:, :3]
        moment = raw[:, 3:] + np.cross(force, origin)
    # an unloaded plate (no normal force) has no centre of pressure: NaN or inf, not a warning
    with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
        cop = np.column_stack([-moment[:, 1] / force[:, 2], moment[:, 0] / force[:, 2], zeros])
        if kind == 3:  # noqa: PLR2004
            cop[:, :2] -= _kistler_offsets(parameters, index, cop[:, 0], cop[:, 1])
        free = moment + np.cross(force, cop)
        return _Wrench(
            force=force @ axes.T,
            moment=moment @ axes.T,
            center_of_pressure=cop @ axes.T + centre,
            free_moment=free @ axes.T,
        )


def _calibration(path: Path, parameters: Parameters, index: int) -> FloatArray:
    """(6, 6) CAL_MATRIX of a type 4 plate (identity when the parameter is empty)."""
    value = _numbers(parameters, 'FORCE_PLATFORM', 'CAL_MATRIX')
    if value is not None and value.size == 0:
        return np.eye(6)
    return _plate_parameter(path, parameters, 'CAL_MATRIX', index)[:6, :6]


def _kistler_offsets(
    parameters: Parameters, index: int, x: FloatArray, y: FloatArray
) -> FloatArray:
    """(S, 2) corrections of a Kistler plate's centre of pressure from its 12 FPCOPPOLY terms."""
    value = _numbers(parameters, 'FORCE_PLATFORM', 'FPCOPPOLY')
    flat = value.reshape(-1, order='F') if value is not None else np.zeros(0)
    poly = flat[12 * index : 12 * (index + 1)] if flat.size >= 12 * (index + 1) else np.zeros(12)
    return np.column_stack(
        [
            (poly[0] * y**4 + poly[1] * y**2 + poly[2]) * x**3
            + (poly[3] * y**4 + poly[4] * y**2 + poly[5]) * x,
            (poly[6] * x**4 + poly[7] * x**2 + poly[8]) * y**3
            + (poly[9] * x**4 + poly[10] * x**2 + poly[11]) * y,
        ]
    )


def _plates(
    path: Path, read: _Read, sampling: SubSampling, *, point_unit: str
) -> ForcePlates | None:
    parameters = read.parameters
    used = _count(parameters, 'FORCE_PLATFORM', 'USED')
    if not used:
        return None
    force_units = _strings(parameters, 'FORCE_PLATFORM', 'UNITS')
    force_unit = force_units[0] if force_units and force_units[0] else DEFAULT_FORCE_UNIT
    length = length_scale(point_unit)
    force_scale, _ = to_si(force_unit)
    moment_scale, moment_unit = to_si(force_unit + point_unit)
    if length is None or moment_unit != 'N m':
        msg = (
            f'{path}: the force plates have units {point_unit!r} / {force_unit + point_unit!r} '
            '(from POINT:UNITS and FORCE_PLATFORM:UNITS) that do not convert to m and N m'
        )
        raise CaptureError(msg)
    wrenches = (
        read.platforms
        if read.platforms is not None
        else tuple(_platform_wrench(path, read, i) for i in range(used))
    )
    types = _numbers(parameters, 'FORCE_PLATFORM', 'TYPE')
    origins = _numbers(parameters, 'FORCE_PLATFORM', 'ORIGIN')
    plates = []
    for index, wrench in enumerate(wrenches):
        corners = _plate_parameter(path, parameters, 'CORNERS', index).T * length
        force = wrench.force * force_scale
        cop = wrench.center_of_pressure * length
        free = wrench.free_moment * moment_scale
        normal = np.cross(corners[0] - corners[1], corners[0] - corners[3])
        normal /= np.linalg.norm(normal)
        loaded = np.abs(force @ normal) > COP_THRESHOLD
        loaded &= np.isfinite(cop).all(axis=1) & np.isfinite(free).all(axis=1)
        cop[~loaded] = np.nan
        free[~loaded] = np.nan
        origin = (
            origins.reshape(3, -1)[:, index] * length
            if origins is not None and origins.size >= 3 * (index + 1)
            else None
        )
        plates.append(
            ForcePlate(
                name=str(index + 1),
                type=int(types.reshape(-1)[index]) if types is not None else 0,
                corners=corners,
                force=force,
                moment=wrench.moment * moment_scale,
                center_of_pressure=cop,
                free_moment=free,
                cop_valid=loaded,
                origin=None if origin is None else plate_axes(corners) @ origin,
            )
        )
    return ForcePlates(sampling=sampling, plates=tuple(plates))


def _analogs(read: _Read, sampling: SubSampling) -> Analogs | None:
    n_channels = read.analogs.shape[1]
    if n_channels == 0:
        return None
    file_units = _padded(
        _strings(read.parameters, 'ANALOG', 'UNITS'), n_channels, ['V'] * n_channels
    )
    conversions = [to_si(unit) for unit in file_units]
    scales = np.array([scale for scale, _ in conversions])
    return Analogs(
        sampling=sampling,
        labels=_labels(read.parameters, 'ANALOG', n_channels, 'analog'),
        units=tuple(unit for _, unit in conversions),
        values=read.analogs * scales,
    )


def _events(path: Path, header: C3dHeader, parameters: Parameters) -> Events | None:
    """The EVENT group's events (TIMES: minutes and seconds of each), else the header's."""
    group = parameters.get('EVENT', {})
    used = _count(parameters, 'EVENT', 'USED') if 'USED' in group else len(group.get('LABELS', []))
    if used:
        stored = _numbers(parameters, 'EVENT', 'TIMES')
        pairs = stored.reshape(-1, order='F') if stored is not None else np.zeros(0)
        if pairs.size < 2 * used:
            msg = f'{path}: EVENT:USED is {used} but EVENT:TIMES holds {pairs.size // 2} times'
            raise CaptureError(msg)
        times = 60.0 * pairs[0 : 2 * used : 2] + pairs[1 : 2 * used : 2]
        columns = [
            _padded(_strings(parameters, 'EVENT', name), used, [''] * used)
            for name in ('LABELS', 'CONTEXTS', 'DESCRIPTIONS', 'SUBJECTS')
        ]
    elif header.event_times.size:
        times = header.event_times
        count = times.shape[0]
        columns = [list(header.event_labels), *([''] * count for _ in range(3))]
    else:
        return None
    order = np.argsort(times, kind='stable')
    ordered = [tuple(column[i] for i in order) for column in columns]
    return Events(
        times=times[order],
        labels=ordered[0],
        contexts=ordered[1],
        descriptions=ordered[2],
        subjects=ordered[3],
    )


def _rotations(
    path: Path,
    header: C3dHeader,
    parameters: Parameters,
    *,
    frame_times: FloatArray,
    rate: float,
    scale: float,
) -> Rotations | None:
    """Segment poses of the ROTATION group, from its own data section (ROTATION:DATA_START).

    Each point frame holds RATIO sub-samples (else ROTATION:RATE / point
    rate), each USED poses of ``ROTATION_WORDS`` floats in the file's format;
    translations are in the point unit.
    """
    used = _count(parameters, 'ROTATION', 'USED')
    if not used:
        return None
    start = _count(parameters, 'ROTATION', 'DATA_START')
    rotation_rate = _positive(parameters, 'ROTATION', 'RATE')
    ratio = _count(parameters, 'ROTATION', 'RATIO') or (
        round(rotation_rate / rate) if rotation_rate else 0
    )
    if start < 1 or ratio < 1:
        msg = (
            f'{path}: ROTATION group of {used} segments without a DATA_START block '
            f'({start}) or a RATIO / RATE ({ratio} samples per frame)'
        )
        raise CaptureError(msg)
    samples = frame_times.shape[0] * ratio
    size = 4 * ROTATION_WORDS * used * samples
    with path.open('rb') as stream:
        stream.seek((start - 1) * BLOCK)
        raw = stream.read(size)
    if len(raw) < size:
        msg = (
            f'{path}: truncated C3D file: the ROTATION data from block {start} holds '
            f'{len(raw)} of its {size} bytes'
        )
        raise CaptureError(msg)
    values = _floats(raw, header.processor).reshape(samples, used, ROTATION_WORDS)
    # stored column by column
    matrices = values[..., :16].reshape(samples, used, 4, 4).transpose(0, 1, 3, 2)
    invalid = (values[..., 16] < 0) | ~np.isfinite(matrices).all(axis=(2, 3))
    rotation = matrices[..., :3, :3].copy()
    translation = matrices[..., :3, 3] * scale
    rotation[invalid] = np.nan
    translation[invalid] = np.nan
    return Rotations(
        sampling=uniform_sampling(frame_times, rate * ratio, ratio),
        labels=_labels(parameters, 'ROTATION', used, 'rotation'),
        rotation=rotation,
        translation=translation,
    )


def read_c3d(path: Path | str, *, force_plates: bool = True, reader: str = 'auto') -> Capture:
    """Read a C3D file.

    Args:
        path: the C3D file.
        force_plates: compute the force-plate wrenches (FORCE_PLATFORM group).
        reader: ``auto`` (ezc3d, else the c3d package: module docstring),
            ``ezc3d`` or ``c3d`` (that reader only).

    Returns:
        The capture; frame i is at (first_frame + i) / point_rate seconds.

    Raises:
        CaptureError: missing, truncated or unreadable file, or inconsistent
            parameters; the message names the file and the field, and each
            reader's reason when none reads it.
        ValueError: an unknown ``reader``.

    """
    if reader not in READERS:
        msg = f'reader {reader!r}: expected one of {", ".join(READERS)}'
        raise ValueError(msg)
    path = Path(path)
    header = read_header(path)
    read = _read(path, header, force_plates=force_plates, reader=reader)
    parameters = read.parameters
    rate = _positive(parameters, 'POINT', 'RATE') or header.frame_rate
    if not rate > 0:
        msg = (
            f'{path}: no point rate: POINT:RATE is absent or not positive and the header '
            f'gives {header.frame_rate} Hz'
        )
        raise CaptureError(msg)
    units = _strings(parameters, 'POINT', 'UNITS')
    unit = units[0] if units and units[0] else DEFAULT_POINT_UNIT
    scale = length_scale(unit)
    if scale is None:
        msg = f'{path}: POINT:UNITS is {unit!r}, not a length unit'
        raise CaptureError(msg)
    n_frames = read.positions.shape[0]
    expected = announced_frames(header, parameters)
    if expected is not None and n_frames < expected:
        first = read.first_frame
        msg = (
            f'{path}: truncated C3D file: the header announces {expected} frames '
            f'({first}..{first + expected - 1}) but the data section holds {n_frames}'
        )
        raise CaptureError(msg)
    frame_times = (read.first_frame + np.arange(n_frames, dtype=np.float64)) / rate
    n_samples = read.analogs.shape[0]
    per_frame = n_samples // n_frames if n_frames else 0
    if per_frame * n_frames != n_samples:
        msg = f'{path}: {n_samples} analog samples do not divide into {n_frames} point frames'
        raise CaptureError(msg)
    # the samples of a frame fill its period: the layout of the data says the analog rate
    sampling = uniform_sampling(frame_times, per_frame * rate, per_frame) if per_frame else None
    return Capture(
        source=path,
        point_rate=rate,
        first_frame=read.first_frame,
        frame_times=frame_times,
        markers=_markers(read, scale),
        force_plates=_plates(path, read, sampling, point_unit=unit)
        if force_plates and sampling is not None
        else None,
        analogs=_analogs(read, sampling) if sampling is not None else None,
        rotations=_rotations(
            path, header, parameters, frame_times=frame_times, rate=rate, scale=scale
        ),
        events=_events(path, header, parameters),
    )
