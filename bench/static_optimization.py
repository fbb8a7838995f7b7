"""Static optimisation per frame on gait2392's SO trial (151 frames), beside OpenSim's.

Ours: every frame solved from its coordinates, speeds and torques, moment arms
and muscle capacities included (the inverse dynamics before is not counted:
OpenSim's figure includes its own), for p = 2 (OSQP), p = 3 (SQP) and min/max.
OpenSim 4.6's AnalyzeTool + StaticOptimization runs in the optional bench venv
(.venv-opensim, made by `make bench`; skipped when absent) on the same files.
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from inverse_dynamics import DATA, opensim_run

from kinestream.core.capture.opensim_files import read_table
from kinestream.core.model.actuators import read_actuators
from kinestream.core.model.external_loads import read_external_loads
from kinestream.core.model.multibody import build_multibody
from kinestream.core.model.osim import read_osim
from kinestream.core.muscles.paths import MusclePaths, read_muscles
from kinestream.core.muscles.recruitment.criteria import MinMax, PolynomialCriterion
from kinestream.core.muscles.recruitment.optimization import StaticOptimization
from kinestream.core.muscles.so_tool import run_static_optimization

if TYPE_CHECKING:
    from kinestream.core.capture.opensim_files import Table
    from kinestream.core.model.actuators import Actuator
    from kinestream.core.model.external_loads import ExternalLoads

FOLDER = DATA / 'gait2392_so'
PASSES = 3  # the trial solved this many times in a row; the fastest pass counts


class SoTrial(NamedTuple):
    """gait2392's static-optimisation trial: the muscles on the model, residuals, data."""

    paths: MusclePaths
    actuators: tuple[Actuator, ...]
    kinematics: Table
    loads: ExternalLoads


def so_trial() -> SoTrial:
    """Read the trial's model, actuators, coordinates and external loads."""
    model = FOLDER / 'subject01_simbody_adjusted_StaticOp.osim'
    return SoTrial(
        paths=MusclePaths(build_multibody(read_osim(model)), read_muscles(model)),
        actuators=read_actuators(FOLDER / 'gait2392_SO_weak_Residual_Actuators.xml'),
        kinematics=read_table(FOLDER / 'subject01_walk1_Kinematics.sto'),
        loads=read_external_loads(FOLDER / 'foot_floor_loads.xml'),
    )


def main() -> int:
    paths, actuators, kinematics, loads = so_trial()
    opensim = opensim_run('opensim_so.py', FOLDER)
    reference = None
    if opensim is None:
        print('OpenSim column skipped: no .venv-opensim (`make bench` makes it)')
    else:
        reference = float(opensim['seconds']) / int(opensim['frames'])
        print(
            f'OpenSim {opensim["version"]} StaticOptimization: {reference * 1e3:.1f} ms per frame '
            f'({opensim["frames"]} frames)'
        )
    for label, criterion in (
        ('polynomial p = 2 (active set, else OSQP)', PolynomialCriterion(2.0)),
        ('polynomial p = 3 (SQP)', PolynomialCriterion(3.0)),
        ('min/max (HiGHS)', MinMax()),
    ):
        optimization = StaticOptimization(paths, actuators, criterion=criterion)
        best = np.inf
        for _ in range(PASSES):
            trial = run_static_optimization(
                optimization, kinematics, loads, step_interval=10, start=0.5, end=1.999
            )
            best = min(best, float(np.mean(trial.seconds)))
        ratio = f', {reference / best:.0f}x OpenSim' if reference else ''
        statuses = {str(s): trial.status.count(s) for s in set(trial.status)}
        print(f'ours, {label}: {best * 1e3:.3f} ms per frame{ratio}  {statuses}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
