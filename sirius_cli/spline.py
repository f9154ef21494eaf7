"""Not-a-knot cubic interpolating splines with numpy alone (the path model's s(r) and p(r)).

The same spline as ``scipy.interpolate.CubicSpline(x, y, bc_type="not-a-knot")`` — the C²
cubic through every point whose third derivative is continuous at the second and the
next-to-last knot — computed without importing scipy (whose interpolate package costs
0.35 s of every ``sirius check``). Equal to it to rounding (tests compare the two).

With the slopes s_i = y'(x_i), h_i = x_{i+1} − x_i and m_i = (y_{i+1} − y_i)/h_i, C²
continuity at the interior knots gives the tridiagonal system (de Boor, *A Practical Guide
to Splines*, ch. IV)

    h_i s_{i−1} + 2 (h_{i−1} + h_i) s_i + h_{i−1} s_{i+1} = 3 (h_i m_{i−1} + h_{i−1} m_i),

closed at each end by the not-a-knot condition. Each interval is then the cubic Hermite
polynomial of its end values and slopes.

A recording's pieces are splined together (:func:`not_a_knot_tables`): their knots end to
end, each step one array operation over all of them, and their tridiagonal systems solved
in one cyclic reduction (:func:`solve_tridiagonals`) — every spline the same, to the bit,
as on its own, in a few hundred array operations in all instead of as many per piece (an
hour's recording: 60 pieces, 648 recursive solves before; issue 18).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def not_a_knot_coefficients(x: FloatArray, y: FloatArray) -> FloatArray:
    """Per-interval coefficients (a, b, c, d) of a u³ + b u² + c u + d, u = r − x_i.

    Parameters
    ----------
    x
        Strictly increasing knots, at least two.
    y
        Values at the knots: shape (n,), or (n, m) for m splines on the same knots (one
        solve for all of them; each the same, to the bit, as its own).

    Returns
    -------
    ndarray, shape (n − 1, 4), or (m, n − 1, 4)
        Highest power first, as ``CubicSpline(x, y).c.T``. Two knots give the line through
        them, three the parabola (as scipy does).

    Raises
    ------
    ValueError
        Fewer than two knots, or knots not strictly increasing.
    """
    y = np.asarray(y, dtype=np.float64)
    (columns,) = not_a_knot_tables([x], [y[:, None] if y.ndim == 1 else y])
    table = np.swapaxes(columns, 1, 2)
    if y.ndim == 1:
        single: FloatArray = table[0]
        return single
    return table


def not_a_knot_tables(xs: Sequence[FloatArray], ys: Sequence[FloatArray]) -> list[FloatArray]:
    """:func:`not_a_knot_coefficients` of several splines at once, each the same to the bit.

    Parameters
    ----------
    xs
        Each spline's strictly increasing knots, two or more (the counts may differ).
    ys
        Each spline's values, shape (n_k, m): m splines on the knots ``xs[k]``.

    Returns
    -------
    list of ndarray, each of shape (m, 4, n_k − 1)
        Each spline's coefficients by rows (a, b, c, d: highest power first) and intervals
        (columns), as ``CubicSpline(xs[k], ys[k]).c`` for each of the m.

    Raises
    ------
    ValueError
        Fewer than two knots, or knots not strictly increasing, in any of them.
    """
    splines = [_Spline(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))
               for x, y in zip(xs, ys, strict=True)]
    systems = [sp.system for sp in splines if sp.system is not None]
    inner = iter(solve_tridiagonals(systems))
    return [sp.table(next(inner) if sp.system is not None else None) for sp in splines]


System = tuple[FloatArray, FloatArray, FloatArray, FloatArray]
"""A tridiagonal system (lower, diag, upper, rhs), as :func:`solve_tridiagonal` takes it."""


class _Spline:
    """One spline on its way to its table: the knots' widths h and chord slopes m, and the
    tridiagonal system of its interior slopes (four knots or more), to be solved with the
    others' (:func:`solve_tridiagonals`) before :meth:`table`."""

    def __init__(self, x: FloatArray, y: FloatArray) -> None:
        n = len(x)
        if n < 2 or y.ndim != 2 or len(y) != n:
            raise ValueError("a spline needs two or more knots and one value at each")
        self.x, self.y = x, y
        self.h = np.diff(x)[:, None]
        if not np.all(self.h > 0.0):
            raise ValueError("spline knots must be strictly increasing")
        self.m = np.diff(y, axis=0) / self.h
        self.system: System | None = None
        self.ends: System | None = None
        if n > 3:
            self._fold()

    def _fold(self) -> None:
        """The system of the slopes: C² at the interior knots, not-a-knot at the ends, the
        end rows folded into their neighbours."""
        x, h, m = self.x, self.h, self.m
        n = len(x)
        hv = h.reshape(-1)
        lower = np.empty(n)  # coefficient of s_{i−1} in row i
        diag = np.empty(n)
        upper = np.empty(n)  # coefficient of s_{i+1} in row i
        rhs = np.empty((n, *m.shape[1:]))
        lower[1:-1], diag[1:-1], upper[1:-1] = hv[1:], 2.0 * (hv[:-1] + hv[1:]), hv[:-1]
        rhs[1:-1] = 3.0 * (h[1:] * m[:-1] + h[:-1] * m[1:])
        d0, d1 = x[2] - x[0], x[-1] - x[-3]
        lower[0], diag[0], upper[0] = 0.0, hv[1], d0
        rhs[0] = ((hv[0] + 2.0 * d0) * hv[1] * m[0] + hv[0] ** 2 * m[1]) / d0
        lower[-1], diag[-1], upper[-1] = d1, hv[-2], 0.0
        rhs[-1] = (hv[-1] ** 2 * m[-2] + (2.0 * d1 + hv[-1]) * hv[-2] * m[-1]) / d1
        # The end rows are not diagonally dominant (|upper[0]| > |diag[0]|): fold each into
        # its neighbour, which leaves rows 1 … n−2 dominant, solve those, and recover the ends.
        f0 = lower[1] / diag[0]
        diag[1] -= f0 * upper[0]
        rhs[1] -= f0 * rhs[0]
        f1 = upper[-2] / diag[-1]
        diag[-2] -= f1 * lower[-1]
        rhs[-2] -= f1 * rhs[-1]
        self.system = (lower[1:-1], diag[1:-1], upper[1:-1], rhs[1:-1])
        self.ends = (lower, diag, upper, rhs)

    def table(self, inner: FloatArray | None) -> FloatArray:
        """The coefficients, shape (m, 4, n − 1), from the solved interior slopes (four
        knots or more) or without (two: the line; three: the parabola, as scipy does)."""
        h, m, y = self.h, self.m, self.y
        if inner is not None and self.ends is not None:
            lower, diag, upper, rhs = self.ends
            first = (rhs[0] - upper[0] * inner[0]) / diag[0]
            last = (rhs[-1] - lower[-1] * inner[-1]) / diag[-1]
            s = np.concatenate((first[None], inner, last[None]))
        elif len(self.x) == 2:
            s = np.stack((m[0], m[0]))
        else:
            s = _parabola_slopes(h.reshape(-1), m)
        t = (s[:-1] + s[1:] - 2.0 * m) / h
        table = np.stack((t / h, (m - s[:-1]) / h - t, s[:-1], y[:-1]))  # (4, n − 1, m)
        return np.ascontiguousarray(np.moveaxis(table, 2, 0))


def _parabola_slopes(h: FloatArray, m: FloatArray) -> FloatArray:
    """Slopes at three knots of the parabola through them (each column of m on its own)."""
    a = np.array([[1.0, 1.0, 0.0], [h[1], 2.0 * (h[0] + h[1]), h[0]], [0.0, 1.0, 1.0]])
    columns = []
    for col in range(m.shape[1]):
        mc = m[:, col]
        b = np.array([2.0 * mc[0], 3.0 * (h[0] * mc[1] + h[1] * mc[0]), 2.0 * mc[1]])
        columns.append(np.linalg.solve(a, b))
    slopes: FloatArray = np.stack(columns, axis=1)
    return slopes


def solve_tridiagonal(lower: FloatArray, diag: FloatArray, upper: FloatArray,
                      rhs: FloatArray) -> FloatArray:
    """Solve ``lower_i z_{i−1} + diag_i z_i + upper_i z_{i+1} = rhs_i`` by cyclic reduction.

    Stable for diagonally dominant systems; ``lower[0]`` and ``upper[-1]`` are ignored.
    ``rhs`` of shape (n,), or (n, m) for m right-hand sides at once: the one system of
    :func:`solve_tridiagonals`.
    """
    if rhs.ndim == 1:
        return solve_tridiagonal(lower, diag, upper, rhs[:, None])[:, 0]
    (z,) = solve_tridiagonals([(lower, diag, upper, rhs)])
    return z


def solve_tridiagonals(systems: Sequence[System]) -> list[FloatArray]:
    """Solve several tridiagonal systems (each as :func:`solve_tridiagonal` takes one, its
    right-hand sides of shape (n, m), the same m for all) by cyclic reduction together.

    The systems of one size class — 2^(L−1) ≤ n < 2^L — are padded with identity rows to
    2^L − 1 rows each, which keeps every step's row count odd, and reduced as one: each
    row of a system meets the same operations as it would alone (the identity rows only
    ever add or multiply zeros), so each solution is the same to the bit as the system's
    own, for a few dozen array operations per size class instead of per system.
    Stable for diagonally dominant systems; O(n) work in O(log n) array steps.
    """
    solved: list[FloatArray] = [np.empty(0)] * len(systems)
    classes: dict[int, list[int]] = {}
    for k, (_, diag, _, _) in enumerate(systems):
        classes.setdefault(len(diag).bit_length(), []).append(k)
    for level, members in classes.items():
        rows = (1 << level) - 1
        shape = (len(members), rows)
        a, b, c = np.zeros(shape), np.ones(shape), np.zeros(shape)
        d = np.zeros((*shape, systems[members[0]][3].shape[1]))
        for row, k in enumerate(members):
            lower, diag, upper, rhs = systems[k]
            n = len(diag)
            a[row, 1:n], b[row, :n], c[row, :n - 1], d[row, :n] = (lower[1:], diag,
                                                                   upper[:-1], rhs)
        z = _reduce(a, b, c, d)
        for row, k in enumerate(members):
            solved[k] = z[row, :len(systems[k][1])]
    return solved


def _reduce(a: FloatArray, b: FloatArray, c: FloatArray, d: FloatArray) -> FloatArray:
    """Cyclic reduction of systems of 2^L − 1 rows each: a, b, c of shape (systems, rows), d
    (systems, rows, m). Each step eliminates the even-indexed unknowns from the odd-indexed
    rows, the half-size systems are solved the same way, and the even unknowns follow from
    their own rows (sums in place: the same operations, fewer temporaries)."""
    if a.shape[1] == 1:
        alone: FloatArray = d / b[:, :, None]
        return alone
    alpha = -a[:, 1::2] / b[:, 0:-1:2]
    gamma = -c[:, 1::2] / b[:, 2::2]
    diag = alpha * c[:, 0:-1:2]
    diag += b[:, 1::2]
    diag += gamma * a[:, 2::2]
    rhs = alpha[:, :, None] * d[:, 0:-1:2]
    rhs += d[:, 1::2]
    rhs += gamma[:, :, None] * d[:, 2::2]
    odd = _reduce(alpha * a[:, 0:-1:2], diag, gamma * c[:, 2::2], rhs)
    even = d[:, 0::2].copy()  # d − a z_{i−1} − c z_{i+1}; z is 0 beyond either end
    even[:, 1:] -= a[:, 2::2, None] * odd
    even[:, :-1] -= c[:, 0:-1:2, None] * odd
    even /= b[:, 0::2, None]
    z = np.empty_like(d)
    z[:, 0::2], z[:, 1::2] = even, odd
    return z
