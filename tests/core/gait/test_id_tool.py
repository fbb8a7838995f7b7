"""The inverse-dynamics tool on subject01 walk1 against OpenSim's outputs; filtering checks."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pytest

from kinestream.core.capture.opensim_files import read_table
from kinestream.core.errors import ModelError
from kinestream.core.gait.filtering import (
    butterworth_zero_phase,
    reflect_pad,
    smooth_and_differentiate,
)
from kinestream.core.gait.id_tool import run_inverse_dynamics
from kinestream.core.model.external_loads import read_external_loads
from kinestream.core.model.multibody import build_multibody
from kinestream.core.model.osim import read_osim

if TYPE_CHECKING:
    from pathlib import Path

RMS_BOUND = 2.0  # N m (N), the bound per coordinate over the 73 reference frames
REFERENCES = [
    'opensim_run_inverse_dynamics.sto',
    'gait2392_id/OutputReference/ResultsInverseDynamics/InverseDynamicsOutput.sto',
]


@pytest.fixture(scope='module')
def walk1(data: Path):
    folder = data / 'opensim' / 'gait2392_id'
    multibody = build_multibody(read_osim(folder / 'OutputReference' / 'subject01_simbody.osim'))
    loads = read_external_loads(folder / 'subject01_walk1_grf.xml')
    times, tau = run_inverse_dynamics(
        multibody, read_table(folder / 'subject01_walk1_ik.mot'), loads, start=0.4, end=1.6
    )
    return multibody, times, tau


@pytest.mark.parametrize('reference', REFERENCES)
def test_id_tool_agrees_with_opensim(walk1, data: Path, reference: str) -> None:
    multibody, times, tau = walk1
    table = read_table(data / 'opensim' / reference)
    np.testing.assert_allclose(times, table.times, atol=1e-5)
    for i, name in enumerate(multibody.coordinates):
        column = f'{name}_moment' if multibody.rotational[i] else f'{name}_force'
        error = tau[:, i] - table.column(column)
        assert np.sqrt(np.mean(error**2)) < RMS_BOUND, (
            f'{name}: rms {np.sqrt(np.mean(error**2)):.3f}'
        )


def test_id_tool_missing_coordinate_is_named(walk1, data: Path, tmp_path: Path) -> None:
    multibody, _, _ = walk1
    source = (data / 'opensim' / 'gait2392_id' / 'subject01_walk1_ik.mot').read_text()
    bad = tmp_path / 'no_knee.mot'
    bad.write_text(source.replace('knee_angle_r', 'knee_r_renamed'))
    with pytest.raises(ModelError, match=r'no_knee\.mot.*knee_angle_r'):
        run_inverse_dynamics(multibody, read_table(bad))


def opensim_recursion(step: float, cutoff: float, signal: np.ndarray) -> np.ndarray:
    """OpenSim's Signal::LowpassIIR written out sample by sample, a second implementation."""
    wa = np.tan(np.pi * cutoff * step)
    denom = (wa + 1) * (wa * wa + wa + 1)
    a = np.array([1, 3, 3, 1]) * wa**3 / denom
    b = np.array(
        [
            1,
            (3 * wa**3 + 2 * wa**2 - 2 * wa - 3) / denom,
            (3 * wa**3 - 2 * wa**2 - 2 * wa + 3) / denom,
            (wa - 1) * (wa**2 - wa + 1) / denom,
        ]
    )

    def one_pass(x: np.ndarray) -> np.ndarray:
        y = x.copy()
        for i in range(3, len(x)):
            y[i] = a @ x[i - 3 : i + 1][::-1] - b[1:] @ y[i - 3 : i][::-1]
        return y

    return one_pass(one_pass(signal)[::-1])[::-1]


def test_filtering_butterworth_matches_the_recursion() -> None:
    signal = np.random.default_rng(7).normal(size=(120, 3))
    ours = butterworth_zero_phase(signal, 60.0, 6.0)
    for column in range(3):
        np.testing.assert_allclose(
            ours[:, column], opensim_recursion(1 / 60, 6.0, signal[:, column]), atol=1e-12
        )


def test_filtering_pad_keeps_value_and_slope() -> None:
    times = np.linspace(0.0, 1.0, 11)
    values = np.sin(times)[:, None]
    padded_times, padded = reflect_pad(times, values, 5)
    assert padded.shape == (21, 1)
    np.testing.assert_allclose(np.diff(padded_times), 0.1)
    # odd reflection about the end points: the slope carries across each end
    np.testing.assert_allclose(padded[5] - padded[4], padded[6] - padded[5], rtol=0.05)


def test_filtering_derivatives_of_a_polynomial_are_exact() -> None:
    times = np.linspace(0.0, 2.0, 121)
    values = np.stack([times**3, 2 * times**2 - times], axis=1)
    _, q, qd, qdd = smooth_and_differentiate(times, values, cutoff=None)
    np.testing.assert_allclose(q, values, atol=1e-12)
    np.testing.assert_allclose(qd, np.stack([3 * times**2, 4 * times - 1], axis=1), atol=1e-8)
    np.testing.assert_allclose(
        qdd, np.stack([6 * times, np.full_like(times, 4.0)], axis=1), atol=1e-6
    )
