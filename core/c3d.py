"""Read a C3D file through ezc3d into a :class:`~kinestream.core.capture.Capture`.

Units come from the file's own parameters (POINT:UNITS, ANALOG:UNITS,
FORCE_PLATFORM geometry in the point unit) and are converted to SI. Force-plate
wrenches, centres of pressure and free moments are computed by ezc3d from the
plate calibration (FORCE_PLATFORM:TYPE 1 to 4), in the lab frame.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import TYPE_CHECKING, Any

import ezc3d
import numpy as np

from kinestream.core.capture import (
    Analogs,
    Capture,
    ForcePlate,
    ForcePlates,
    Markers,
    uniform_sampling,
    unique_labels,
)
from kinestream.core.errors import CaptureError
from kinestream.core.units import length_scale, to_si

if TYPE_CHECKING:
    import numpy.typing as npt

C3D_MAGIC = 0x50
PROCESSORS = {84: 'Intel', 85: 'DEC', 86: 'MIPS (SGI)'}
BLOCK = 512
#: Normal force below which a plate is taken as unloaded (centre of pressure undefined), N.
COP_THRESHOLD = 10.0
UINT16_MAX = 0xFFFF


def processor_type(path: Path) -> str:
    """Name of the processor format of a C3D file, from its parameter section.

    Raises:
        CaptureError: the file is missing, too short, or not a C3D file.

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
    if len(parameters) < 4:  # noqa: PLR2004
        msg = f'{path}: truncated C3D file (no parameter section)'
        raise CaptureError(msg)
    return PROCESSORS.get(parameters[3], f'unknown ({parameters[3]})')


def announced_frames(path: Path, c3d: Any) -> int | None:  # noqa: ANN401
    """Number of point frames the file's own header announces, None when it cannot say.

    Read from the raw header (words 4 and 5: first and last frame, 1-based),
    not from ezc3d's header, which ezc3d shortens to what it could read. A
    last frame of 65535 means more frames than a 16-bit word holds: then
    TRIAL:ACTUAL_END_FIELD, when present, says where the data ends.
    """
    with path.open('rb') as stream:
        words = stream.read(10)
    first, last = struct.unpack_from('<HH', words, 6)
    if last == UINT16_MAX:
        end = _parameter(c3d, 'TRIAL', 'ACTUAL_END_FIELD')
        if end is None or len(end) < 2:  # noqa: PLR2004
            return None
        last = int(end[0]) + (int(end[1]) << 16)
    return int(last) - int(first) + 1


def _parameter(c3d: Any, group: str, name: str, default: Any = None) -> Any:  # noqa: ANN401
    parameters = c3d['parameters']
    if group in parameters and name in parameters[group]:
        return parameters[group][name]['value']
    return default


def _read(path: Path, *, force_plates: bool) -> Any:  # noqa: ANN401
    processor = processor_type(path)
    if processor.startswith('MIPS'):
        msg = (
            f'{path}: C3D file in the MIPS (SGI) processor format, which ezc3d cannot read; '
            'convert it to the Intel format first'
        )
        raise CaptureError(msg)
    try:
        return ezc3d.c3d(str(path), extract_forceplat_data=force_plates)
    except (OSError, RuntimeError, ValueError) as err:
        msg = f'{path}: ezc3d cannot read this C3D file ({processor} format): {err}'
        raise CaptureError(msg) from err


def _markers(path: Path, c3d: Any) -> Markers:  # noqa: ANN401
    points = c3d['data']['points']
    n_markers = points.shape[1]
    units = _parameter(c3d, 'POINT', 'UNITS', ['mm'])
    unit = units[0] if len(units) else 'mm'
    scale = length_scale(unit)
    if scale is None:
        msg = f'{path}: POINT:UNITS is {unit!r}, not a length unit'
        raise CaptureError(msg)
    labels = list(_parameter(c3d, 'POINT', 'LABELS', []))[:n_markers]
    labels += [f'point_{i + 1}' for i in range(len(labels), n_markers)]
    residuals = np.asarray(c3d['data']['meta_points']['residuals'], dtype=np.float64)[0].T
    positions = np.asarray(points[:3], dtype=np.float64).transpose(2, 1, 0) * scale
    invalid = ~np.isfinite(positions).all(axis=2) | (residuals < 0)
    positions[invalid] = np.nan
    residuals = np.where(invalid, np.nan, residuals * scale)
    return Markers(labels=unique_labels(labels), positions=positions, residuals=residuals)


def plate_axes(corners: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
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


def _plates(
    path: Path,
    c3d: Any,  # noqa: ANN401
    frame_times: npt.NDArray[np.float64],
    rate: float,
    per_frame: int,
) -> ForcePlates | None:
    platforms = c3d['data'].get('platform', [])
    if not platforms:
        return None
    plates = []
    for index, platform in enumerate(platforms):
        length = length_scale(platform['unit_position'])
        force_scale, _ = to_si(platform['unit_force'])
        moment_scale, moment_unit = to_si(platform['unit_moment'])
        if length is None or moment_unit != 'N m':
            msg = (
                f'{path}: force plate {index + 1} has units '
                f'{platform["unit_position"]!r} / {platform["unit_moment"]!r} (from POINT:UNITS '
                'and FORCE_PLATFORM:UNITS) that do not convert to m and N m'
            )
            raise CaptureError(msg)
        corners = np.asarray(platform['corners'], dtype=np.float64).T * length
        force = np.asarray(platform['force'], dtype=np.float64).T * force_scale
        moment = np.asarray(platform['moment'], dtype=np.float64).T * moment_scale
        cop = np.asarray(platform['center_of_pressure'], dtype=np.float64).T * length
        free = np.asarray(platform['Tz'], dtype=np.float64).T * moment_scale
        normal = np.cross(corners[0] - corners[1], corners[0] - corners[3])
        normal /= np.linalg.norm(normal)
        loaded = np.abs(force @ normal) > COP_THRESHOLD
        loaded &= np.isfinite(cop).all(axis=1) & np.isfinite(free).all(axis=1)
        cop[~loaded] = np.nan
        free[~loaded] = np.nan
        origins = _parameter(c3d, 'FORCE_PLATFORM', 'ORIGIN')
        origin = (
            np.asarray(origins, dtype=np.float64).reshape(3, -1)[:, index] * length
            if origins is not None and np.size(origins) >= 3 * (index + 1)
            else None
        )
        plates.append(
            ForcePlate(
                name=str(index + 1),
                type=int(_parameter(c3d, 'FORCE_PLATFORM', 'TYPE')[index]),
                corners=corners,
                force=force,
                moment=moment,
                center_of_pressure=cop,
                free_moment=free,
                cop_valid=loaded,
                origin=None if origin is None else plate_axes(corners) @ origin,
            )
        )
    return ForcePlates(
        sampling=uniform_sampling(frame_times, rate, per_frame), plates=tuple(plates)
    )


def _analogs(
    c3d: Any,  # noqa: ANN401
    frame_times: npt.NDArray[np.float64],
    rate: float,
    per_frame: int,
) -> Analogs | None:
    values = np.asarray(c3d['data']['analogs'], dtype=np.float64)[0].T
    n_channels = values.shape[1]
    if n_channels == 0 or per_frame == 0:
        return None
    labels = list(_parameter(c3d, 'ANALOG', 'LABELS', []))[:n_channels]
    labels += [f'analog_{i + 1}' for i in range(len(labels), n_channels)]
    file_units = list(_parameter(c3d, 'ANALOG', 'UNITS', []))[:n_channels]
    file_units += ['V'] * (n_channels - len(file_units))
    conversions = [to_si(unit) for unit in file_units]
    scales = np.array([scale for scale, _ in conversions])
    return Analogs(
        sampling=uniform_sampling(frame_times, rate, per_frame),
        labels=unique_labels(labels),
        units=tuple(unit for _, unit in conversions),
        values=values * scales,
    )


def read_c3d(path: Path | str, *, force_plates: bool = True) -> Capture:
    """Read a C3D file.

    Args:
        path: the C3D file.
        force_plates: compute the force-plate wrenches (FORCE_PLATFORM group).

    Returns:
        The capture; frame i is at (first_frame + i) / point_rate seconds.

    Raises:
        CaptureError: missing, truncated or unreadable file, or inconsistent
            parameters; the message names the file and the field.

    """
    path = Path(path)
    c3d = _read(path, force_plates=force_plates)
    header = c3d['header']
    rate = float(header['points']['frame_rate'])
    if not rate > 0:
        msg = f'{path}: point rate (header / POINT:RATE) is {rate}, not positive'
        raise CaptureError(msg)
    first = int(header['points']['first_frame'])
    markers = _markers(path, c3d)
    n_frames = markers.positions.shape[0]
    expected = announced_frames(path, c3d)
    if expected is not None and n_frames != expected:
        msg = (
            f'{path}: truncated C3D file: the header announces {expected} frames '
            f'({first}..{first + expected - 1}) but the data section holds {n_frames}'
        )
        raise CaptureError(msg)
    frame_times = (first + np.arange(n_frames, dtype=np.float64)) / rate
    analog_rate = float(header['analogs']['frame_rate'])
    n_samples = int(np.shape(c3d['data']['analogs'])[-1])
    per_frame = n_samples // n_frames if n_frames else 0
    if per_frame * n_frames != n_samples:
        msg = f'{path}: {n_samples} analog samples do not divide into {n_frames} point frames'
        raise CaptureError(msg)
    return Capture(
        source=path,
        point_rate=rate,
        first_frame=first,
        frame_times=frame_times,
        markers=markers,
        force_plates=_plates(path, c3d, frame_times, analog_rate, per_frame)
        if force_plates and per_frame
        else None,
        analogs=_analogs(c3d, frame_times, analog_rate, per_frame) if per_frame else None,
    )
