"""A recording's joint torques and muscle forces against OpenSim's or CusToM's results.

The recording is a bag of the gait pipeline: ``/dynamics/joint_torques``
(sensor_msgs/JointState efforts, N m or N) and, with muscles,
``/muscles/forces`` (kinestream_msgs/MuscleForces, N).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kinestream.core.bag.cdr import deserialize
from kinestream.core.bag.reader import read_decoded, read_messages
from kinestream.core.capture.opensim_files import read_table
from kinestream.core.capture.timeline import stamp_seconds
from kinestream.core.gait.custom_tool import compare_to_custom
from kinestream.core.graph import MUSCLES, TORQUES
from kinestream.core.model.custom_mat import read_custom_model

if TYPE_CHECKING:
    from kinestream.core.gait.custom_tool import CustomComparison
    from kinestream.core.model.osim import OsimModel

SAME_TIME = 1e-4  # s: a recorded frame and an OpenSim row this close are the same (it rounds)


@dataclass(frozen=True, slots=True)
class TorqueComparison:
    """Recorded joint torques against an OpenSim inverse-dynamics output, on the frames they share.

    Attributes:
        frames: frames in common with the output, those with NaN torques included.
        unknown: of those, frames with NaN torques (invalid kinematics), left out.
        errors: each coordinate's largest difference (the output has a column
            ``<name>_moment`` or ``<name>_force`` of), N m or N, in the recording's order.
        worst: the largest of them, N m or N (0 with none; NaN ones never count).

    """

    frames: int
    unknown: int
    errors: dict[str, float]
    worst: float


def compare_torques(bag: Path | str, reference: Path | str) -> TorqueComparison | None:
    """The torques of ``bag`` against OpenSim's .sto ``reference`` (None: no frame shared)."""
    table = read_table(reference)
    rows = []
    for message in read_messages(bag, topics=[TORQUES.name]):
        state = deserialize(message.data, 'sensor_msgs/msg/JointState')
        t = stamp_seconds(state.header)
        row = int(np.argmin(np.abs(table.times - t)))
        if abs(table.times[row] - t) < SAME_TIME:
            rows.append((row, state))
    if not rows:
        return None
    unknown = sum(not np.isfinite(state.effort).all() for _, state in rows)
    errors: dict[str, float] = {}
    worst = 0.0
    for i, name in enumerate(rows[0][1].name):
        column = next((c for c in (f'{name}_moment', f'{name}_force') if c in table.columns), None)
        if column is None:
            continue
        error = float(
            np.nanmax(
                [
                    abs(state.effort[i] - table.data[row, table.columns.index(column)])
                    for row, state in rows
                ]
            )
        )
        worst = max(worst, error)
        errors[name] = error
    return TorqueComparison(frames=len(rows), unknown=unknown, errors=errors, worst=worst)


def compare_to_custom_results(
    bag: Path | str, results: Path | str, *, model: OsimModel
) -> tuple[CustomComparison, bool]:
    """The recorded leg torques and muscle forces of ``bag`` against CusToM's ``results``.

    Args:
        bag: the recording.
        results: CusToM's results folder of the trial, beside its BiomechanicalModel.mat.
        model: the model the recording is of.

    Returns:
        The comparison (:func:`~kinestream.core.gait.custom_tool.compare_to_custom`), and
        whether the recording had muscle forces to compare.

    """
    torques = [m for _, _, m in read_decoded(bag, topics=[TORQUES.name])]
    muscles = [m for _, _, m in read_decoded(bag, topics=[MUSCLES.name])]
    custom = read_custom_model(Path(results).parent / 'BiomechanicalModel.mat')
    times = np.array([stamp_seconds(m.header) for m in torques])
    names: list[str] = list(muscles[0].name) if muscles else []
    forces = None
    if muscles:
        by_time = {round(stamp_seconds(m.header), 6): np.asarray(m.force) for m in muscles}
        forces = np.stack([by_time.get(round(t, 6), np.full(len(names), np.nan)) for t in times])
    comparison = compare_to_custom(
        results,
        custom,
        model=model,
        times=times,
        coordinates=list(torques[0].name),
        tau=np.stack([m.effort for m in torques]),
        muscles=names,
        forces=forces,
        rate=1.0 / float(np.median(np.diff(times))),
    )
    return comparison, forces is not None
