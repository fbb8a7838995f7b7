"""Static optimisation of a whole trial, as OpenSim's AnalyzeTool with a StaticOptimization.

Coordinates (.mot/.sto) are differentiated (and low-passed if a cutoff is
given, :func:`kinestream.core.gait.id_tool.smoothed_trajectory`); the joint torques
of every ``step_interval``-th frame in the time range come from inverse
dynamics with the external loads; each frame is then recruited by a
:class:`~kinestream.core.muscles.recruitment.optimization.StaticOptimization`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kinestream.core.gait.dynamics import inverse_dynamics
from kinestream.core.gait.id_tool import in_range, smoothed_trajectory
from kinestream.core.model.actuators import read_actuators, root_residuals
from kinestream.core.model.custom_mat import is_custom_model
from kinestream.core.model.external_loads import body_loads
from kinestream.core.model.loading import ModelSettings, load_model, load_paths
from kinestream.core.muscles.recruitment.criteria import QUADRATIC
from kinestream.core.muscles.recruitment.optimization import StaticOptimization

if TYPE_CHECKING:
    import numpy.typing as npt

    from kinestream.core.capture.opensim_files import Table
    from kinestream.core.model.external_loads import ExternalLoads, Interpolation
    from kinestream.core.muscles.recruitment.criteria import Criterion
    from kinestream.core.muscles.recruitment.solution import Recruiter, Solution, SolverStatus

    FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class TrialRecruitment:
    """Recruitment over F frames of M muscles, K actuators and n coordinates.

    Attributes:
        times: (F,) s.
        q, u, tau: (F, n) coordinates, speeds and the joint torques recruited.
        activations, forces: (F, M), forces in N.
        actuator_forces: (F, K) N or N m.
        overflow: (F, n) torque neither muscles nor actuators produced.
        status: per frame, as :class:`~kinestream.core.muscles.recruitment.solution.Solution`.
        seconds: (F,) solve time per frame, moment arms included.

    """

    times: FloatArray
    q: FloatArray
    u: FloatArray
    tau: FloatArray
    activations: FloatArray
    forces: FloatArray
    actuator_forces: FloatArray
    overflow: FloatArray
    status: tuple[SolverStatus, ...]
    seconds: FloatArray


def stack_solutions(
    times: FloatArray, q: FloatArray, u: FloatArray, tau: FloatArray, solutions: list[Solution]
) -> TrialRecruitment:
    """The frames' solutions as one record."""
    return TrialRecruitment(
        times=times,
        q=q,
        u=u,
        tau=tau,
        activations=np.array([s.activations for s in solutions]),
        forces=np.array([s.forces for s in solutions]),
        actuator_forces=np.array([s.actuator_forces for s in solutions]),
        overflow=np.array([s.overflow for s in solutions]),
        status=tuple(s.status for s in solutions),
        seconds=np.array([s.seconds for s in solutions]),
    )


def load_static_optimization(
    settings: ModelSettings,
    *,
    actuators: str = '',
    residuals: bool = True,
    criterion: Criterion = QUADRATIC,
    physiology: bool = True,
) -> StaticOptimization:
    """The static optimisation of a model named as the nodes name it.

    Args:
        settings: the model.
        actuators: an OpenSim force-set .xml of residual and reserve actuators.
        residuals: without ``actuators``, a residual on each coordinate of the
            joint to ground.
        criterion: :class:`~kinestream.core.muscles.recruitment.criteria.PolynomialCriterion` or
            ``MinMax``.
        physiology: rigid-tendon force-length-velocity capacities.

    A CusToM model (.mat) without ``actuators`` recruits for the coordinates its
    muscles cross only, as CusToM does; the others are left free.

    """
    osim = load_model(settings)
    if actuators:
        chosen = read_actuators(Path(actuators))
    else:
        chosen = root_residuals(osim) if residuals else ()
    paths = load_paths(settings, osim=osim)
    # CusToM's own models: the torques of the joints the muscles cross, as CusToM's equalities
    crossed = paths.crossed() if is_custom_model(settings.model) and not actuators else None
    return StaticOptimization(
        paths, chosen, criterion=criterion, physiology=physiology, coordinates=crossed
    )


def run_static_optimization(
    optimization: Recruiter,
    table: Table,
    loads: ExternalLoads | None = None,
    *,
    cutoff: float | None = None,
    step_interval: int = 1,
    start: float = -np.inf,
    end: float = np.inf,
    grf: Table | None = None,
    interpolation: Interpolation = 'spline',
) -> TrialRecruitment:
    """Recruit every ``step_interval``-th frame of ``table`` in [start, end] s, and the last one.

    The external loads' data come from ``grf`` or their own datafile,
    interpolated as ``interpolation`` says (OpenSim's spline by default).
    """
    multibody = optimization.paths.multibody
    trajectory = smoothed_trajectory(multibody, table, cutoff=cutoff)
    inside = np.flatnonzero(in_range(trajectory.times, start, end))
    chosen = inside[::step_interval]
    if len(inside) and chosen[-1] != inside[-1]:  # OpenSim's analysis also records at its end
        chosen = np.append(chosen, inside[-1])
    times = trajectory.times[chosen]
    q, u, udot = trajectory.q[chosen], trajectory.u[chosen], trajectory.udot[chosen]
    applied = (
        body_loads(loads, multibody, q, times, table=grf, interpolation=interpolation)
        if loads is not None
        else []
    )
    tau = inverse_dynamics(multibody, q, u, udot, applied)
    solutions = [optimization.solve(q[k], u[k], tau[k]) for k in range(len(times))]
    return stack_solutions(times, q, u, tau, solutions)
