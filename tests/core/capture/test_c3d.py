"""C3D reading, checked file by file against a direct read by the reader that reads it; bad input.

Every C3D file of the shared data either reads, with the frames, labels and
values of ezc3d (or, for the files ezc3d refuses or reads without their
analog channels, of the pure-Python ``c3d`` package), or is refused naming
the file and the reason.
"""

from __future__ import annotations

import shutil
import warnings
from typing import TYPE_CHECKING

import c3d
import ezc3d
import numpy as np
import pytest
from c3d_samples import rotation_file
from conftest import DATA

from kinestream.core.capture.c3d import read_c3d
from kinestream.core.capture.files import read_capture
from kinestream.core.capture.records import unique_labels
from kinestream.core.errors import CaptureError

if TYPE_CHECKING:
    from pathlib import Path

    from kinestream.core.capture.records import Capture, ForcePlate

SHARED = sorted(
    str(path.relative_to(DATA))
    for folder in ('c3d', 'custom')
    for path in (DATA / folder).glob('*')
    if path.suffix.lower() == '.c3d'
)
#: The files ezc3d refuses, or reads without the analog channels the header announces,
#: and the c3d package reads: what they are read with.
C3D_PACKAGE = {
    'c3d/Eb015si.c3d': 'the MIPS processor format',
    'c3d/sample13_Dance.c3d': 'a parameter OFFSET that is not an integer (PhoeniX)',
    'c3d/sample28_type1.C3D': 'no ANALOG:RATE: ezc3d reads none of its analog samples',
}
#: Files with force plates that both readers read.
BOTH_WITH_PLATES = [
    'c3d/Eb015pi.c3d',
    'c3d/Eb015vi.c3d',
    'c3d/FP_Type1.c3d',
    'c3d/FP_Type3.c3d',
    'c3d/Gait.c3d',
    'c3d/Kistler.c3d',
    'c3d/PiG_Motion-FlatFoot-Full.c3d',
    'c3d/Qualisys.c3d',
    'c3d/TYPE-2.C3D',
    'c3d/TYPE-4.C3D',
    'custom/ChgtDirection04.c3d',
]
#: Point units found in the files, and the C3D default for a file without POINT:UNITS.
TO_METRES = {'mm': 1e-3, 'cm': 1e-2, 'm': 1.0, 'mete': 1.0, '': 1e-3}
#: SI factor of the analog units found in the files (unknown units, d.u., are kept).
ANALOG_SI = {
    'V': 1.0,
    'Volts': 1.0,
    'N': 1.0,
    'nt': 1.0,
    'Newtons': 1.0,
    'Nm': 1.0,
    'Nmm': 1e-3,
    'ntmm': 1e-3,
    'm': 1.0,
    'mm': 1e-3,
    'd.u.': 1.0,
}


def direct(path: Path) -> ezc3d.c3d:
    return ezc3d.c3d(str(path), extract_forceplat_data=True)


def package(path: Path) -> tuple[c3d.Reader, np.ndarray, np.ndarray]:
    """The c3d package's read: its reader, points (F, M, 5) and analogs (S, C)."""
    with path.open('rb') as stream, warnings.catch_warnings():
        warnings.simplefilter('ignore')
        reader = c3d.Reader(stream)
        frames = list(reader.read_frames())
    points = np.stack([p for _, p, _ in frames]).astype(np.float64)
    analogs = np.concatenate([a.T for _, _, a in frames]) if frames[0][2].size else np.zeros((0, 0))
    return reader, points, analogs


def package_strings(reader: c3d.Reader, name: str) -> list[str]:
    param = reader.get(name)
    return [] if param is None else [str(s).strip() for s in param.string_array]


def ezc3d_units(c3d_file: ezc3d.c3d) -> str:
    units = c3d_file['parameters']['POINT']['UNITS']['value']
    return units[0] if units else ''


def check_analogs(capture: Capture, values: np.ndarray, labels: list[str], units: list[str]):
    n_channels = values.shape[1]
    assert capture.analogs is not None
    units = units[:n_channels] + ['V'] * (n_channels - len(units))
    expected = values * np.array([ANALOG_SI[u] for u in units])
    np.testing.assert_allclose(capture.analogs.values, expected, rtol=1e-12, atol=0)
    named = labels[:n_channels]
    assert capture.analogs.labels == (
        *named,
        *(f'analog_{i + 1}' for i in range(len(named), n_channels)),
    )


def check_plates_against_ezc3d(capture: Capture, c3d_file: ezc3d.c3d) -> None:
    scale = TO_METRES[ezc3d_units(c3d_file)]
    for plate, platform in zip(
        capture.force_plates.plates if capture.force_plates else (),
        c3d_file['data']['platform'],
        strict=True,
    ):
        np.testing.assert_allclose(plate.force, platform['force'].T, rtol=1e-12)
        # ezc3d's type 1 moment has the opposite sign of its types 2 to 4
        sign = -1.0 if plate.type == 1 else 1.0
        np.testing.assert_allclose(
            plate.moment, sign * platform['moment'].T * scale, rtol=1e-12, atol=1e-12
        )
        np.testing.assert_allclose(plate.corners, platform['corners'].T * scale, rtol=1e-12)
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


def check_as_ezc3d_reads(capture: Capture, path: Path) -> None:
    c3d_file = direct(path)
    points = c3d_file['data']['points']
    expected = points[:3].transpose(2, 1, 0) * TO_METRES[ezc3d_units(c3d_file)]
    occluded = c3d_file['data']['meta_points']['residuals'][0].T < 0
    expected[occluded] = np.nan
    n_frames = points.shape[2]
    assert capture.n_frames == n_frames
    np.testing.assert_allclose(capture.markers.positions, expected, rtol=1e-12, atol=0)
    np.testing.assert_array_equal(capture.markers.valid, ~np.isnan(expected).any(axis=2))
    labels = c3d_file['parameters']['POINT']['LABELS']['value'][: points.shape[1]]
    labels += [f'point_{i + 1}' for i in range(len(labels), points.shape[1])]
    assert capture.markers.labels == unique_labels(labels)  # Gait.c3d repeats labels
    # POINT:RATE; where it is absent, the header's rate (which the c3d package falls back on)
    rate = c3d_file['header']['points']['frame_rate'] or package(path)[0].point_rate
    first = c3d_file['header']['points']['first_frame']
    np.testing.assert_allclose(capture.frame_times, (first + np.arange(n_frames)) / rate)
    analogs = c3d_file['data']['analogs'][0].T
    if analogs.size:
        check_analogs(
            capture,
            analogs,
            c3d_file['parameters']['ANALOG']['LABELS']['value'],
            c3d_file['parameters']['ANALOG']['UNITS']['value'],
        )
        per_frame = analogs.shape[0] // n_frames
        assert capture.analogs.sampling.frame(1) == slice(per_frame, 2 * per_frame)
        assert capture.analogs.sampling.rate == pytest.approx(per_frame * rate, rel=1e-12)
    check_plates_against_ezc3d(capture, c3d_file)


def check_as_the_c3d_package_reads(capture: Capture, path: Path) -> None:
    reader, points, analogs = package(path)
    units = package_strings(reader, 'POINT:UNITS')
    expected = points[:, :, :3] * TO_METRES[units[0] if units else '']
    invalid = points[:, :, 3] < 0
    expected[invalid] = np.nan
    assert capture.n_frames == points.shape[0]
    np.testing.assert_allclose(capture.markers.positions, expected, rtol=1e-12, atol=0)
    np.testing.assert_array_equal(capture.markers.valid, ~invalid)
    labels = package_strings(reader, 'POINT:LABELS')[: points.shape[1]]
    assert capture.markers.labels == tuple(labels)
    first = reader.first_frame - 1
    assert capture.first_frame == first
    np.testing.assert_allclose(
        capture.frame_times, (first + np.arange(points.shape[0])) / reader.point_rate
    )
    if analogs.size:
        check_analogs(
            capture,
            analogs,
            package_strings(reader, 'ANALOG:LABELS'),
            package_strings(reader, 'ANALOG:UNITS'),
        )
        assert capture.analogs.sampling.rate == pytest.approx(reader.analog_rate, rel=1e-12)
    else:
        assert capture.analogs is None


@pytest.mark.parametrize('name', SHARED)
def test_c3d_reads_every_shared_file_as_its_reader_does(data: Path, name: str) -> None:
    path = data / name
    capture = read_c3d(path)
    if name in C3D_PACKAGE:
        check_as_the_c3d_package_reads(capture, path)
    else:
        check_as_ezc3d_reads(capture, path)


@pytest.mark.parametrize('name', list(C3D_PACKAGE))
def test_c3d_files_ezc3d_cannot_read_are_refused_by_ezc3d_alone(data: Path, name: str) -> None:
    with pytest.raises(CaptureError, match=rf'{name.split("/")[1]}.*ezc3d cannot read'):
        read_c3d(data / name, reader='ezc3d')


def check_same_plates(ours: ForcePlate, theirs: ForcePlate, rtol: float) -> None:
    assert ours.type == theirs.type
    np.testing.assert_array_equal(ours.cop_valid, theirs.cop_valid)
    for field in ('corners', 'force', 'moment', 'center_of_pressure', 'free_moment', 'origin'):
        mine, other = getattr(ours, field), getattr(theirs, field)
        peak = np.abs(other[np.isfinite(other)]).max(initial=0.0)
        # NaN where unloaded in both
        np.testing.assert_allclose(mine, other, rtol=rtol, atol=rtol * peak)


@pytest.mark.parametrize('name', BOTH_WITH_PLATES)
def test_c3d_plates_from_the_channels_equal_ezc3d_s(data: Path, name: str) -> None:
    # the c3d package gives the plate channels only: the wrenches are computed from them
    ours = read_c3d(data / name, reader='c3d')
    theirs = read_c3d(data / name, reader='ezc3d')
    assert ours.force_plates is not None
    assert theirs.force_plates is not None
    for mine, other in zip(ours.force_plates.plates, theirs.force_plates.plates, strict=True):
        check_same_plates(mine, other, rtol=1e-12)
    np.testing.assert_array_equal(ours.markers.valid, theirs.markers.valid)
    np.testing.assert_allclose(ours.markers.positions, theirs.markers.positions, rtol=1e-6)
    np.testing.assert_allclose(ours.analogs.values, theirs.analogs.values, rtol=1e-12)


@pytest.mark.parametrize(
    'name', [*BOTH_WITH_PLATES, 'c3d/sample28_type1.C3D', 'c3d/sample15_FP1.C3D']
)
def test_c3d_plate_moment_is_the_force_at_the_centre_of_pressure_and_the_free_moment(
    data: Path, name: str
) -> None:
    plates = read_c3d(data / name).force_plates
    assert plates is not None
    for plate in plates.plates:
        loaded = plate.cop_valid
        arm = plate.center_of_pressure[loaded] - plate.corners.mean(axis=0)
        expected = np.cross(arm, plate.force[loaded]) + plate.free_moment[loaded]
        peak = np.abs(plate.moment).max()
        np.testing.assert_allclose(plate.moment[loaded], expected, rtol=0, atol=1e-9 * peak)


def test_c3d_mips_file_reads_as_its_intel_twin(data: Path) -> None:
    # c3d.org Sample01: the same data in the MIPS (SGI) and Intel formats
    mips = read_c3d(data / 'c3d' / 'Eb015si.c3d')
    intel = read_c3d(data / 'c3d' / 'Eb015pi.c3d')
    np.testing.assert_array_equal(mips.frame_times, intel.frame_times)
    assert mips.markers.labels == intel.markers.labels
    np.testing.assert_array_equal(mips.markers.valid, intel.markers.valid)
    np.testing.assert_allclose(mips.markers.positions, intel.markers.positions, rtol=1e-6)
    assert mips.analogs.labels == intel.analogs.labels
    np.testing.assert_allclose(mips.analogs.values, intel.analogs.values, rtol=1e-12)
    for mine, other in zip(mips.force_plates.plates, intel.force_plates.plates, strict=True):
        check_same_plates(mine, other, rtol=1e-12)
    for field in ('times', 'labels', 'contexts', 'descriptions', 'subjects'):
        np.testing.assert_array_equal(getattr(mips.events, field), getattr(intel.events, field))


def test_c3d_without_analog_rate_keeps_its_channels_and_plates(data: Path, tmp_path: Path) -> None:
    path = data / 'c3d' / 'sample28_type1.C3D'
    capture = read_c3d(path)
    # the same file with ANALOG:RATE written (by the c3d package's writer), read by ezc3d
    copy = tmp_path / 'with_rate.c3d'
    with path.open('rb') as stream, warnings.catch_warnings():
        warnings.simplefilter('ignore')
        writer = c3d.Writer.from_reader(c3d.Reader(stream), 'copy')
    with copy.open('wb') as stream:
        writer.write(stream)
    assert direct(copy)['parameters']['ANALOG']['RATE']['value'][0] > 0
    check_as_ezc3d_reads(capture, copy)
    assert capture.force_plates is not None
    assert capture.force_plates.plates[0].cop_valid.any()


def test_c3d_without_point_rate_takes_the_header_rate(data: Path) -> None:
    path = data / 'c3d' / 'Kistler.c3d'
    capture = read_c3d(path)
    reader, _, _ = package(path)
    assert reader.get('POINT:RATE') is None
    assert capture.point_rate == reader.header.frame_rate
    analog_rate = direct(path)['parameters']['ANALOG']['RATE']['value'][0]
    assert capture.analogs.sampling.rate == pytest.approx(analog_rate, rel=1e-12)
    assert capture.force_plates.sampling.rate == pytest.approx(analog_rate, rel=1e-12)


def test_c3d_point_units_mete_are_metres(data: Path) -> None:
    path = data / 'c3d' / 'sample15_FP1.C3D'
    capture = read_c3d(path)
    c3d_file = direct(path)
    assert ezc3d_units(c3d_file) == 'mete'
    points = c3d_file['data']['points'][:3].transpose(2, 1, 0)
    valid = capture.markers.valid
    np.testing.assert_allclose(capture.markers.positions[valid], points[valid], rtol=1e-12)
    corners = c3d_file['parameters']['FORCE_PLATFORM']['CORNERS']['value'][:, :, 0].T
    np.testing.assert_allclose(capture.force_plates.plates[0].corners, corners, rtol=1e-12)


def test_c3d_event_group_events_are_exposed_in_time_order(data: Path) -> None:
    for name in ('PiG_Motion-FlatFoot-Full.c3d', 'Qualisys.c3d'):
        path = data / 'c3d' / name
        group = direct(path)['parameters']['EVENT']
        used = group['USED']['value'][0]
        minutes, seconds = (
            np.asarray(group['TIMES']['value']).reshape(-1, order='F').reshape(-1, 2).T
        )
        times = 60 * minutes + seconds
        contexts = group['CONTEXTS']['value'] if 'CONTEXTS' in group else [''] * used
        expected = sorted(zip(times, group['LABELS']['value'], contexts, strict=True))
        events = read_c3d(path).events
        assert events is not None
        assert len(events.times) == used
        assert list(zip(events.times, events.labels, events.contexts, strict=True)) == expected


def test_c3d_header_events_are_exposed_when_there_is_no_event_group(data: Path) -> None:
    for name in ('Eb015pi.c3d', 'Eb015vi.c3d', 'Eb015si.c3d'):
        path = data / 'c3d' / name
        header = package(path)[0].header
        expected = sorted(
            zip(header.event_timings, (label.strip() for label in header.event_labels), strict=True)
        )
        events = read_c3d(path).events
        assert events is not None
        assert list(zip(events.times, events.labels, strict=True)) == expected
        assert events.contexts == ('',) * len(expected)
        assert np.all(np.diff(events.times) >= 0)
    # the c3d package refuses this one: ezc3d's header events, the slots with a label
    path = data / 'c3d' / 'sample15_FP1.C3D'
    header = direct(path)['header']['events']
    expected = sorted(
        (time, label.strip())
        for time, label in zip(header['events_time'], header['events_label'], strict=True)
        if label.strip()
    )
    events = read_c3d(path).events
    assert sorted(zip(events.times, events.labels, strict=True)) == expected
    assert np.all(np.diff(events.times) >= 0)


def test_c3d_without_events_has_none(data: Path) -> None:
    # its EVENT group is there, with no event
    assert read_c3d(data / 'custom' / 'ChgtDirection04.c3d').events is None


@pytest.mark.parametrize('ratio', [1, 2])
def test_c3d_rotations_are_the_segment_poses_written(tmp_path: Path, ratio: int) -> None:
    path = tmp_path / 'rotations.c3d'
    poses = rotation_file(path, ratio=ratio)
    written = poses.transpose(3, 2, 0, 1)  # (S, R, 4, 4)
    read_back = direct(path)['data']['rotations'].transpose(3, 2, 0, 1)
    for reader in ('ezc3d', 'c3d'):
        capture = read_c3d(path, reader=reader)
        rotations = capture.rotations
        assert rotations is not None
        assert rotations.labels == ('pelvis', 'thigh')
        assert rotations.sampling.rate == capture.point_rate * ratio
        assert rotations.sampling.frame(1) == slice(ratio, 2 * ratio)
        np.testing.assert_array_equal(rotations.valid, np.isfinite(written).all(axis=(2, 3)))
        # the file holds 32-bit floats
        np.testing.assert_allclose(rotations.rotation, written[..., :3, :3], atol=1e-7)
        np.testing.assert_allclose(rotations.translation, written[..., :3, 3] * 1e-3, rtol=1e-7)
        np.testing.assert_array_equal(rotations.rotation, read_back[..., :3, :3])
        np.testing.assert_array_equal(rotations.translation, read_back[..., :3, 3] * 1e-3)


def test_c3d_without_rotations_has_none(data: Path) -> None:
    assert read_c3d(data / 'c3d' / 'Gait.c3d').rotations is None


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


def test_c3d_file_neither_reader_reads_is_refused_with_both_reasons(
    data: Path, tmp_path: Path
) -> None:
    # a file the c3d package refuses (its analog counts), marked MIPS, which ezc3d refuses
    source = bytearray((data / 'c3d' / 'sample15_FP1.C3D').read_bytes())
    source[(source[0] - 1) * 512 + 3] = 86
    bad = tmp_path / 'bad.c3d'
    bad.write_bytes(bytes(source))
    with pytest.raises(
        CaptureError, match=r'bad\.c3d: neither.*ezc3d: .*MIPS.*; the c3d package: '
    ):
        read_c3d(bad)


def test_c3d_unknown_processor_is_refused(data: Path, tmp_path: Path) -> None:
    source = bytearray((data / 'c3d' / 'Gait.c3d').read_bytes())
    source[(source[0] - 1) * 512 + 3] = 99
    bad = tmp_path / 'odd.c3d'
    bad.write_bytes(bytes(source))
    with pytest.raises(CaptureError, match=r'odd\.c3d: unknown processor format 99'):
        read_c3d(bad)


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
