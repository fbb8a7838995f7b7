"""Thelen2003Muscle's Hill-type curves, and a muscle's capacity with a rigid tendon.

With a rigid tendon the fibre length follows from the musculotendon length L:
the fibre of length l and pennation angle alpha keeps its height
``h = l_opt sin(alpha_opt)``, so ``l cos(alpha) = L - l_slack`` and
``l = sqrt((L - l_slack)^2 + h^2)``; the fibre lengthens at ``V cos(alpha)``
when the path lengthens at V. The force a fully activated fibre puts along the
tendon is then ``F_iso fl(l / l_opt) fv(v) cos(alpha)``: what OpenSim's static
optimisation uses as each muscle's optimal force with ``use_muscle_physiology``
(``Muscle::calcInextensibleTendonActiveFiberForce`` at activation 1). Passive
fibre force is left out, as OpenSim's static optimisation does.

Thelen (2003) curves: ``fl = exp(-(l_n - 1)^2 / KshapeActive)``; the
force-velocity curve is Thelen's equations 6 and 7 (velocity as a function of
force), inverted in closed form (both pieces are ratios of linear functions),
with OpenSim's linear extrapolation beyond ``fv_linear_extrap_threshold`` of
the eccentric asymptote ``Flen`` and zero force below a full-speed shortening.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from kinestream.core.errors import ModelError

if TYPE_CHECKING:
    import xml.etree.ElementTree as ET
    from collections.abc import Sequence

    import numpy.typing as npt

    from kinestream.core.model.osim import XmlReader
    from kinestream.core.muscles.paths import Muscle

    FloatArray = npt.NDArray[np.float64]

THELEN = 'Thelen2003Muscle'


class ThelenCurves(NamedTuple):
    """Curve parameters of a Thelen2003Muscle (OpenSim's names and defaults).

    Attributes:
        kshape_active: width of the Gaussian active force-length curve.
        af: force-velocity shape factor.
        flen: eccentric force asymptote, in units of the isometric force.
        max_contraction_velocity: in optimal fibre lengths per second.
        extrapolation_threshold: fraction of ``flen`` beyond which fv is linear.

    """

    kshape_active: float = 0.45
    af: float = 0.25
    flen: float = 1.4
    max_contraction_velocity: float = 10.0
    extrapolation_threshold: float = 0.95


def read_thelen_curves(element: ET.Element, reader: XmlReader, where: str) -> ThelenCurves:
    """The curve parameters of a ``<Thelen2003Muscle>`` element, OpenSim's defaults where absent."""
    default = ThelenCurves()
    tags = {
        'kshape_active': 'KshapeActive',
        'af': 'Af',
        'flen': 'Flen',
        'max_contraction_velocity': 'max_contraction_velocity',
        'extrapolation_threshold': 'fv_linear_extrap_threshold',
    }
    return ThelenCurves(
        **{
            field: float(reader.text(element, tag, where, str(getattr(default, field))))
            for field, tag in tags.items()
        }
    )


def active_force_length(normalized_length: FloatArray, kshape_active: FloatArray) -> FloatArray:
    """Thelen's active force-length multiplier of fibre lengths in optimal lengths (any shape)."""
    return np.asarray(np.exp(-((normalized_length - 1.0) ** 2) / kshape_active))


def force_velocity(
    normalized_velocity: FloatArray,
    af: FloatArray,
    flen: FloatArray,
    threshold: FloatArray,
    activation: float = 1.0,
) -> FloatArray:
    """Thelen's force-velocity multiplier at fibre velocities in max contraction velocities.

    Positive velocity lengthens the fibre. ``activation`` scales the maximum
    velocity by ``0.25 + 0.75 a`` as in Thelen's equation 6. Arrays broadcast.
    """
    w = np.asarray(normalized_velocity, dtype=np.float64) / (0.25 + 0.75 * activation)
    concentric = np.maximum((1.0 + w) / (1.0 - w / af), 0.0)
    c = (2.0 + 2.0 / af) / (flen - 1.0)
    x_t = threshold * flen
    w_t = (x_t - 1.0) / (c * (flen - x_t))
    slope = (flen - 1.0) / (c * (flen - x_t) ** 2)  # dw/dx at the threshold
    lengthening = np.maximum(w, 0.0)
    eccentric = np.where(
        w < w_t,
        (1.0 + c * lengthening * flen) / (1.0 + c * lengthening),
        x_t + (w - w_t) / slope,
    )
    return np.asarray(np.where(w <= 0.0, concentric, eccentric))


class RigidTendon:
    """Capacities of muscles with rigid tendons, vectorised over frames and muscles.

    Args:
        muscles: the muscles, each with Thelen curves.

    Raises:
        ModelError: a muscle without force-length-velocity curves, naming it.

    """

    def __init__(self, muscles: Sequence[Muscle]) -> None:
        missing = [m.name for m in muscles if m.curves is None]
        if missing:
            msg = (
                f'muscles {", ".join(missing)}: no force-length-velocity curves '
                '(only Thelen2003Muscle is modelled); use the plain maximal isometric forces'
            )
            raise ModelError(msg)
        curves = np.array([m.curves for m in muscles], dtype=np.float64).reshape(-1, 5)
        self.kshape, self.af, self.flen, vmax, self.threshold = curves.T
        self.max_force = np.array([m.max_isometric_force for m in muscles])
        self.optimal_length = np.array([m.optimal_fiber_length for m in muscles])
        self.slack_length = np.array([m.tendon_slack_length for m in muscles])
        self.height = self.optimal_length * np.sin([m.pennation_angle for m in muscles])
        self.max_velocity = vmax * self.optimal_length

    def capacity(self, lengths: FloatArray, speeds: FloatArray) -> FloatArray:
        """Force along the tendon at full activation, N, (..., M) from lengths (m) and speeds (m/s).

        A path shorter than its tendon (the fibre cannot stay taut) has no capacity.
        """
        along = np.maximum(np.asarray(lengths) - self.slack_length, 0.0)
        fiber = np.hypot(along, self.height)
        cosine = np.divide(along, fiber, out=np.zeros_like(fiber), where=fiber > 0)
        velocity = np.asarray(speeds) * cosine / self.max_velocity
        fl = active_force_length(fiber / self.optimal_length, self.kshape)
        fv = force_velocity(velocity, self.af, self.flen, self.threshold)
        return np.asarray(self.max_force * fl * fv * cosine)
