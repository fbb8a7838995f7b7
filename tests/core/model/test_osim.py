"""Reading .osim files: the real gait2392 model, and malformed ones named in the error."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from kinestream.core.errors import ModelError
from kinestream.core.model.osim import read_osim

MODEL = Path('opensim') / 'gait2392_id' / 'OutputReference' / 'subject01_simbody.osim'


def test_osim_gait2392_matches_opensim_tables(data: Path) -> None:
    model = read_osim(data / MODEL)
    bodies = np.genfromtxt(
        data / 'opensim' / 'reference_geometry' / 'bodies_id_model.csv',
        delimiter=',',
        names=True,
        dtype=None,
        encoding='utf-8',
    )
    for row in bodies:
        body = model.bodies[row['body']]
        assert body.mass == pytest.approx(
            row['mass_kg'] if 'mass_kg' in row.dtype.names else row[1], rel=1e-9
        )
    assert len(model.markers) == 39
    assert len(model.coordinates) == 23


def test_osim_unsupported_joint_is_named(data: Path, tmp_path: Path) -> None:
    text = (data / MODEL).read_text()
    start = text.index('<CustomJoint name="mtp_r">')
    end = text.index('</CustomJoint>', start) + len('</CustomJoint>')
    ball = (
        text[start:end]
        .replace('<CustomJoint name="mtp_r">', '<BallJoint name="mtp_r">')
        .replace('</CustomJoint>', '</BallJoint>')
    )
    bad = tmp_path / 'ball.osim'
    bad.write_text(text[:start] + ball + text[end:])
    with pytest.raises(ModelError, match=r'ball\.osim.*BallJoint "mtp_r".*unsupported joint type'):
        read_osim(bad)


def test_osim_malformed_element_is_named(data: Path, tmp_path: Path) -> None:
    text = (data / MODEL).read_text()
    bad = tmp_path / 'bad.osim'
    bad.write_text(
        text.replace('<mass>8.9840382299999995</mass>', '<mass>heavy</mass>', 1).replace(
            '<inertia>0.17022100000000001 0.044621000000000001 0.17950099999999999 0 0 0</inertia>',
            '<inertia>1 2</inertia>',
            1,
        )
    )
    with pytest.raises(ModelError, match=r'Body "femur_r".*<inertia> has 2 numbers'):
        read_osim(bad)


def test_osim_not_xml(tmp_path: Path) -> None:
    bad = tmp_path / 'notes.osim'
    bad.write_text('not a model')
    with pytest.raises(ModelError, match=r'notes\.osim.*not well-formed'):
        read_osim(bad)
