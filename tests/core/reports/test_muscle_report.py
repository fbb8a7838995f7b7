"""The muscle report: groups from the model's structure, a PNG never written over."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pytest

from kinestream.core.model.loading import ModelSettings, load_paths
from kinestream.core.muscles.emg import EmgMatch
from kinestream.core.reports.muscle_forces import MuscleRecording, muscle_groups, write_report

if TYPE_CHECKING:
    from pathlib import Path

PNG = b'\x89PNG\r\n\x1a\n'


def test_report_groups_muscles_by_the_joints_they_cross(data: Path) -> None:
    paths = load_paths(
        ModelSettings(
            str(data / 'opensim' / 'gait2392_so' / 'subject01_simbody_adjusted_StaticOp.osim')
        )
    )
    groups = {k: {paths.names[m] for m in v} for k, v in muscle_groups(paths).items()}
    assert sum(len(v) for v in groups.values()) == len(paths.names)
    assert {'rect_fem_r', 'semiten_r', 'bifemlh_r'} <= groups['hip+knee (right)']
    assert groups['knee (right)'] == {'bifemsh_r', 'vas_med_r', 'vas_int_r', 'vas_lat_r'}
    assert groups['knee+ankle+subtalar (left)'] == {'med_gas_l', 'lat_gas_l'}


def test_report_writes_a_png_once(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    times = np.arange(100) / 100
    activations = rng.uniform(0.01, 1, (100, 3))
    recording = MuscleRecording(
        method='polynomial',
        names=('a_r', 'b_r', 'a_l'),
        times=times,
        forces=activations * 1000,
        activations=activations,
        statuses=('solved',) * 50 + ('overflow',) * 50,
    )
    emg_times = np.arange(0, 1, 1e-3)
    envelope = np.interp(emg_times, times, activations[:, 0] / activations[:, 0].max())
    match = EmgMatch(channel=0, label='Voltage.A_Droit', abbreviation='A', side='r', muscles=(0,))
    out = tmp_path / 'report.png'
    comparisons = write_report(
        recording,
        out,
        groups={'right': [0, 1], 'left': [2]},
        emg=(emg_times, envelope[:, None], [match]),
    )
    assert out.read_bytes()[:8] == PNG
    assert comparisons[0].correlation == pytest.approx(1.0, abs=1e-6)  # the same signal
    with pytest.raises(FileExistsError):
        write_report(recording, out, groups={'all': [0, 1, 2]})
