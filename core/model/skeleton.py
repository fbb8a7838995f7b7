"""A model's skeleton for 3-D views: a segment from each body's origin to its parent body's.

The parent body is the nearest ancestor in Pinocchio's tree that carries a
body frame (an OpenSim joint of several axes is a chain of one-axis joints
with the body at its end). Bodies hung from ground have no segment; segments
of zero length (bodies at their parent's origin) are left out.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

if TYPE_CHECKING:
    import numpy.typing as npt

    from kinestream.core.model.multibody import Multibody

    FloatArray = npt.NDArray[np.float64]

SHORTEST = 1e-6  # m: a shorter segment is not drawn


def skeleton_pairs(multibody: Multibody) -> list[tuple[int, int]]:
    """(parent body frame, body frame) ids of every segment, Pinocchio frame ids."""
    model = multibody.model
    by_joint = {model.frames[f].parentJoint: f for f in multibody.body_frames.values()}
    pairs = []
    for frame in multibody.body_frames.values():
        joint = model.parents[model.frames[frame].parentJoint]
        while joint > 0 and joint not in by_joint:
            joint = model.parents[joint]
        if joint > 0:
            pairs.append((by_joint[joint], frame))
    return pairs


def skeleton_lines(
    multibody: Multibody,
    q: FloatArray,
    pairs: list[tuple[int, int]],
    *,
    data: pin.Data | None = None,
) -> FloatArray:
    """(S, 2, 3) ends of the skeleton's segments at coordinates q (n,), ground frame, m.

    ``data``: a Pinocchio data of the model to work in; made when None (milliseconds
    on a 50-joint model: a caller drawing frame by frame keeps one).
    """
    data = multibody.model.createData() if data is None else data
    q_pin, _, _ = multibody.terms(np.asarray(q, dtype=np.float64)[None, :])
    pin.framesForwardKinematics(multibody.model, data, q_pin[0])
    lines = np.array(
        [[data.oMf[a].translation, data.oMf[b].translation] for a, b in pairs]
    ).reshape(-1, 2, 3)
    length = np.linalg.norm(lines[:, 1] - lines[:, 0], axis=1)
    return np.asarray(lines[length > SHORTEST], dtype=np.float64)
