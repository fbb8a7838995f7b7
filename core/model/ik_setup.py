"""OpenSim inverse-kinematics setup files (InverseKinematicsTool XML), as OpenSim applies them.

The setup's IKTaskSet lists marker tasks (IKMarkerTask: name, ``apply``,
``weight``) and coordinate tasks (IKCoordinateTask: also ``value_type`` and
``value``). OpenSim's InverseKinematicsTool (``populateReferences``) and
MarkersReference give them these meanings, which :meth:`IKSetup.marker_weights`,
:attr:`IKSetup.default_marker_weight` and :meth:`IKSetup.coordinate_targets` keep:

* a task with ``apply`` false is skipped;
* when some marker task applies, only the markers of applied tasks are
  tracked, each with its weight: the model's other markers are not used
  (weight 0); with none, every marker is tracked with weight 1 (the
  MarkersReference default); a task naming a marker the model lacks is ignored;
* a coordinate task adds ``weight (q - value)^2`` to the cost, against the
  markers' weighted mean squared distance (see :mod:`kinestream.core.gait.kinematics`);
  its value is the coordinate's default value in the model for
  ``default_value``, the task's ``value`` as it is (rad or m) for
  ``manual_value``; ``from_file`` (values from ``coordinate_file``) is read but
  not supported by the inverse kinematics;
* ``time_range`` is clipped to the marker data and taken to its nearest frames.

``accuracy`` and ``constraint_weight`` are read and kept; the models here
have no kinematic constraints (gait2392's knee couplings are functions of the
knee angle) and the solver has its own tolerances. File names are relative to
the setup file's folder, as OpenSim resolves them; defaults are OpenSim's
(``apply`` true, ``weight`` 0, ``value_type`` default_value, ``value`` 0).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np

from kinestream.core.errors import ModelError
from kinestream.core.gait.kinematics import CoordinateTask, InverseKinematics
from kinestream.core.model.multibody import build_multibody
from kinestream.core.model.osim import XmlReader, parse_xml

if TYPE_CHECKING:
    import xml.etree.ElementTree as ET
    from collections.abc import Mapping, Sequence

    import numpy.typing as npt

    from kinestream.core.model.multibody import Multibody
    from kinestream.core.model.osim import OsimModel

    FloatArray = npt.NDArray[np.float64]

ValueType = Literal['default_value', 'manual_value', 'from_file']
VALUE_TYPES: tuple[ValueType, ...] = ('default_value', 'manual_value', 'from_file')
UNASSIGNED = 'Unassigned'
TOOL = 'InverseKinematicsTool'


@dataclass(frozen=True, slots=True)
class IKMarkerTask:
    """A marker task: track marker ``name`` with ``weight`` when ``apply``."""

    name: str
    apply: bool
    weight: float


@dataclass(frozen=True, slots=True)
class IKCoordinateTask:
    """A coordinate task: hold coordinate ``name`` near a value with ``weight`` when ``apply``.

    ``value`` (rad or m) is used for ``value_type`` manual_value only.
    """

    name: str
    apply: bool
    weight: float
    value_type: ValueType
    value: float


@dataclass(frozen=True, slots=True)
class IKSetup:
    """An OpenSim InverseKinematicsTool setup.

    Attributes:
        source: the setup file.
        name: the tool's name (OpenSim's trial name).
        model_file: the model, or None when the setup names none.
        marker_file: the marker data (.trc), or None.
        coordinate_file: coordinate data for ``from_file`` tasks, or None.
        time_range: (start, end) s; (-inf, inf) when not given.
        accuracy: OpenSim's solver accuracy.
        constraint_weight: OpenSim's weight of the model's constraints (inf: strict).
        marker_tasks: the IKMarkerTasks, in file order.
        coordinate_tasks: the IKCoordinateTasks, in file order.

    """

    source: Path
    name: str
    model_file: Path | None
    marker_file: Path | None
    coordinate_file: Path | None
    time_range: tuple[float, float]
    accuracy: float
    constraint_weight: float
    marker_tasks: tuple[IKMarkerTask, ...]
    coordinate_tasks: tuple[IKCoordinateTask, ...]

    def marker_weights(self) -> dict[str, float]:
        """{marker: weight} of the applied marker tasks."""
        return {t.name: t.weight for t in self.marker_tasks if t.apply}

    @property
    def default_marker_weight(self) -> float:
        """Weight of the markers no applied task names: 0, or 1 when no marker task applies."""
        return 0.0 if self.marker_weights() else 1.0

    def coordinate_targets(self, osim: OsimModel) -> dict[str, CoordinateTask]:
        """{coordinate: task} of the applied coordinate tasks, their values resolved on ``osim``.

        Raises:
            ModelError: a task names a coordinate the model lacks, or is from_file.

        """
        defaults = {c.name: c.default for c in osim.coordinates}
        targets = {}
        for task in self.coordinate_tasks:
            if not task.apply:
                continue
            where = f'IKCoordinateTask "{task.name}"'
            if task.name not in defaults:
                msg = f'{self.source}: {where}: the model {osim.source} has no such coordinate'
                raise ModelError(msg)
            if task.value_type == 'from_file':
                msg = (
                    f'{self.source}: {where}: value_type from_file (values from '
                    f'{self.coordinate_file}) is not supported; use default_value or manual_value'
                )
                raise ModelError(msg)
            value = defaults[task.name] if task.value_type == 'default_value' else task.value
            targets[task.name] = CoordinateTask(weight=task.weight, value=value)
        return targets

    def frames(self, times: FloatArray) -> slice:
        """The frames of (F,) marker times, s, that the tool solves (OpenSim's nearest rows)."""
        times = np.asarray(times, dtype=np.float64)
        start = max(float(times[0]), self.time_range[0])
        end = min(float(times[-1]), self.time_range[1])
        if end < start:
            msg = (
                f'{self.source}: time_range {self.time_range} is outside the marker data '
                f'({times[0]} to {times[-1]} s)'
            )
            raise ModelError(msg)
        first = int(np.argmin(np.abs(times - start)))
        last = int(np.argmin(np.abs(times - end)))
        return slice(first, last + 1)


def _flag(reader: XmlReader, element: ET.Element, where: str) -> bool:
    text = reader.text(element, 'apply', where, 'true').lower()
    if text not in ('true', 'false'):
        reader.fail(where, f'<apply> is {text!r}, expected true or false')
    return text == 'true'


def _number(reader: XmlReader, element: ET.Element, tag: str, where: str, default: str) -> float:
    text = reader.text(element, tag, where, default)
    try:
        return float(text)
    except ValueError as err:
        raise reader.error(where, f'<{tag}> is not a number: {text!r}') from err


def _file(reader: XmlReader, element: ET.Element, tag: str) -> Path | None:
    text = reader.text(element, tag, TOOL, '')
    if not text or text == UNASSIGNED:
        return None
    return reader.path.parent / text


def _task_set(reader: XmlReader, tool: ET.Element) -> tuple[XmlReader, ET.Element | None]:
    """The IKTaskSet element, from its own file when its ``file`` attribute names one."""
    tasks = tool.find('IKTaskSet')
    if tasks is None or not tasks.get('file'):
        return reader, tasks
    path = reader.path.parent / str(tasks.get('file'))
    root = parse_xml(path)
    found = root if root.tag == 'IKTaskSet' else root.find('IKTaskSet')
    if found is None:
        XmlReader(path).fail('OpenSimDocument', 'no <IKTaskSet>')
    return XmlReader(path), found


def _tasks(
    reader: XmlReader, tasks: ET.Element | None
) -> tuple[tuple[IKMarkerTask, ...], tuple[IKCoordinateTask, ...]]:
    markers: list[IKMarkerTask] = []
    coordinates: list[IKCoordinateTask] = []
    for element in [] if tasks is None else list(tasks.iterfind('objects/*')):
        name = element.get('name', '')
        where = f'{element.tag} "{name}"'
        if not name:
            reader.fail(where, 'a task without a name')
        weight = _number(reader, element, 'weight', where, '0')
        if not weight >= 0:
            reader.fail(where, f'<weight> is {weight}, expected >= 0')
        if element.tag == 'IKMarkerTask':
            if any(t.name == name for t in markers):
                reader.fail(where, 'a second task for this marker')
            markers.append(IKMarkerTask(name, _flag(reader, element, where), weight))
        elif element.tag == 'IKCoordinateTask':
            if any(t.name == name for t in coordinates):
                reader.fail(where, 'a second task for this coordinate')
            value_type = reader.text(element, 'value_type', where, 'default_value').lower()
            if value_type not in VALUE_TYPES:
                reader.fail(where, f'<value_type> is {value_type!r}, expected one of {VALUE_TYPES}')
            coordinates.append(
                IKCoordinateTask(
                    name,
                    _flag(reader, element, where),
                    weight,
                    value_type,
                    _number(reader, element, 'value', where, '0'),
                )
            )
        else:
            reader.fail(where, 'unsupported task type (IKMarkerTask or IKCoordinateTask)')
    return tuple(markers), tuple(coordinates)


def read_ik_setup(path: Path | str) -> IKSetup:
    """Read an OpenSim InverseKinematicsTool setup file.

    Raises:
        ModelError: missing or malformed file, or an unsupported element; the
            message names the file and the element.

    """
    path = Path(path)
    reader = XmlReader(path)
    root = parse_xml(path)
    tool = root if root.tag == TOOL else root.find(TOOL)
    if tool is None:
        reader.fail(root.tag, f'no <{TOOL}> (an OpenSim inverse kinematics setup)')
    time_range = (
        reader.numbers(tool, 'time_range', TOOL, 2)
        if tool.find('time_range') is not None
        else np.array([-np.inf, np.inf])
    )
    task_reader, tasks = _task_set(reader, tool)
    markers, coordinates = _tasks(task_reader, tasks)
    return IKSetup(
        source=path,
        name=tool.get('name', ''),
        model_file=_file(reader, tool, 'model_file'),
        marker_file=_file(reader, tool, 'marker_file'),
        coordinate_file=_file(reader, tool, 'coordinate_file'),
        time_range=(float(time_range[0]), float(time_range[1])),
        accuracy=_number(reader, tool, 'accuracy', TOOL, '1e-5'),
        constraint_weight=_number(reader, tool, 'constraint_weight', TOOL, 'inf'),
        marker_tasks=markers,
        coordinate_tasks=coordinates,
    )


def model_inverse_kinematics(
    osim: OsimModel,
    labels: Sequence[str],
    *,
    setup: IKSetup | None = None,
    weights: Mapping[str, float] | None = None,
    multibody: Multibody | None = None,
) -> InverseKinematics:
    """The inverse kinematics of a model against capture ``labels``, as the IK node builds it.

    The reference pose is the model's default coordinate values. With
    ``setup``, its marker weights, tracked markers and coordinate tasks;
    ``weights`` ({marker: weight}) then override or add to the setup's.

    Raises:
        ModelError: as :class:`InverseKinematics` and :meth:`IKSetup.coordinate_targets`.

    """
    marker_weights = {} if setup is None else setup.marker_weights()
    return InverseKinematics(
        build_multibody(osim) if multibody is None else multibody,
        list(osim.markers),
        labels,
        weights=marker_weights | dict(weights or {}),
        default_weight=1.0 if setup is None else setup.default_marker_weight,
        coordinate_tasks=None if setup is None else setup.coordinate_targets(osim),
        reference=np.array([c.default for c in osim.coordinates], dtype=np.float64),
    )
