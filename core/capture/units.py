"""Conversion of the unit strings found in capture files to SI."""

from __future__ import annotations

_LENGTH = {
    'm': 1.0,
    'dm': 1e-1,
    'cm': 1e-2,
    'mm': 1e-3,
    'in': 0.0254,
    'ft': 0.3048,
    # spelled out, and 'mete': "meters" cut to the four characters a C3D string may hold
    'mete': 1.0,
    'meter': 1.0,
    'meters': 1.0,
    'metre': 1.0,
    'metres': 1.0,
}
_FORCE = {
    'N': 1.0,
    'NT': 1.0,
    'Nt': 1.0,
    'nt': 1.0,
    'kN': 1e3,
    'lbf': 4.4482216152605,
    'Newtons': 1.0,
}
_VOLTAGE = {'V': 1.0, 'mV': 1e-3, 'uV': 1e-6, 'µV': 1e-6, 'Volts': 1.0}
_SEPARATORS = ('.', '*', '·', ' ', '-')


def length_scale(unit: str) -> float | None:
    """Factor from ``unit`` to metres, or None when the unit is not a length."""
    return _LENGTH.get(unit.strip())


def to_si(unit: str) -> tuple[float, str]:
    """Factor and SI unit for a physical unit string of a capture file.

    Lengths become m, forces N, moments N m, voltages V. A unit this table
    does not know is returned unchanged with factor 1.0, so the value keeps
    the unit the file gives.
    """
    text = unit.strip()
    if text in _LENGTH:
        return _LENGTH[text], 'm'
    if text in _FORCE:
        return _FORCE[text], 'N'
    if text in _VOLTAGE:
        return _VOLTAGE[text], 'V'
    compact = text
    for separator in _SEPARATORS:
        compact = compact.replace(separator, '')
    for force, force_scale in _FORCE.items():
        rest = compact.removeprefix(force)
        if rest != compact and rest in _LENGTH:
            return force_scale * _LENGTH[rest], 'N m'
    return 1.0, text
