"""Residual and reserve actuators of an OpenSim force set, and their generalized forces.

An actuator's force is its control times ``optimal_force``; static
optimisation bounds the control by ``min_control`` and ``max_control``.
Three kinds, as in OpenSim:

* CoordinateActuator: a generalized force on one coordinate (N m or N).
* PointActuator: a force along ``direction`` (ground axes when
  ``force_is_global``, else the body's) at ``point`` (ground frame when
  ``point_is_global``, else the body's) of ``body``.
* TorqueActuator: a torque about ``axis`` (ground axes when
  ``torque_is_global``, else bodyA's) on bodyA, and its opposite on bodyB.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Literal

import numpy as np
import pinocchio as pin

from kinestream.core.errors import ModelError
from kinestream.core.model.multibody import moving_coordinates, point_jacobians
from kinestream.core.model.osim import GROUND, XmlReader, parse_xml

if TYPE_CHECKING:
    import xml.etree.ElementTree as ET
    from collections.abc import Sequence
    from pathlib import Path

    import numpy.typing as npt

    from kinestream.core.model.multibody import Multibody
    from kinestream.core.model.osim import OsimModel

    FloatArray = npt.NDArray[np.float64]

Kind = Literal['CoordinateActuator', 'PointActuator', 'TorqueActuator']
KINDS: tuple[Kind, ...] = ('CoordinateActuator', 'PointActuator', 'TorqueActuator')


@dataclass(frozen=True, slots=True)
class Actuator:
    """One actuator (see the module docstring for the meaning of each field by kind)."""

    name: str
    kind: Kind
    optimal_force: float
    min_control: float
    max_control: float
    coordinate: str = ''
    body: str = ''
    other_body: str = GROUND
    point: FloatArray | None = None
    point_is_global: bool = False
    direction: FloatArray | None = None
    is_global: bool = True


def _flag(reader: XmlReader, element: ET.Element, tag: str, where: str, default: str) -> bool:
    return reader.text(element, tag, where, default).lower() == 'true'


def _actuator(reader: XmlReader, element: ET.Element, kind: Kind, where: str) -> Actuator:
    def number(tag: str, default: str) -> float:
        return float(reader.text(element, tag, where, default))

    base = Actuator(
        name=element.get('name', ''),
        kind=kind,
        optimal_force=number('optimal_force', '1'),
        min_control=number('min_control', '-inf'),
        max_control=number('max_control', 'inf'),
    )
    if kind == 'CoordinateActuator':
        return replace(base, coordinate=reader.text(element, 'coordinate', where))
    if kind == 'PointActuator':
        return replace(
            base,
            body=reader.text(element, 'body', where),
            point=reader.numbers(element, 'point', where, 3),
            point_is_global=_flag(reader, element, 'point_is_global', where, 'false'),
            direction=reader.numbers(element, 'direction', where, 3),
            is_global=_flag(reader, element, 'force_is_global', where, 'false'),
        )
    return replace(
        base,
        body=reader.text(element, 'bodyA', where),
        other_body=reader.text(element, 'bodyB', where, GROUND) or GROUND,
        direction=reader.numbers(element, 'axis', where, 3),
        is_global=_flag(reader, element, 'torque_is_global', where, 'true'),
    )


def read_actuators(path: Path) -> tuple[Actuator, ...]:
    """The Coordinate, Point and Torque actuators of an OpenSim model or force-set file.

    Raises:
        ModelError: a malformed actuator, naming it; another actuator type.

    """
    reader = XmlReader(path)
    root = parse_xml(path)
    actuators = []
    for objects in root.iter('objects'):
        for element in objects:
            if not element.tag.endswith('Actuator'):
                continue
            where = f'{element.tag} "{element.get("name", "")}"'
            if element.tag not in KINDS:
                reader.fail(where, 'unsupported actuator type')
            if _flag(reader, element, 'appliesForce', where, 'true'):
                actuators.append(_actuator(reader, element, element.tag, where))
    return tuple(actuators)


class ActuatorMap:
    """Generalized forces of actuators at unit control: (n, K) matrices frame by frame.

    Args:
        multibody: the model.
        actuators: its actuators.

    Raises:
        ModelError: an actuator on a coordinate or body the model lacks.

    """

    def __init__(self, multibody: Multibody, actuators: Sequence[Actuator]) -> None:
        self.multibody = multibody
        self.actuators = tuple(actuators)
        self.names = tuple(a.name for a in actuators)
        self.optimal_force = np.array([a.optimal_force for a in actuators], dtype=np.float64)
        self.bounds = np.array(
            [(a.min_control, a.max_control) for a in actuators], dtype=np.float64
        ).reshape(-1, 2)
        for actuator in actuators:
            known = (
                actuator.coordinate in multibody.coordinates
                if actuator.kind == 'CoordinateActuator'
                else {actuator.body, actuator.other_body} <= set(multibody.body_frames)
            )
            if not known:
                msg = f'actuator {actuator.name}: the model has no such coordinate or body'
                raise ModelError(msg)
        self._data = multibody.model.createData()

    def matrix(self, q: FloatArray) -> FloatArray:
        """(n, K) generalized force of each actuator at control 1 (optimal force included)."""
        multibody, data = self.multibody, self._data
        model = multibody.model
        result = np.zeros((multibody.nq, len(self.actuators)))
        if not self.actuators:
            return result
        q_pin, slopes, _ = multibody.terms(np.asarray(q, dtype=np.float64)[None, :])
        coupling = slopes[0][:, None] * multibody.incidence
        pin.computeJointJacobians(model, data, q_pin[0])
        pin.updateFramePlacements(model, data)
        for k, actuator in enumerate(self.actuators):
            if actuator.kind == 'CoordinateActuator':
                result[multibody.coordinates.index(actuator.coordinate), k] = 1.0
                continue
            frame_id = multibody.body_frames[actuator.body]
            oMf = data.oMf[frame_id]  # the body frame in ground
            direction = np.asarray(actuator.direction)
            if not actuator.is_global:
                direction = oMf.rotation @ direction
            if actuator.kind == 'PointActuator':
                point = np.asarray(actuator.point)
                if not actuator.point_is_global:
                    point = oMf.act(point)
                joint = model.frames[frame_id].parentJoint
                jacobian = point_jacobians(
                    model, data, [joint], np.zeros(1, dtype=np.intp), point[None, :]
                )[0]
            else:
                jacobian = self._angular(frame_id) - self._angular(
                    multibody.body_frames[actuator.other_body]
                )
            result[:, k] = direction @ jacobian @ coupling
        return result * self.optimal_force

    def structure(self) -> npt.NDArray[np.bool_]:
        """(n, K) true where an actuator can act: its coordinate, or the dofs between its bodies."""
        multibody = self.multibody
        result = np.zeros((multibody.nq, len(self.actuators)), dtype=bool)
        for k, actuator in enumerate(self.actuators):
            if actuator.kind == 'CoordinateActuator':
                result[multibody.coordinates.index(actuator.coordinate), k] = True
            else:
                bodies = [actuator.body, actuator.other_body]
                result[moving_coordinates(multibody, bodies), k] = True
        return result

    def _angular(self, frame_id: int) -> FloatArray:
        """(3, nv) angular velocity Jacobian of a body, ground axes (zero for ground)."""
        model = self.multibody.model
        joint = model.frames[frame_id].parentJoint
        if joint == 0:
            return np.zeros((3, model.nv))
        jacobian = pin.getJointJacobian(model, self._data, joint, pin.ReferenceFrame.WORLD)
        return np.asarray(jacobian[3:])


def root_residuals(osim: OsimModel) -> tuple[Actuator, ...]:
    """A residual CoordinateActuator on each coordinate of the joints to ground.

    No muscle spans ground and the model, so without residual actuators the
    torques on these coordinates could only overflow. Optimal force 1 and
    unbounded controls: each residual equals its coordinate's torque.
    """
    return tuple(
        Actuator(
            name=f'residual_{c.name}',
            kind='CoordinateActuator',
            optimal_force=1.0,
            min_control=-np.inf,
            max_control=np.inf,
            coordinate=c.name,
        )
        for joint in osim.joints
        if joint.parent.body == GROUND
        for c in joint.coordinates
    )
