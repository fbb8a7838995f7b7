"""The criteria of muscle recruitment: what a frame's activations and controls minimise."""

from __future__ import annotations

from typing import NamedTuple


class PolynomialCriterion(NamedTuple):
    """The criterion ``sum |a|^p`` over activations and controls (p >= 1, dimensionless)."""

    p: float = 2.0


class MinMax(NamedTuple):
    """The min/max criterion: the largest activation is minimal."""


#: The default criterion, ``sum a^2``.
QUADRATIC = PolynomialCriterion(2.0)

Criterion = PolynomialCriterion | MinMax
