"""The numpy not-a-knot spline equals scipy's CubicSpline, and the tridiagonal solver solves;
many splines (systems) at once are each the same, to the bit, as on its own."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from scipy.interpolate import CubicSpline

from sirius_cli.spline import (
    not_a_knot_coefficients,
    not_a_knot_tables,
    solve_tridiagonal,
    solve_tridiagonals,
)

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


def _dense_not_a_knot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The reference: the slopes' whole not-a-knot system (de Boor's, end rows unfolded),
    solved dense by ``numpy.linalg.solve``, and each interval's Hermite cubic; (m, n − 1, 4)."""
    n = len(x)
    h = np.diff(x)
    m = np.diff(y, axis=0) / h[:, None]
    a = np.zeros((n, n))
    b = np.zeros((n, y.shape[1]))
    for i in range(1, n - 1):
        a[i, i - 1 : i + 2] = h[i], 2.0 * (h[i - 1] + h[i]), h[i - 1]
        b[i] = 3.0 * (h[i] * m[i - 1] + h[i - 1] * m[i])
    d0, d1 = x[2] - x[0], x[-1] - x[-3]
    a[0, :2] = h[1], d0
    b[0] = ((h[0] + 2.0 * d0) * h[1] * m[0] + h[0] ** 2 * m[1]) / d0
    a[-1, -2:] = d1, h[-2]
    b[-1] = (h[-1] ** 2 * m[-2] + (2.0 * d1 + h[-1]) * h[-2] * m[-1]) / d1
    s = np.linalg.solve(a, b)
    hc = h[:, None]
    t = (s[:-1] + s[1:] - 2.0 * m) / hc
    table = np.stack((t / hc, (m - s[:-1]) / hc - t, s[:-1], y[:-1]), axis=1)
    return np.moveaxis(table, 2, 0)


pieces = st.lists(st.tuples(st.lists(st.floats(0.1, 3.0), min_size=1, max_size=150),
                            st.integers(0, 2**32 - 1)), min_size=1, max_size=12)


@settings(max_examples=100, deadline=None)
@given(pieces=pieces)
def test_many_splines_are_each_the_dense_solve_and_their_own_to_the_bit(
        pieces: list[tuple[list[float], int]]) -> None:
    xs = [np.concatenate(([0.0], np.cumsum(h))) for h, _ in pieces]
    ys = [np.random.default_rng(seed).normal(size=(len(x), 2)) * 3.0
          for x, (_, seed) in zip(xs, pieces, strict=True)]
    tables = not_a_knot_tables(xs, ys)
    for x, y, columns in zip(xs, ys, tables, strict=True):
        assert columns.shape == (2, 4, len(x) - 1)  # coefficients by rows, intervals by columns
        table = np.swapaxes(columns, 1, 2)
        assert np.array_equal(table, not_a_knot_coefficients(x, y))  # as alone
        if len(x) > 3:  # the dense system (two knots: the line; three: the parabola)
            want = _dense_not_a_knot(x, y)
            assert_allclose(table, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())


@settings(max_examples=60, deadline=None)
@given(sizes=st.lists(st.integers(1, 80), min_size=1, max_size=6),
       seed=st.integers(0, 2**32 - 1))
def test_systems_solved_together_are_the_dense_solve_and_each_its_own(
        sizes: list[int], seed: int) -> None:
    rng = np.random.default_rng(seed)
    systems = [(rng.uniform(-1, 1, n), 2.5 + rng.uniform(0, 1, n), rng.uniform(-1, 1, n),
                rng.normal(size=(n, 2))) for n in sizes]
    for (lower, diag, upper, rhs), z in zip(systems, solve_tridiagonals(systems),
                                            strict=True):
        assert np.array_equal(z, solve_tridiagonal(lower, diag, upper, rhs))
        matrix = np.diag(diag) + np.diag(lower[1:], -1) + np.diag(upper[:-1], 1)
        assert_allclose(z, np.linalg.solve(matrix, rhs), rtol=1e-12, atol=1e-13)
