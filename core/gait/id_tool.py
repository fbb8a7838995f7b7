"""Inverse dynamics of a whole trial from a coordinates file, as OpenSim's InverseDynamicsTool.

Coordinates (.mot/.sto, degrees converted for rotational coordinates) are
padded, low-passed (6 Hz by default) and differentiated
(:func:`kinestream.core.gait.filtering.smooth_and_differentiate`); external loads
come from an ExternalLoads file; generalized forces are computed at every
(padded) sample time in the requested range.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from kinestream.core.errors import ModelError
from kinestream.core.gait.dynamics import BodyLoad, inverse_dynamics
from kinestream.core.gait.filtering import DEFAULT_CUTOFF, smooth_and_differentiate
from kinestream.core.model.external_loads import ExternalLoads, body_loads

if TYPE_CHECKING:
    import numpy.typing as npt

    from kinestream.core.capture.opensim_files import Table
    from kinestream.core.model.external_loads import Interpolation
    from kinestream.core.model.multibody import Multibody

    FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Trajectory:
    """Coordinates of a model over time: times (F,) s, q, u, udot (F, n) in model order."""

    times: FloatArray
    q: FloatArray
    u: FloatArray
    udot: FloatArray


def coordinates_from_table(multibody: Multibody, table: Table) -> FloatArray:
    """(N, n) coordinates of the model from a table, in rad and m.

    Raises:
        ModelError: a model coordinate is missing from the table.

    """
    missing = [c for c in multibody.coordinates if c not in table.columns]
    if missing:
        msg = f'{table.source}: no column for the model coordinates {missing}'
        raise ModelError(msg)
    q = np.stack([table.column(c) for c in multibody.coordinates], axis=1)
    if table.in_degrees:
        q[:, multibody.rotational] = np.deg2rad(q[:, multibody.rotational])
    return q


def smoothed_trajectory(
    multibody: Multibody, table: Table, *, cutoff: float | None = DEFAULT_CUTOFF
) -> Trajectory:
    """Coordinates of ``table`` padded, filtered and differentiated (see the module docstring)."""
    times, q, u, udot = smooth_and_differentiate(
        table.times, coordinates_from_table(multibody, table), cutoff=cutoff
    )
    return Trajectory(times=times, q=q, u=u, udot=udot)


def in_range(times: FloatArray, start: float, end: float) -> npt.NDArray[np.bool_]:
    """(F,) which times lie in [start, end] s (to within a nanosecond)."""
    return np.asarray((times >= start - 1e-9) & (times <= end + 1e-9))


def run_inverse_dynamics(
    multibody: Multibody,
    table: Table,
    loads: ExternalLoads | list[BodyLoad] | None = None,
    *,
    cutoff: float | None = DEFAULT_CUTOFF,
    start: float = -np.inf,
    end: float = np.inf,
    grf: Table | None = None,
    interpolation: Interpolation = 'spline',
) -> tuple[FloatArray, FloatArray]:
    """Times (F,) and generalized forces (F, n) of a trial, between ``start`` and ``end`` s.

    ``loads``: an ExternalLoads file, whose data come from ``grf`` or its own
    datafile, interpolated as ``interpolation`` says (OpenSim's spline by
    default; ``linear`` as a stream does), or loads already at the frames.
    """
    trajectory = smoothed_trajectory(multibody, table, cutoff=cutoff)
    keep = in_range(trajectory.times, start, end)
    times = trajectory.times[keep]
    if isinstance(loads, ExternalLoads):
        applied = body_loads(
            loads,
            multibody,
            trajectory.q[keep],
            times,
            table=grf,
            interpolation=interpolation,
        )
    else:
        applied = [
            BodyLoad(b.body, b.force[keep], b.point[keep], b.torque[keep]) for b in (loads or [])
        ]
    tau = inverse_dynamics(
        multibody, trajectory.q[keep], trajectory.u[keep], trajectory.udot[keep], applied
    )
    return times, tau
