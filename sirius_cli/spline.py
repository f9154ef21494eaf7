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
"""

from __future__ import annotations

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
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    n = len(x)
    if n < 2 or y.ndim not in (1, 2) or len(y) != n:
        raise ValueError("a spline needs two or more knots and one value at each")
    h = np.diff(x)
    if not np.all(h > 0.0):
        raise ValueError("spline knots must be strictly increasing")
    if y.ndim == 2:
        table = _coefficients(x, h[:, None], y)
        return np.ascontiguousarray(np.moveaxis(table, 2, 0))
    return _coefficients(x, h, y)


def _coefficients(x: FloatArray, h: FloatArray, y: FloatArray) -> FloatArray:
    """The coefficient table, h shaped to broadcast against y's rows."""
    m = np.diff(y, axis=0) / h
    s = _slopes(x, h, m)
    t = (s[:-1] + s[1:] - 2.0 * m) / h
    return np.stack((t / h, (m - s[:-1]) / h - t, s[:-1], y[:-1]), axis=1)


def _slopes(x: FloatArray, h: FloatArray, m: FloatArray) -> FloatArray:
    """y'(x_i) of the not-a-knot spline (h: the intervals, shaped to broadcast over m)."""
    n = len(x)
    if n == 2:
        return np.stack((m[0], m[0]))
    if n == 3:  # not-a-knot at both ends: the parabola through the three points
        return _parabola_slopes(h, m)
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
    # The end rows are not diagonally dominant (|upper[0]| > |diag[0]|): fold each into its
    # neighbour, which leaves rows 1 … n−2 dominant, solve those, and recover the ends.
    f0 = lower[1] / diag[0]
    diag[1] -= f0 * upper[0]
    rhs[1] -= f0 * rhs[0]
    f1 = upper[-2] / diag[-1]
    diag[-2] -= f1 * lower[-1]
    rhs[-2] -= f1 * rhs[-1]
    inner = solve_tridiagonal(lower[1:-1], diag[1:-1], upper[1:-1], rhs[1:-1])
    first = (rhs[0] - upper[0] * inner[0]) / diag[0]
    last = (rhs[-1] - lower[-1] * inner[-1]) / diag[-1]
    return np.concatenate((first[None], inner, last[None]))


def _parabola_slopes(h: FloatArray, m: FloatArray) -> FloatArray:
    """Slopes at three knots of the parabola through them (each column of m on its own)."""
    hv = h.reshape(-1)
    a = np.array([[1.0, 1.0, 0.0], [hv[1], 2.0 * (hv[0] + hv[1]), hv[0]], [0.0, 1.0, 1.0]])
    if m.ndim == 2:
        return np.stack([_parabola_slopes(hv, m[:, col]) for col in range(m.shape[1])], axis=1)
    b = np.array([2.0 * m[0], 3.0 * (hv[0] * m[1] + hv[1] * m[0]), 2.0 * m[1]])
    slopes: FloatArray = np.linalg.solve(a, b)
    return slopes


def solve_tridiagonal(lower: FloatArray, diag: FloatArray, upper: FloatArray,
                      rhs: FloatArray) -> FloatArray:
    """Solve ``lower_i z_{i−1} + diag_i z_i + upper_i z_{i+1} = rhs_i`` by cyclic reduction.

    Stable for diagonally dominant systems; ``lower[0]`` and ``upper[-1]`` are ignored.
    ``rhs`` of shape (n,), or (n, m) for m right-hand sides at once. O(n) work in O(log n)
    vectorised steps: each step eliminates the even-indexed unknowns from the odd-indexed
    rows, the half-size system is solved the same way, and the even unknowns follow from
    their own rows.
    """
    n = len(diag)
    col = (slice(None),) + (None,) * (rhs.ndim - 1)  # a coefficient against rhs's rows
    if n == 1:
        solved: FloatArray = rhs / diag[col]
        return solved
    a = np.concatenate(([0.0], lower[1:]))
    c = np.concatenate((upper[:-1], [0.0]))
    b, d = diag, rhs
    if n % 2 == 0:  # an identity row makes n odd, so every odd row has two even neighbours
        a, b, c = (np.append(v, fill) for v, fill in ((a, 0.0), (b, 1.0), (c, 0.0)))
        d = np.concatenate((d, np.zeros((1, *d.shape[1:]))))
    alpha = -a[1::2] / b[0:-1:2]
    gamma = -c[1::2] / b[2::2]
    odd = solve_tridiagonal(
        alpha * a[0:-1:2],
        b[1::2] + alpha * c[0:-1:2] + gamma * a[2::2],
        gamma * c[2::2],
        d[1::2] + alpha[col] * d[0:-1:2] + gamma[col] * d[2::2],
    )
    zero = np.zeros((1, *d.shape[1:]))
    around = np.concatenate((zero, odd, zero))
    even = (d[0::2] - a[0::2][col] * around[:-1] - c[0::2][col] * around[1:]) / b[0::2][col]
    z = np.empty((len(b), *d.shape[1:]))
    z[0::2], z[1::2] = even, odd
    return z[:n]
