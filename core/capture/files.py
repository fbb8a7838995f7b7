"""Open a capture file by its kind: C3D, or OpenSim .trc markers with a .mot of ground reactions.

With an ExternalLoads file, the ground reactions of a .mot are the file's
ExternalForces, one plate each
(:func:`~kinestream.core.model.external_loads.external_force_plates`), else
one plate per column group.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from kinestream.core.capture.c3d import read_c3d
from kinestream.core.capture.opensim_files import read_table, read_trc_capture
from kinestream.core.errors import CaptureError
from kinestream.core.model.external_loads import (
    external_force_plates,
    load_samples,
    read_external_loads,
)

if TYPE_CHECKING:
    from kinestream.core.capture.records import Capture

SUFFIXES = ('.c3d', '.trc')


def read_capture(
    path: Path | str, *, grf: Path | str | None = None, loads: Path | str | None = None
) -> Capture:
    """Read a capture: a C3D file, or a .trc file with an optional GRF .mot (``grf``).

    ``loads``: an ExternalLoads .xml that chooses the GRF's columns (its
    datafile when ``grf`` is not given).

    Raises:
        CaptureError: unknown kind of file, a GRF file given with a C3D file,
            or any error of the reader, naming the file.
        ModelError: a bad ExternalLoads file.

    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == '.c3d':
        if grf or loads:
            msg = f'{path}: a C3D file carries its own force plates; grf and loads do not apply'
            raise CaptureError(msg)
        return read_c3d(path)
    if suffix == '.trc':
        if not loads:
            return read_trc_capture(path, grf or None)
        capture = read_trc_capture(path)
        external = read_external_loads(loads)
        samples = load_samples(external, read_table(grf) if grf else None)
        plates = external_force_plates(samples, capture.frame_times, source=loads)
        return replace(capture, force_plates=plates)
    msg = f'{path}: unknown kind of capture file {suffix!r}; expected one of {", ".join(SUFFIXES)}'
    raise CaptureError(msg)
