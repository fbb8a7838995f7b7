"""The WINX ride's geometry, masses and motion-profile parameters, in SI units.

The source (``winx_ride.json``, from the 2020 Trento student project) works in
cm; everything here is in m, kg, s and rad. Frames and lengths follow its
recursive chain (see :mod:`kinestream.core.ride.mechanism`):

- L1, L2: heights of the actuator-cylinder pivot and of the main-arm pivot on
  the column;
- L3: cylinder length up to where the stroke s starts; L4: rod length past
  the stroke, up to the rod end that joins the arm;
- L5: main arm from its pivot to the rod's attachment point; L6: the arm's
  extension past it, bent by phi1 in the arm's plane, up to the rotor hub;
- L7, L8, phi2: the rotor arm up to the seat swing axis;
- L9, L10: the seat point below the swing axis and forward of it.

Each body is a point mass at its centre of mass, as in the source's dynamics
(whose mass matrix has exactly the point masses' moments); the column, whose
centre of mass is on its axis, also has the source's rotational inertia IZ1
about its axis. Both are configurable.

**Gravity.** One constant, :data:`STANDARD_GRAVITY` (9.80665 m/s^2), is both
the ride's gravitational acceleration (0, 0, -9.80665) m/s^2 (ground frame, z
up) and the g in which the passenger's specific force is given, so that a seat
at rest reads exactly 1 g. The source rounds it: its dynamics use 9.81 m/s^2
(``gravity_dynamics`` in ``winx_ride.json``, kept in :attr:`Winx.source` and
not used), its fitness 9.8 m/s^2 (kept in its own criterion,
:data:`kinestream.core.ride.fitness.SOURCE_G`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING

import numpy as np

from kinestream.core.errors import RideError

if TYPE_CHECKING:
    from pathlib import Path

    import numpy.typing as npt

    FloatArray = npt.NDArray[np.float64]

CM = 0.01
STANDARD_GRAVITY = 9.80665  # m/s^2: the ride's gravity and one g of the passenger's signal
BODIES = ('column', 'cylinder', 'rod', 'arm', 'rotor', 'seat')
PROFILE_PARAMETERS = ('alpha_s', 'omega_s', 'omega_1', 'omega_5', 'omega_6')


def _check_finite(record: Geometry | Profile, what: str) -> None:
    """Raise RideError naming the first field of ``record`` that is not a finite number."""
    for item in fields(record):
        value = getattr(record, item.name)
        if not math.isfinite(value):
            msg = f'{what}: {item.name} = {value} is not finite'
            raise RideError(msg)


def ground_gravity() -> FloatArray:
    """(3,) standard gravity in the ground frame (z up), (0, 0, -9.80665) m/s^2."""
    return np.array([0.0, 0.0, -STANDARD_GRAVITY])


@dataclass(frozen=True, slots=True)
class Geometry:
    """Lengths (m) and fixed angles (rad) of the WINX mechanism."""

    L1: float
    L2: float
    L3: float
    L4: float
    L5: float
    L6: float
    L7: float
    L8: float
    L9: float
    L10: float
    phi1: float
    phi2: float

    def __post_init__(self) -> None:
        _check_finite(self, 'WINX geometry')
        for item in fields(self):
            value = getattr(self, item.name)
            if item.name.startswith('L') and value <= 0:
                msg = f'WINX geometry: {item.name} = {value} m must be positive'
                raise RideError(msg)
        if self.L2 <= self.L1:
            msg = 'WINX geometry: the arm pivot (L2) must be above the cylinder pivot (L1)'
            raise RideError(msg)

    @property
    def pivots(self) -> float:
        """Distance between the cylinder and arm pivots on the column, L2 - L1, m."""
        return self.L2 - self.L1

    @property
    def closed_rod(self) -> float:
        """Rod end distance from the cylinder pivot at zero stroke, L3 + L4, m."""
        return self.L3 + self.L4

    @property
    def singular_stroke(self) -> float:
        """Stroke s at which cylinder and arm align vertically and the loop is singular, m."""
        return self.L5 + self.pivots - self.closed_rod


@dataclass(frozen=True, slots=True)
class Inertia:
    """Each body's point mass (kg), centre of mass in its own frame (m) and rotational inertia.

    Attributes:
        masses: (6,) kg, in :data:`BODIES` order.
        centres: (6, 3) centre of mass of each body in its joint frame, m.
        inertias: (6, 3, 3) rotational inertia about each centre of mass, kg m^2.
        gravity: (3,) gravitational acceleration in the ground frame (z up), m/s^2
            (standard gravity, :data:`STANDARD_GRAVITY`, by default).

    """

    masses: FloatArray
    centres: FloatArray
    inertias: FloatArray
    gravity: FloatArray = field(default_factory=ground_gravity)


@dataclass(frozen=True, slots=True)
class Profile:
    """The source's motion profiles, their parameters in SI.

    s = alpha_s (1 - cos omega_s t) (m), theta1 = omega_1 t, theta5 = omega_5 t,
    theta6 = alpha_6 sin(omega_6 t) (rad); omegas in rad/s.
    """

    alpha_s: float
    omega_s: float
    omega_1: float
    omega_5: float
    omega_6: float
    alpha_6: float = math.pi / 4

    def __post_init__(self) -> None:
        _check_finite(self, 'ride profile')
        if self.alpha_s < 0:
            msg = f'ride profile: alpha_s = {self.alpha_s} m must not be negative'
            raise RideError(msg)
        # the motion is differentiated to its jerk, amplitude omega^3: a number, or refused
        for amplitude, omega in (('alpha_s', 'omega_s'), ('alpha_6', 'omega_6')):
            size, rate = getattr(self, amplitude), getattr(self, omega)
            try:
                jerk = abs(size) * abs(rate) ** 3
            except OverflowError:
                jerk = math.inf
            if not math.isfinite(jerk):
                msg = (
                    f'ride profile: {amplitude} = {size}, {omega} = {rate} rad/s: the jerk of '
                    f'the motion, {amplitude} {omega}^3, overflows'
                )
                raise RideError(msg)

    @classmethod
    def of(cls, vector: FloatArray, *, alpha_6: float = math.pi / 4) -> Profile:
        """From (alpha_s, omega_s, omega_1, omega_5, omega_6), SI, the optimiser's order."""
        alpha_s, omega_s, omega_1, omega_5, omega_6 = (float(v) for v in vector)
        return cls(alpha_s, omega_s, omega_1, omega_5, omega_6, alpha_6)

    @property
    def vector(self) -> FloatArray:
        """(5,) (alpha_s, omega_s, omega_1, omega_5, omega_6), SI."""
        return np.array([getattr(self, name) for name in PROFILE_PARAMETERS])


@dataclass(frozen=True, slots=True)
class Winx:
    """Everything the source gives about the ride, in SI.

    Attributes:
        geometry: lengths and fixed angles.
        inertia: masses, centres of mass, inertias and gravity.
        optimum: the source's optimised profile.
        bounds: (5, 2) the source's search box of (alpha_s, omega_s, omega_1,
            omega_5, omega_6), SI.
        source: the raw JSON document, for what the SI view leaves out (fitness settings).

    """

    geometry: Geometry
    inertia: Inertia
    optimum: Profile
    bounds: FloatArray
    source: dict[str, object]


def load_winx(path: Path) -> Winx:
    """The ride described by ``winx_ride.json`` (lengths in cm there), in SI.

    Gravity is standard gravity (module docstring), not the file's rounded 9.81 m/s^2.

    Raises:
        RideError: the file cannot be read, or a field is missing or malformed
            (the message names the file and field).

    """
    try:
        document = json.loads(path.read_text(encoding='utf-8'))
    except (OSError, ValueError) as err:
        msg = f'{path}: cannot read the ride description: {err}'
        raise RideError(msg) from err
    field_name = 'geometry_model'
    try:
        model = document[field_name]
        geometry = Geometry(
            **{f'L{k}': float(model[f'L{k}']) * CM for k in range(1, 11)},
            phi1=float(model['phi1']),
            phi2=float(model['phi2']),
        )
        field_name = 'masses_kg'
        masses = document[field_name]
        mass = np.array(
            [
                masses[key]
                for key in (
                    'm1_central_column',
                    'm2_actuator_cylinder',
                    'm3_actuator_rod',
                    'm4_main_arm',
                    'm5_seat_rotor_arm',
                    'm6_seat',
                )
            ],
            dtype=np.float64,
        )
        field_name = 'optimized_parameters.full_precision_from_log'
        optimum = document['optimized_parameters']
        best = optimum['full_precision_from_log']
        profile = Profile(
            alpha_s=float(best['alpha_s']) * CM,
            omega_s=float(best['omega_s']),
            omega_1=float(best['omega_1']),
            omega_5=float(best['omega_5']),
            omega_6=float(best['omega_6']),
            alpha_6=float(optimum['alpha_6']),
        )
        field_name = 'search_bounds'
        box = document[field_name]
        bounds = np.array([box['lower'], box['upper']], dtype=np.float64).T
    except (KeyError, TypeError, ValueError) as err:
        msg = f'{path}: field {field_name}: missing or malformed ({err})'
        raise RideError(msg) from err
    except RideError as err:
        msg = f'{path}: {err}'
        raise RideError(msg) from err
    if bounds.shape != (len(PROFILE_PARAMETERS), 2):
        msg = f'{path}: search_bounds has the wrong size'
        raise RideError(msg)
    bounds[0] *= CM  # alpha_s
    return Winx(
        geometry=geometry,
        inertia=source_inertia(geometry, mass, gravity=ground_gravity()),
        optimum=profile,
        bounds=bounds,
        source=document,
    )


def source_inertia(geometry: Geometry, masses: FloatArray, *, gravity: FloatArray) -> Inertia:
    """The source's point masses at its centres of mass, with IZ1 = (L2/2)^2 m1 on the column.

    Centres, each in its body's joint frame: column (0, 0, L2/2); cylinder
    (L3/2, 0, 0); rod L4/2 past the stroke point; arm (2 L5, 0, 0), that is L5
    past the rod attachment along the arm; rotor (L7, 0, 0); seat (0, 0, -L9/2).
    """
    g = geometry
    centres = np.array(
        [
            [0.0, 0.0, g.L2 / 2],
            [g.L3 / 2, 0.0, 0.0],
            [g.L4 / 2, 0.0, 0.0],
            [2 * g.L5, 0.0, 0.0],
            [g.L7, 0.0, 0.0],
            [0.0, 0.0, -g.L9 / 2],
        ]
    )
    inertias = np.zeros((len(BODIES), 3, 3))
    inertias[0, 2, 2] = (g.L2 / 2) ** 2 * masses[0]
    return Inertia(
        masses=np.asarray(masses, dtype=np.float64),
        centres=centres,
        inertias=inertias,
        gravity=np.asarray(gravity, dtype=np.float64),
    )
