"""MusIC's recruiter: the tables' shares scaled, blended and corrected, frame by frame."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from kinestream.core.errors import ModelError
from kinestream.core.muscles.music.cache import database_key
from kinestream.core.muscles.music.interpolation import Lookup

if TYPE_CHECKING:
    import numpy.typing as npt

    from kinestream.core.muscles.music.storage import MusicDatabase
    from kinestream.core.muscles.paths import MusclePaths
    from kinestream.core.muscles.recruitment.optimization import StaticOptimization
    from kinestream.core.muscles.recruitment.solution import Solution

    FloatArray = npt.NDArray[np.float64]


class Music:
    """MusIC recruitment, one frame at a time, standing in for ``optimization``.

    Args:
        optimization: the static optimisation the database was built for; its
            programme makes the correction.
        database: from :func:`~kinestream.core.muscles.music.build.build_database`
            with that optimisation.

    Raises:
        ModelError: a database built for another model or other settings.

    """

    def __init__(self, optimization: StaticOptimization, database: MusicDatabase) -> None:
        expected = database_key(optimization, database.density, database.reference_torque)
        if database.key != expected:
            msg = 'MusIC database built for another model, criterion or physiology'
            raise ModelError(msg)
        self.optimization = optimization
        self.database = database
        self.coordinates = np.array([t.coordinate for t in database.tables], dtype=np.intp)
        self._lookup = Lookup.of(database.tables)
        self._slot_coordinate = self.coordinates[self._lookup.slot_table]
        bounds = optimization.bounds[: optimization.muscles]
        self._low_activation, self._high_activation = bounds[:, 0], bounds[:, 1]
        self._slot_high = self._high_activation[self._lookup.slot_muscle]

    @property
    def paths(self) -> MusclePaths:
        """The muscles on their model."""
        return self.optimization.paths

    def slots(self, table: int) -> slice:
        """Where table ``table``'s muscles are in :meth:`shares` (in its ``muscles`` order)."""
        start = int(self._lookup.width[:table].sum())
        return slice(start, start + int(self._lookup.width[table]))

    @property
    def names(self) -> tuple[str, ...]:
        """The muscles' names."""
        return self.optimization.names

    def shares(self, q: FloatArray, tau: FloatArray) -> FloatArray:
        """(S,) each table's muscles' shares, interpolated at q in the table of tau's sign."""
        negative = np.asarray(tau, dtype=np.float64)[self.coordinates] < 0
        return self._lookup.shares(q, negative)

    def estimate(self, q: FloatArray, coefficients: FloatArray, tau: FloatArray) -> FloatArray:
        """(M,) activations interpolated, scaled and blended, before the correction.

        Args:
            q: (n,) coordinates.
            coefficients: (n, M + K) from :meth:`StaticOptimization.coefficients` at this state.
            tau: (n,) generalized forces, N m or N.

        """
        lookup = self._lookup
        tau = np.asarray(tau, dtype=np.float64)
        shares = self.shares(q, tau)
        produced = coefficients[self._slot_coordinate, lookup.slot_muscle] * shares
        per_unit = np.bincount(lookup.slot_table, produced, minlength=len(self.coordinates))
        torque = tau[self.coordinates]
        usable = per_unit * torque > 0
        scale = np.where(usable, torque / np.where(usable, per_unit, 1.0), 0.0)
        activation = np.minimum(shares * scale[lookup.slot_table], self._slot_high)
        weight = np.abs(torque)[lookup.slot_table]
        muscles = self.optimization.muscles
        total = np.bincount(lookup.slot_muscle, weight * activation, minlength=muscles)
        norm = np.bincount(lookup.slot_muscle, weight, minlength=muscles)
        blended = np.where(norm > 0, total / np.where(norm > 0, norm, 1.0), 0.0)
        return np.clip(blended, self._low_activation, self._high_activation)

    def toward(self, q: FloatArray, coefficients: FloatArray, tau: FloatArray) -> FloatArray:
        """(M + K,) the estimate and zero controls: what the correction recruits nearest to."""
        estimate = self.estimate(q, coefficients, tau)
        return np.concatenate([estimate, np.zeros(self.optimization.controls)])

    def solve(self, q: FloatArray, u: FloatArray, tau: FloatArray) -> Solution:
        """Recruit the muscles for one frame (as :meth:`StaticOptimization.solve`)."""
        return self.optimization.solve(q, u, tau, guess=self.toward)
