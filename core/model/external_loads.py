"""OpenSim ExternalLoads files: which body each force of a GRF table acts on.

Each ExternalForce names its body and the column prefixes of its force,
point and torque in the data file (``<prefix>x``, ``y``, ``z``). Forces,
points and torques expressed in ground are supported; others are refused by name.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from scipy.interpolate import CubicSpline

from kinestream.core.dynamics import BodyLoad
from kinestream.core.errors import ModelError
from kinestream.core.model.osim import GROUND, parse_xml
from kinestream.core.opensim_files import read_table

if TYPE_CHECKING:
    import xml.etree.ElementTree as ET

    import numpy.typing as npt

    from kinestream.core.opensim_files import Table

    FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class ExternalForce:
    """One external force: its body and the column prefixes of its data."""

    name: str
    body: str
    force: str
    point: str
    torque: str


@dataclass(frozen=True, slots=True)
class ExternalLoads:
    """The forces of an ExternalLoads file and its data file (None when it names none)."""

    source: Path
    forces: tuple[ExternalForce, ...]
    datafile: Path | None


def _text(element: ET.Element, tag: str) -> str:
    found = element.find(tag)
    return '' if found is None or found.text is None else found.text.strip()


def read_external_loads(path: Path | str) -> ExternalLoads:
    """Read an ExternalLoads XML file (old and new formats).

    Raises:
        ModelError: missing or malformed file, or a force not expressed in ground.

    """
    path = Path(path)
    loads = parse_xml(path).find('ExternalLoads')
    if loads is None:
        msg = f'{path}: no <ExternalLoads>'
        raise ModelError(msg)
    forces = []
    for element in loads.findall('objects/ExternalForce'):
        name = element.get('name', '')
        if _text(element, 'isDisabled').lower() == 'true':
            continue
        for tag in ('force_expressed_in_body', 'point_expressed_in_body'):
            frame = _text(element, tag) or GROUND
            if frame != GROUND:
                msg = (
                    f'{path}: ExternalForce "{name}": {tag} is {frame!r}; only ground is supported'
                )
                raise ModelError(msg)
        body = _text(element, 'applied_to_body')
        if not body:
            msg = f'{path}: ExternalForce "{name}": no applied_to_body'
            raise ModelError(msg)
        forces.append(
            ExternalForce(
                name=name,
                body=body,
                force=_text(element, 'force_identifier'),
                point=_text(element, 'point_identifier'),
                torque=_text(element, 'torque_identifier'),
            )
        )
    datafile = _text(loads, 'datafile')
    return ExternalLoads(
        source=path, forces=tuple(forces), datafile=path.parent / datafile if datafile else None
    )


def body_loads(
    loads: ExternalLoads, times: FloatArray, table: Table | None = None
) -> list[BodyLoad]:
    """The loads at ``times`` (F,), from ``table`` or the file's own data file.

    Each column is interpolated by a cubic spline through its samples, as
    OpenSim's ExternalForce does; outside the table's time span the load is zero.

    Raises:
        ModelError: no data, or a column the file names is missing from it.

    """
    if table is None:
        if loads.datafile is None:
            msg = f'{loads.source}: no <datafile>, and no data table given'
            raise ModelError(msg)
        table = read_table(loads.datafile)
    inside = (times >= table.times[0]) & (times <= table.times[-1])

    def vector(prefix: str, force: ExternalForce) -> FloatArray:
        if not prefix:
            return np.zeros((len(times), 3))
        names = [f'{prefix}{axis}' for axis in 'xyz']
        missing = [n for n in names if n not in table.columns]
        if missing:
            msg = (
                f'{loads.source}: ExternalForce "{force.name}": '
                f'columns {missing} not in {table.source}'
            )
            raise ModelError(msg)
        columns = np.stack([table.column(n) for n in names], axis=1)
        values = CubicSpline(table.times, columns, axis=0)(times)
        return np.where(inside[:, None], values, 0.0)

    return [
        BodyLoad(
            body=f.body,
            force=vector(f.force, f),
            point=vector(f.point, f),
            torque=vector(f.torque, f),
        )
        for f in loads.forces
    ]
