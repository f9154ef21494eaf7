"""The numpy not-a-knot spline equals scipy's CubicSpline, and the tridiagonal solver solves."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from scipy.interpolate import CubicSpline

from sirius_cli.spline import not_a_knot_coefficients, solve_tridiagonal

steps = st.lists(st.floats(0.01, 10.0), min_size=1, max_size=60)


@settings(max_examples=200, deadline=None)
@given(h=steps, seed=st.integers(0, 2**32 - 1))
def test_equals_scipy_not_a_knot(h: list[float], seed: int) -> None:
    x = np.concatenate(([0.0], np.cumsum(h)))
    y = np.random.default_rng(seed).normal(size=len(x)) * 5.0
    want = CubicSpline(x, y, bc_type="not-a-knot").c.T
    assert_allclose(not_a_knot_coefficients(x, y), want, rtol=1e-9, atol=1e-9 * np.abs(want).max())


def test_a_long_piece_equals_scipy() -> None:
    rng = np.random.default_rng(7)
    x = np.cumsum(rng.uniform(0.9, 1.1, 20_001))
    y = np.cumsum(rng.normal(size=x.size))
    want = CubicSpline(x, y, bc_type="not-a-knot").c.T
    assert_allclose(not_a_knot_coefficients(x, y), want, rtol=1e-9, atol=1e-10)


def test_interpolates_and_is_exact_on_cubics() -> None:
    x = np.array([0.0, 0.4, 1.5, 1.6, 3.0, 4.2])
    y = 0.5 * x**3 - x**2 + 2.0 * x - 1.0  # not-a-knot reproduces any cubic exactly
    a, b, c, d = not_a_knot_coefficients(x, y).T
    u = np.diff(x)
    assert_allclose(d, y[:-1])
    assert_allclose(((a * u + b) * u + c) * u + d, y[1:])
    assert_allclose(c, 1.5 * x[:-1] ** 2 - 2.0 * x[:-1] + 2.0, atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(n=st.integers(1, 300), seed=st.integers(0, 2**32 - 1))
def test_cyclic_reduction_solves_dominant_systems(n: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    lower, upper = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    diag = 2.5 + rng.uniform(0, 1, n)
    rhs = rng.normal(size=n)
    matrix = np.diag(diag) + np.diag(lower[1:], -1) + np.diag(upper[:-1], 1)
    assert_allclose(matrix @ solve_tridiagonal(lower, diag, upper, rhs), rhs, atol=1e-12)


@pytest.mark.parametrize(("x", "y"), [([0.0], [1.0]), ([0.0, 1.0, 1.0], [0.0, 1.0, 2.0]),
                                      ([0.0, 1.0], [0.0])])
def test_refuses_what_is_not_a_spline(x: list[float], y: list[float]) -> None:
    with pytest.raises(ValueError, match="knots"):
        not_a_knot_coefficients(np.array(x), np.array(y))


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6, 7, 17, 100, 1001])
def test_several_splines_at_once_are_each_its_own_to_the_bit(n: int) -> None:
    rng = np.random.default_rng(n)
    x = np.cumsum(rng.uniform(0.1, 2.0, n))
    y = rng.normal(size=(n, 3))
    tables = not_a_knot_coefficients(x, y)
    assert tables.shape == (3, n - 1, 4)
    for k in range(3):
        assert np.array_equal(tables[k], not_a_knot_coefficients(x, y[:, k]))


def test_cyclic_reduction_of_several_right_hand_sides_is_each_its_own() -> None:
    rng = np.random.default_rng(5)
    n = 37
    lower, upper = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    diag = 3.0 + rng.uniform(0, 1, n)
    rhs = rng.normal(size=(n, 2))
    both = solve_tridiagonal(lower, diag, upper, rhs)
    for k in range(2):
        assert np.array_equal(both[:, k], solve_tridiagonal(lower, diag, upper, rhs[:, k]))
