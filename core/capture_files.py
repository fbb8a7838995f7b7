"""Open a capture file by its kind: C3D, or OpenSim .trc markers with a .mot of ground reactions."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from kinestream.core.c3d import read_c3d
from kinestream.core.errors import CaptureError
from kinestream.core.opensim_files import read_trc_capture

if TYPE_CHECKING:
    from kinestream.core.capture import Capture

SUFFIXES = ('.c3d', '.trc')


def read_capture(path: Path | str, *, grf: Path | str | None = None) -> Capture:
    """Read a capture: a C3D file, or a .trc file with an optional GRF .mot (``grf``).

    Raises:
        CaptureError: unknown kind of file, a GRF file given with a C3D file,
            or any error of the reader, naming the file.

    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == '.c3d':
        if grf:
            msg = f'{path}: a C3D file carries its own force plates; grf {grf} is not used with it'
            raise CaptureError(msg)
        return read_c3d(path)
    if suffix == '.trc':
        return read_trc_capture(path, grf or None)
    msg = f'{path}: unknown kind of capture file {suffix!r}; expected one of {", ".join(SUFFIXES)}'
    raise CaptureError(msg)
