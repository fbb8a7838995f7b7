"""Which model a node or script uses: an OpenSim file, CusToM's own, or CusToM's legs.

A model is named by an .osim file, a CusToM BiomechanicalModel.mat (its
calibrated model, :mod:`kinestream.core.model.custom_mat`), or ``custom``:
the legs-only model generated from CusToM's tables, calibrated or not. A
calibration file (JSON, written by :func:`save_calibration`) holds the
segment length factors and the marker placements of a CusToM calibration.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from kinestream.core.errors import ModelError
from kinestream.core.model.custom import custom_leg_model
from kinestream.core.model.custom_mat import is_custom_model, read_custom_model
from kinestream.core.model.multibody import build_multibody
from kinestream.core.model.osim import Marker, read_osim
from kinestream.core.muscles.paths import MusclePaths, custom_leg_muscles, read_muscles

if TYPE_CHECKING:
    from collections.abc import Mapping

    from kinestream.core.model.osim import OsimModel
    from kinestream.core.muscles.paths import Muscle

CUSTOM = 'custom'


def muscle_physiology(model: str) -> bool:
    """Whether the model's muscles have force-length-velocity curves: OpenSim's, not CusToM's."""
    return model != CUSTOM and not is_custom_model(model)


@dataclass(frozen=True, slots=True)
class ModelSettings:
    """What names a model, as :func:`load_model` and its siblings take it.

    Attributes:
        model: an OpenSim file (.osim), a CusToM model (.mat), or ``custom``:
            CusToM's legs from the next four.
        tables: CusToM's tables folder (``custom`` only).
        height: the subject's height, m (``custom`` only; 0: the calibration's).
        mass: the subject's mass, kg (``custom`` only; 0: the calibration's).
        calibration: a calibration file of the subject, or None (``custom`` only).

    """

    model: str
    tables: Path | str | None = None
    height: float = 0.0
    mass: float = 0.0
    calibration: Path | str | None = None


def save_calibration(
    path: Path | str,
    *,
    height: float,
    mass: float,
    scales: Mapping[str, float],
    markers: Mapping[str, tuple[str, np.ndarray]],
) -> Path:
    """Write a calibration (never over an existing file): factors and {marker: (body, (3,) m)}."""
    path = Path(path)
    content = {
        'model': CUSTOM,
        'height_m': height,
        'mass_kg': mass,
        'segment_scales': {k: float(v) for k, v in scales.items()},
        'markers': {
            name: {'body': body, 'location_m': [float(v) for v in loc]}
            for name, (body, loc) in markers.items()
        },
    }
    with path.open('x', encoding='utf-8') as stream:
        json.dump(content, stream, indent=1)
    return path


def _read_calibration(calibration: Path | str | None) -> dict[str, Any]:
    if not calibration:
        return {}
    try:
        saved: dict[str, Any] = json.loads(Path(calibration).read_text(encoding='utf-8'))
    except (OSError, json.JSONDecodeError) as err:
        msg = f'{calibration}: cannot read the calibration: {err}'
        raise ModelError(msg) from err
    return saved


def load_muscles(settings: ModelSettings) -> tuple[Muscle, ...]:
    """The muscles of an .osim or a CusToM model (.mat), or CusToM's legs' for ``custom``.

    CusToM's muscle points scale with height only (a calibration's segment
    factors are not applied to them); the height comes from the calibration
    when not given.

    Raises:
        ModelError: missing or malformed input, naming it.

    """
    model, tables = settings.model, settings.tables
    if is_custom_model(model):
        return read_custom_model(model).muscles
    if model != CUSTOM:
        return read_muscles(Path(model))
    if tables is None:
        msg = f'model {CUSTOM}: give the folder of its tables (leg_*.csv)'
        raise ModelError(msg)
    height = settings.height or float(_read_calibration(settings.calibration).get('height_m', 0.0))
    return custom_leg_muscles(tables, height=height)


def load_model(settings: ModelSettings) -> OsimModel:
    """An OpenSim model file, a CusToM model (.mat), or ``custom``: CusToM's legs from ``tables``.

    With ``calibration``, the calibrated segment factors and marker placements
    are applied (height and mass come from the file when not given).

    Raises:
        ModelError: missing or malformed input, naming it.

    """
    model, tables, calibration = settings.model, settings.tables, settings.calibration
    if model != CUSTOM:
        if calibration:
            msg = f'calibration {calibration}: only for the {CUSTOM} model'
            raise ModelError(msg)
        return read_custom_model(model).osim if is_custom_model(model) else read_osim(model)
    saved = _read_calibration(calibration)
    height = settings.height or float(saved.get('height_m', 0.0))
    mass = settings.mass or float(saved.get('mass_kg', 0.0))
    if tables is None:
        msg = f'model {CUSTOM}: give the folder of its tables (leg_*.csv)'
        raise ModelError(msg)
    scales = dict(saved.get('segment_scales', {}))
    generated = custom_leg_model(tables, height=height, mass=mass, scales=scales)
    placed = saved.get('markers', {})
    if not placed:
        return generated
    try:
        markers = tuple(
            Marker(m.name, m.body, np.asarray(placed[m.name]['location_m'], dtype=np.float64))
            if m.name in placed
            else m
            for m in generated.markers
        )
    except (KeyError, TypeError, ValueError) as err:
        msg = f'{calibration}: malformed marker entry ({err})'
        raise ModelError(msg) from err
    return replace(generated, markers=markers)


def load_paths(settings: ModelSettings, *, osim: OsimModel | None = None) -> MusclePaths:
    """The muscles of a model on it (:func:`load_model`, :func:`load_muscles`).

    Args:
        settings: the model.
        osim: the model these settings name, when the caller has loaded it already.

    Raises:
        ModelError: missing or malformed input, naming it.

    """
    if osim is None:
        osim = load_model(settings)
    return MusclePaths(build_multibody(osim), load_muscles(settings))
