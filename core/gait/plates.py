"""Force-plate wrenches as loads on the bodies they are assigned to.

A plate's force and moment are given about a reference point of the lab frame:
the lab origin for ground-reaction tables (type 0) and the plate centre (mean
of its corners) for C3D plates. A plate-to-body assignment says which body
each plate pushes; force samples are interpolated linearly to the times of
the kinematic frames (time axis 0).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from kinestream.core.errors import ModelError
from kinestream.core.model.external_loads import ExternalForce, LoadSamples, applied_loads
from kinestream.core.model.osim import GROUND

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

    import numpy.typing as npt

    from kinestream.core.capture.records import ForcePlates
    from kinestream.core.gait.dynamics import BodyLoad

    FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class PlateSamples:
    """One plate over S samples: times (S,) s, force (S, 3) N, moment (S, 3) N m about ``point``.

    ``cop``: (S, 3) centre of pressure, m, NaN where the plate is unloaded (optional);
    ``free_moment``: (S, 3) free moment about it, N m (optional).
    """

    name: str
    times: FloatArray
    force: FloatArray
    moment: FloatArray
    point: FloatArray
    cop: FloatArray | None = None
    free_moment: FloatArray | None = None


def reference_point(plate_type: int, corners: FloatArray) -> FloatArray:
    """Point (3,) the moments of a plate are about, m: lab origin (type 0) or plate centre."""
    if plate_type == 0 or corners.size == 0:
        return np.zeros(3)
    return np.asarray(np.asarray(corners, dtype=np.float64).reshape(4, 3).mean(axis=0))


def parse_assignment(entries: Sequence[str]) -> dict[str, str]:
    """``['1=calcn_l', '2=calcn_r']`` as {plate name: body}.

    Raises:
        ModelError: an entry is not ``plate=body``.

    """
    assignment = {}
    for entry in entries:
        plate, sep, body = entry.partition('=')
        if not sep or not plate.strip() or not body.strip():
            msg = f'plate assignment {entry!r}: expected plate=body, e.g. 1=calcn_l'
            raise ModelError(msg)
        assignment[plate.strip()] = body.strip()
    return assignment


def assign_by_proximity(
    plates: Sequence[PlateSamples], time: float, bodies: Mapping[str, FloatArray]
) -> dict[str, str]:
    """Each loaded plate at ``time`` s to the body nearest its centre of pressure.

    ``bodies``: name to (3,) ground-frame position, m. Unloaded plates are left out.
    """
    names = list(bodies)
    positions = np.stack([bodies[n] for n in names])
    assignment = {}
    for plate in plates:
        if plate.cop is None or plate.times.size == 0:
            continue
        sample = int(np.argmin(np.abs(plate.times - time)))
        cop = plate.cop[sample]
        if np.isfinite(cop).all():
            assignment[plate.name] = names[int(np.argmin(np.linalg.norm(positions - cop, axis=1)))]
    return assignment


def plate_force(plate: PlateSamples, body: str) -> LoadSamples:
    """A plate's samples as a force on ``body``: its force at its reference point, its moment."""
    external = ExternalForce(
        name=plate.name,
        body=body,
        force_frame=GROUND,
        point_frame=GROUND,
        force='force',
        point='point',
        torque='moment',
    )
    return LoadSamples(
        external=external,
        times=plate.times,
        force=plate.force,
        point=np.broadcast_to(plate.point, plate.force.shape),
        torque=plate.moment,
    )


def external_force(plate: PlateSamples, external: ExternalForce) -> LoadSamples:
    """The samples of a plate streamed for an ExternalForce (its force, point and torque).

    See :func:`~kinestream.core.model.external_loads.external_force_plates`: the
    centre of pressure carries the point, the free moment the torque.
    """
    torque = plate.free_moment if plate.free_moment is not None else np.zeros_like(plate.force)
    return LoadSamples(
        external=external,
        times=plate.times,
        force=plate.force,
        point=plate.cop if external.point else None,
        torque=torque,
    )


def plate_forces(
    plates: Sequence[PlateSamples],
    time: float,
    *,
    assignment: Mapping[str, str],
    external: Mapping[str, ExternalForce],
    feet: Mapping[str, FloatArray] | None = None,
) -> tuple[list[LoadSamples], list[str]]:
    """The forces of the plates at ``time`` s, and the expected plates without samples around it.

    Args:
        plates: each plate's samples around ``time``.
        time: the kinematic frame's time, s.
        assignment: plate name to body (ignored with ``feet``).
        external: the ExternalForces of an ExternalLoads file, by name: those plates
            are applied as OpenSim applies them (:func:`external_force`).
        feet: automatic assignment: each loaded plate to the nearest of these
            bodies' (3,) ground-frame origins, m (:func:`assign_by_proximity`).

    Returns:
        The plates' forces, and the names of the expected plates (the ExternalForces,
        else the assigned plates; with automatic assignment, none) whose samples do
        not reach both sides of ``time``: ``['every plate']`` when none does.

    """
    bodies = assign_by_proximity(plates, time, feet) if feet is not None else assignment
    forces = [
        external_force(p, external[p.name])
        if p.name in external
        else plate_force(p, bodies[p.name])
        for p in plates
        if p.name in bodies
    ]
    # plates whose samples reach both sides of the time (the others contribute no load at it)
    present = {p.name for p in plates if p.times[0] <= time <= p.times[-1]}
    expected = external or ({} if feet is not None else assignment)
    absent = [name for name in expected if name not in present]
    return forces, absent if present else ['every plate']


def plate_loads(
    plates: Sequence[PlateSamples], assignment: Mapping[str, str], times: FloatArray
) -> list[BodyLoad]:
    """Loads at ``times`` (F,) of the assigned plates, interpolated linearly; zero outside.

    Plates without a body in ``assignment`` are left out (the caller reports them).
    """
    forces = [plate_force(p, assignment[p.name]) for p in plates if p.name in assignment]
    return applied_loads(forces, times, interpolation='linear')[0]


def capture_plates(plates: ForcePlates) -> list[PlateSamples]:
    """The plates of a capture as whole-trial samples, each about its reference point."""
    return [
        PlateSamples(
            name=plate.name,
            times=plates.sampling.times,
            force=plate.force,
            moment=plate.moment,
            point=reference_point(plate.type, plate.corners),
            cop=np.where(plate.cop_valid[:, None], plate.center_of_pressure, np.nan),
            free_moment=plate.free_moment,
        )
        for plate in plates.plates
    ]
