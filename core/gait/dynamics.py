"""Inverse dynamics: generalized forces from motion and external loads, Pinocchio's RNEA.

Frames: loads are given in the ground (world) frame, as a force applied at a
point plus a free torque. Generalized forces come out for the model's own
coordinates (N m for rotations, N for translations), pelvis residuals included.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from kinestream.core.errors import ModelError

if TYPE_CHECKING:
    import numpy.typing as npt

    from kinestream.core.model.multibody import Multibody

    FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class BodyLoad:
    """A load on a body over F frames, ground frame.

    Attributes:
        body: the body it acts on.
        force: (F, 3) force, N, applied at ``point``.
        point: (F, 3) point of application, m.
        torque: (F, 3) free torque, N m.

    """

    body: str
    force: FloatArray
    point: FloatArray
    torque: FloatArray


def inverse_dynamics(
    multibody: Multibody,
    q: FloatArray,
    u: FloatArray,
    udot: FloatArray,
    loads: tuple[BodyLoad, ...] | list[BodyLoad] = (),
    *,
    data: pin.Data | None = None,
) -> FloatArray:
    """Generalized forces (F, n) that produce udot under gravity and ``loads``.

    Args:
        multibody: the model.
        q: (F, n) coordinates, rad or m, in the model's order.
        u: (F, n) speeds, rad/s or m/s.
        udot: (F, n) accelerations, rad/s^2 or m/s^2.
        loads: external loads on bodies, ground frame.
        data: a Pinocchio data of the model to work in; made when None, which
            costs milliseconds on a 50-joint model: a caller solving frame by
            frame keeps one.

    Raises:
        ModelError: a load names a body the model does not have.

    """
    model = multibody.model
    data = model.createData() if data is None else data
    q_pin, v_pin, a_pin, slopes = multibody.expand_with_slopes(q, u, udot)
    for load in loads:
        if load.body not in multibody.body_frames:
            known = ', '.join(multibody.body_frames)
            msg = f'load on body {load.body!r}: the model has no such body ({known})'
            raise ModelError(msg)
    frames = [model.frames[multibody.body_frames[load.body]] for load in loads]
    ground_axes = np.eye(3)
    tau_pin = np.empty_like(q_pin)
    fext = pin.StdVec_Force()
    fext.extend([pin.Force.Zero()] * model.njoints)  # copied in: one zero force per joint
    joints = sorted({frame.parentJoint for frame in frames})
    for i in range(q_pin.shape[0]):
        if not loads:
            tau_pin[i] = pin.rnea(model, data, q_pin[i], v_pin[i], a_pin[i])
            continue
        pin.forwardKinematics(model, data, q_pin[i])
        for joint in joints:
            fext[joint] = pin.Force.Zero()
        for frame, load in zip(frames, loads, strict=True):
            # the load's force and torque about its point, ground axes, moved to the joint's
            # frame: oMi maps joint to ground, so oMi^-1 times the point's placement in ground
            oMi = data.oMi[frame.parentJoint]
            at_point = oMi.actInv(pin.SE3(ground_axes, load.point[i]))
            fext[frame.parentJoint] += at_point.act(pin.Force(load.force[i], load.torque[i]))
        tau_pin[i] = pin.rnea(model, data, q_pin[i], v_pin[i], a_pin[i], fext)
    return multibody.generalized(q, tau_pin, slopes=slopes)
