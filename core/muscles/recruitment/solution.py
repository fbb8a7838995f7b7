"""One frame's recruitment, its status, and what produces it (a recruiter)."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    import numpy as np
    import numpy.typing as npt

    from kinestream.core.muscles.paths import MusclePaths

    FloatArray = npt.NDArray[np.float64]

#: N m (or N) of overflow that flags a frame.
OVERFLOW_TOLERANCE = 1e-4


class SolverStatus(StrEnum):
    """How a frame (or one of its programmes) was solved; the strings messages and bags carry."""

    SOLVED = 'solved'
    OVERFLOW = 'overflow'  # solved beyond capacity: see the solution's ``overflow``
    INVALID = 'invalid'  # a non-finite input: all outputs NaN
    FAILED = 'failed'  # no solution: all outputs NaN


@dataclass(frozen=True, slots=True)
class Solution:
    """One frame's recruitment.

    Attributes:
        activations: (M,) muscle activations, in [a_min, a_max].
        forces: (M,) muscle forces along their tendons, N.
        optimal_forces: (M,) the muscles' optimal forces at this state, N.
        controls: (K,) actuator controls.
        actuator_forces: (K,) actuator forces, N or N m.
        overflow: (n,) generalized force neither produced, N m or N.
        status: ``solved``, ``overflow`` (beyond capacity: see ``overflow``),
            ``invalid`` (a non-finite input; all outputs NaN) or ``failed``.
        iterations: solver iterations (summed over SQP steps or stages).
        seconds: time spent on the frame, moment arms included.

    """

    activations: FloatArray
    forces: FloatArray
    optimal_forces: FloatArray
    controls: FloatArray
    actuator_forces: FloatArray
    overflow: FloatArray
    status: SolverStatus
    iterations: int
    seconds: float


class Recruiter(Protocol):
    """What recruits a model's muscles frame by frame (static optimisation, MusIC)."""

    @property
    def paths(self) -> MusclePaths:
        """The muscles on their model."""
        ...

    def solve(self, q: FloatArray, u: FloatArray, tau: FloatArray) -> Solution:
        """One frame's recruitment from coordinates, speeds and generalized forces (n,)."""
        ...
