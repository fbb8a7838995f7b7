"""OpenSim's functions: SimmSpline interpolates, its derivatives are consistent, one x = many x.

A FunctionBank (splines compiled, all at once) equals each function evaluated by numpy.
"""

from __future__ import annotations

import numpy as np

from kinestream.core.model.functions import (
    Constant,
    FunctionBank,
    Linear,
    Multiplier,
    PiecewiseLinear,
    Polynomial,
    SimmSpline,
    value_and_derivatives,
)

# gait2392's knee_r translation1 knots, from the model file
KNOTS = (
    -2.0944,
    -1.74533,
    -1.39626,
    -1.0472,
    -0.698132,
    -0.349066,
    -0.174533,
    0.197344,
    0.337395,
    0.490178,
    1.52146,
    2.0944,
)
VALUES = (
    -0.0032,
    0.00179,
    0.00411,
    0.0041,
    0.00212,
    -0.001,
    -0.0031,
    -0.005227,
    -0.005435,
    -0.005574,
    -0.005435,
    -0.00525,
)


def test_functions_spline_interpolates_its_knots() -> None:
    spline = SimmSpline(KNOTS, VALUES)
    np.testing.assert_allclose(spline(np.array(KNOTS)), VALUES, atol=1e-15)


def test_functions_spline_derivatives_match_finite_differences() -> None:
    spline = SimmSpline(KNOTS, VALUES)
    x = np.linspace(-2.0, 2.0, 33)
    h = 1e-6
    np.testing.assert_allclose(spline(x, 1), (spline(x + h) - spline(x - h)) / (2 * h), atol=1e-8)
    np.testing.assert_allclose(
        spline(x, 2), (spline(x + h, 1) - spline(x - h, 1)) / (2 * h), atol=1e-6
    )


def test_functions_spline_one_point_equals_many() -> None:
    spline = SimmSpline(KNOTS, VALUES)
    x = np.linspace(-3.0, 3.0, 41)  # inside and outside the knots
    many = np.array(spline.all(x))
    one = np.array([[part[0] for part in spline.all(np.array([v]))] for v in x]).T
    np.testing.assert_allclose(one, many, atol=1e-15)


def test_functions_multiplier_scales_every_derivative() -> None:
    f = Multiplier(1.14724, SimmSpline(KNOTS, VALUES))
    x = np.array([-0.5, 0.1])
    for ours, plain in zip(
        value_and_derivatives(f, x), SimmSpline(KNOTS, VALUES).all(x), strict=True
    ):
        np.testing.assert_allclose(ours, 1.14724 * plain)
    np.testing.assert_allclose(value_and_derivatives(Linear(2.0, 1.0), x)[0], 2 * x + 1)


def test_functions_bank_equals_each_function_alone() -> None:
    # splines of different knot counts (scaled twice, or not), lines, a constant, and two
    # functions the bank evaluates alone; each at points inside and outside its knots
    functions = [
        SimmSpline(KNOTS, VALUES),
        Multiplier(-0.5, Multiplier(2.0, SimmSpline(KNOTS[:5], VALUES[:5]))),
        SimmSpline(KNOTS[3:6], VALUES[3:6]),
        SimmSpline(KNOTS[:2], VALUES[:2]),
        Linear(2.0, 1.0),
        Multiplier(3.0, Linear(-1.0)),
        Constant(0.25),
        Polynomial((1.0, -2.0, 0.5)),
        PiecewiseLinear((0.0, 1.0, 2.0), (0.0, 2.0, 1.0)),
    ]
    rng = np.random.default_rng(0)
    for bank_of in (functions, functions[:4]):  # mixed, and splines only (one compiled call)
        check_bank(bank_of, rng)


def check_bank(functions: list, rng: np.random.Generator) -> None:
    bank = FunctionBank(functions)
    for x in rng.uniform(-3.0, 3.0, (25, len(functions))):
        # two points each: the splines' vectorised numpy path, not the compiled one
        expected = np.array(
            [
                [part[0] for part in value_and_derivatives(f, np.array([v, v]))]
                for f, v in zip(functions, x, strict=True)
            ]
        )
        np.testing.assert_allclose(np.stack(bank(x), axis=1), expected, rtol=1e-13, atol=1e-15)


def test_functions_bank_substituted_replaces_its_entries_only() -> None:
    # as a coupled model's configuration: entries 5, 1, 3 of x replaced by the functions
    functions = [
        SimmSpline(KNOTS, VALUES),
        Multiplier(-0.5, SimmSpline(KNOTS[:5], VALUES[:5])),
        Linear(2.0, 1.0),
        Polynomial((1.0, -2.0, 0.5)),
    ]
    at = np.array([5, 1, 3])
    rng = np.random.default_rng(1)
    for bank_of in (functions[:3], functions[:2]):  # mixed, and splines only (compiled)
        bank = FunctionBank(bank_of)
        for x in rng.uniform(-3.0, 3.0, (10, 7)):
            out = bank.substituted(x, at[: len(bank_of)])
            expected = np.stack([x, np.ones(7), np.zeros(7)])
            for f, entry in zip(bank_of, at, strict=False):
                parts = value_and_derivatives(f, np.array([x[entry], x[entry]]))
                expected[:, entry] = [part[0] for part in parts]
            np.testing.assert_allclose(out, expected, rtol=1e-13, atol=1e-15)
