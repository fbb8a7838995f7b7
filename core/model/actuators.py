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
from kinestream.core.model import wrench_kernels
from kinestream.core.model.multibody import JointFrames, moving_coordinates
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
        model = multibody.model
        self._coordinate = np.array(
            [
                (k, multibody.coordinates.index(a.coordinate))
                for k, a in enumerate(actuators)
                if a.kind == 'CoordinateActuator'
            ],
            dtype=np.intp,
        ).reshape(-1, 2)
        spatial = [a for a in actuators if a.kind != 'CoordinateActuator']
        self._spatial = np.array(
            [k for k, a in enumerate(actuators) if a.kind != 'CoordinateActuator'], dtype=np.intp
        )
        frames = [model.frames[multibody.body_frames.get(a.body, 0)] for a in spatial]
        others = [model.frames[multibody.body_frames.get(a.other_body, 0)] for a in spatial]
        joints = sorted({f.parentJoint for f in frames + others})
        self._joints = JointFrames(model, joints)
        self._joint_of = np.array([joints.index(f.parentJoint) for f in frames], dtype=np.intp)
        self._other_of = np.array([joints.index(f.parentJoint) for f in others], dtype=np.intp)
        # each body frame in its joint frame
        self._body_rotation = np.array([f.placement.rotation for f in frames]).reshape(-1, 3, 3)
        self._body_origin = np.array([f.placement.translation for f in frames]).reshape(-1, 3)
        self._is_point = np.array([a.kind == 'PointActuator' for a in spatial], dtype=bool)
        self._direction = np.array(
            [np.zeros(3) if a.direction is None else a.direction for a in spatial],
            dtype=np.float64,
        ).reshape(-1, 3)
        self._direction_global = np.array([a.is_global for a in spatial], dtype=bool)
        self._point = np.array(
            [np.zeros(3) if a.point is None else a.point for a in spatial], dtype=np.float64
        ).reshape(-1, 3)
        self._point_global = np.array([a.point_is_global for a in spatial], dtype=bool)
        if self._spatial.size:  # the compiled kernel loaded now, not at a stream's first frame
            self.matrix(np.zeros(multibody.nq))

    def matrix(
        self,
        q: FloatArray,
        *,
        data: pin.Data | None = None,
        slopes: FloatArray | None = None,
    ) -> FloatArray:
        """(n, K) generalized force of each actuator at control 1 (optimal force included).

        Args:
            q: (n,) coordinates.
            data: Pinocchio data whose joint placements and Jacobians
                (``computeJointJacobians``) are already at q, with ``slopes``
                (nv,), dq_pin/dq of each dof at q, to spare computing them
                again; the map's own otherwise.
            slopes: see ``data``.

        """
        multibody = self.multibody
        result = np.zeros((multibody.nq, len(self.actuators)))
        result[self._coordinate[:, 1], self._coordinate[:, 0]] = 1.0
        if not self._spatial.size:
            return result * self.optimal_force
        if data is None or slopes is None:
            q_pin, terms, _ = multibody.terms(np.asarray(q, dtype=np.float64)[None, :])
            slopes, data = terms[0], self._data
            pin.computeJointJacobians(multibody.model, data, q_pin[0])
        rotations, origins = self._joints.placements(data)
        result[:, self._spatial] = wrench_kernels.actuator_columns(
            (
                np.ascontiguousarray(rotations),
                np.ascontiguousarray(origins),
                self._joints.masks,
                self._joint_of,
                self._other_of,
                self._body_rotation,
                self._body_origin,
            ),
            (
                self._direction,
                self._direction_global,
                self._point,
                self._point_global,
                self._is_point,
            ),
            (np.ascontiguousarray(data.J), multibody.drivers, np.ascontiguousarray(slopes)),
            multibody.nq,
        ).T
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
