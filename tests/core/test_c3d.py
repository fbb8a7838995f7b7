"""C3D reading, checked against a direct ezc3d read of the same files, and bad input."""

from __future__ import annotations

import shutil
from typing import TYPE_CHECKING

import ezc3d
import numpy as np
import pytest

from kinestream.core.c3d import read_c3d
from kinestream.core.capture_files import read_capture
from kinestream.core.errors import CaptureError

if TYPE_CHECKING:
    from pathlib import Path

READABLE = [
    'c3d/Eb015pi.c3d',
    'c3d/Eb015vi.c3d',
    'c3d/FP_Type1.c3d',
    'c3d/FP_Type3.c3d',
    'c3d/Gait.c3d',
    'c3d/PiG_Motion-FlatFoot-Full.c3d',
    'c3d/Qualisys.c3d',
    'c3d/TYPE-2.C3D',
    'c3d/TYPE-4.C3D',
    'c3d/read_NOTworking2.c3d',
    'custom/ChgtDirection04.c3d',
    'custom/JOTH_Fin_125HzModif.c3d',
    'custom/Record_12.c3d',
]
TO_METRES = {'mm': 1e-3, 'cm': 1e-2, 'm': 1.0}


def direct(path: Path) -> ezc3d.c3d:
    return ezc3d.c3d(str(path), extract_forceplat_data=True)


@pytest.mark.parametrize('name', READABLE)
def test_c3d_matches_direct_ezc3d_read(data: Path, name: str) -> None:
    path = data / name
    capture = read_c3d(path)
    c3d = direct(path)
    points = c3d['data']['points']
    unit = c3d['parameters']['POINT']['UNITS']['value'][0]
    expected = points[:3].transpose(2, 1, 0) * TO_METRES[unit]
    occluded = c3d['data']['meta_points']['residuals'][0].T < 0
    expected[occluded] = np.nan
    n_frames = points.shape[2]
    assert capture.n_frames == n_frames
    np.testing.assert_allclose(capture.markers.positions, expected, rtol=1e-12, atol=0)
    np.testing.assert_array_equal(capture.markers.valid, ~np.isnan(expected).any(axis=2))
    rate = c3d['header']['points']['frame_rate']
    first = c3d['header']['points']['first_frame']
    np.testing.assert_allclose(capture.frame_times, (first + np.arange(n_frames)) / rate)
    analogs = c3d['data']['analogs'][0]
    if analogs.size:
        assert capture.analogs is not None
        assert capture.analogs.values.shape == analogs.T.shape
        per_frame = analogs.shape[1] // n_frames
        assert capture.analogs.sampling.frame(1) == slice(per_frame, 2 * per_frame)
    for plate, platform in zip(
        capture.force_plates.plates if capture.force_plates else (),
        c3d['data']['platform'],
        strict=True,
    ):
        scale = TO_METRES[platform['unit_position']]
        np.testing.assert_allclose(plate.force, platform['force'].T, rtol=1e-12)
        np.testing.assert_allclose(plate.moment, platform['moment'].T * scale, rtol=1e-12)
        loaded = plate.cop_valid
        np.testing.assert_allclose(
            plate.center_of_pressure[loaded],
            platform['center_of_pressure'].T[loaded] * scale,
            rtol=1e-12,
        )
        np.testing.assert_allclose(
            plate.free_moment[loaded], platform['Tz'].T[loaded] * scale, rtol=1e-12
        )
        assert np.isnan(plate.center_of_pressure[~loaded]).all()


def test_c3d_force_plates_on_the_subject_carry_body_weight(data: Path) -> None:
    capture = read_c3d(data / 'custom' / 'ChgtDirection04.c3d')
    assert capture.force_plates is not None
    assert [p.type for p in capture.force_plates.plates] == [2, 2, 2]
    total = sum(p.force for p in capture.force_plates.plates)
    # a standing-to-side-step trial: the vertical load is of the order of body weight (80 kg)
    assert 300.0 < np.median(np.abs(total[:, 2])) < 2000.0


def test_c3d_missing_file_is_named(tmp_path: Path) -> None:
    missing = tmp_path / 'nowhere.c3d'
    with pytest.raises(CaptureError, match=r'nowhere\.c3d'):
        read_c3d(missing)


def test_c3d_not_a_c3d_file_is_refused(tmp_path: Path) -> None:
    fake = tmp_path / 'notes.c3d'
    fake.write_text('frame,x,y,z\n1,2,3,4\n' * 100)
    with pytest.raises(CaptureError, match=r'notes\.c3d.*not a C3D'):
        read_c3d(fake)


def test_c3d_truncated_file_is_refused(data: Path, tmp_path: Path) -> None:
    source = (data / 'custom' / 'ChgtDirection04.c3d').read_bytes()
    cut = tmp_path / 'cut.c3d'
    cut.write_bytes(source[: len(source) // 2])
    with pytest.raises(CaptureError, match=r'cut\.c3d.*truncated'):
        read_c3d(cut)


def test_c3d_mips_file_is_refused_with_the_reason(data: Path) -> None:
    with pytest.raises(CaptureError, match=r'Eb015si\.c3d.*MIPS'):
        read_c3d(data / 'c3d' / 'Eb015si.c3d')


def test_c3d_without_force_plates_has_none(data: Path) -> None:
    capture = read_c3d(data / 'custom' / 'JOTH_Fin_125HzModif.c3d')
    assert capture.force_plates is None


def test_c3d_gaps_are_flagged_invalid_never_numbers(data: Path) -> None:
    capture = read_c3d(data / 'c3d' / 'Gait.c3d')
    markers = capture.markers
    assert (~markers.valid).any(), 'Gait.c3d has occluded markers'
    assert np.isnan(markers.positions[~markers.valid]).all()
    assert np.isfinite(markers.positions[markers.valid]).all()


def test_capture_unknown_suffix_is_refused(tmp_path: Path, data: Path) -> None:
    other = tmp_path / 'trial.csv'
    shutil.copy(data / 'custom' / 'JOTH_Fin_PD.csv', other)
    with pytest.raises(CaptureError, match=r'trial\.csv.*unknown kind'):
        read_capture(other)
