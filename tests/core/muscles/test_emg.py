"""EMG envelopes on a synthetic burst, and the side-step capture's channels matched to muscles."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pytest

from kinestream.core.capture.c3d import read_c3d
from kinestream.core.errors import CaptureError
from kinestream.core.model.custom import REFERENCE_HEIGHT
from kinestream.core.muscles.emg import envelope, match_channels
from kinestream.core.muscles.paths import custom_leg_muscles, read_muscles

if TYPE_CHECKING:
    from pathlib import Path

RATE = 1000.0


def test_emg_envelope_follows_the_amplitude_of_a_burst() -> None:
    rng = np.random.default_rng(7)
    t = np.arange(0, 2.0, 1 / RATE)
    amplitude = np.exp(-(((t - 1.0) / 0.15) ** 2))  # a 0.15 s burst at 1 s
    drift = 0.5 * np.sin(2 * np.pi * 0.5 * t)  # movement artefact, below the band
    raw = amplitude * rng.normal(0, 1, t.size) + drift
    result = envelope(np.stack([raw, 2 * raw], axis=1), RATE)
    assert result.shape == (t.size, 2)
    np.testing.assert_allclose(result.max(axis=0), 1.0)
    np.testing.assert_allclose(result[:, 0], result[:, 1], atol=1e-9)  # gain-free
    assert np.corrcoef(result[:, 0], amplitude)[0, 1] > 0.97
    assert abs(t[np.argmax(result[:, 0])] - 1.0) < 0.03


def test_emg_envelope_names_the_bad_channel() -> None:
    values = np.random.default_rng(0).normal(0, 1, (2000, 3))
    values[100, 1] = np.nan
    with pytest.raises(CaptureError, match=r'Voltage\.TA_Droit: non-finite'):
        envelope(values, RATE, labels=['a', 'Voltage.TA_Droit', 'c'])
    values[100, 1] = 0.0
    values[:, 2] = 0.0
    with pytest.raises(CaptureError, match='c: no signal'):
        envelope(values, RATE, labels=['a', 'b', 'c'])
    with pytest.raises(CaptureError, match=r'below 250\.0 Hz'):
        envelope(values, 500.0)


def test_emg_channels_of_the_side_step_match_both_models(data: Path) -> None:
    analogs = read_c3d(data / 'custom' / 'ChgtDirection04.c3d').analogs
    assert analogs is not None
    custom = [m.name for m in custom_leg_muscles(data / 'custom', height=REFERENCE_HEIGHT)]
    matches = match_channels(analogs.labels, custom)
    assert len(matches) == 16  # 8 muscles per side
    by_label = {m.label: [custom[k] for k in m.muscles] for m in matches}
    assert by_label['Voltage.GM_Droit'] == [f'GluteusMaximus{i}_r' for i in (3, 1, 2)]
    assert by_label['Voltage.PL_Gauche'] == ['PeroneusBrevis_l']  # CusToM has no longus
    assert by_label['Voltage.GasL_Droit'] == ['Gastrocnemius_r']
    osim = data / 'opensim' / 'gait2392_so' / 'subject01_simbody_adjusted_StaticOp.osim'
    gait = [m.name for m in read_muscles(osim)]
    by_label = {m.label: [gait[k] for k in m.muscles] for m in match_channels(analogs.labels, gait)}
    assert by_label['Voltage.GM_Droit'] == ['glut_max1_r', 'glut_max2_r', 'glut_max3_r']
    assert by_label['Voltage.PL_Droit'] == ['per_long_r']
    assert by_label['Voltage.GasL_Gauche'] == ['lat_gas_l']
    assert 'Electric Potential.1' not in by_label
