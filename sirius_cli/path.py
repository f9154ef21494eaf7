"""The path model: from decimated encoder samples to pieces q_des(r), u_des(r) (docs/design.md §5).

A recording is a list of kept encoder pairs (N_R, N_L). With wheel radius R, half-track d and
c counts per wheel radian, the wheel angles are θ = N / c, and the paper's input profiles are
(section 3, the matrix D; section 6: "their index plays the role of r")

    ν_des(r) = R/2 (θ_R'(r) + θ_L'(r)),      ω_des(r) = R/(2d) (θ_R'(r) − θ_L'(r)),
    φ_des(r) = φ_0 + R/(2d) (θ_R(r) − θ_L(r)),
    X_des(r) = X_0 + ∫ ν_des cos φ_des dr,   Y_des(r) = Y_0 + ∫ ν_des sin φ_des dr,

where r is the sample's position within a piece, made continuous by C² cubic splines of
s(r) = R/2 (θ_R + θ_L) (the arc travelled by P_o) and p(r) = R/(2d)(θ_R − θ_L). Note the
units: ν_des is in metres *per unit r* and ω_des in radians per unit r; the controller only
uses their ratio and the sign of ṙ, so the parametrisation does not matter (paper eq. 8).

**Knots.** The paper lets "their index play the role of r". The Δ_max rule keeps samples at
a nearly constant wheel-space distance √Δ_max, so the index is, in effect, the arc length of
the curve (θ_R, θ_L) — except at the last interval of a piece, which ends wherever the chair
stopped and is usually shorter. With r = index, a not-a-knot spline overshoots there and
makes ν_des change sign inside the interval: a spurious fixed point. So the knots are the
chord lengths in wheel space, ‖(Δθ_R, Δθ_L)‖, scaled so the median interval is 1: r equals
the sample index wherever the decimator kept evenly spaced samples, and the short intervals
stay short. ``Piece.knots`` gives r at each sample.

X and Y are integrated with 3-point Gauss–Legendre quadrature on ``SUB`` sub-intervals of
every sample interval and interpolated between the sub-nodes by cubic Hermite polynomials
that use the exact derivatives ν cos φ, ν sin φ.

Pieces end at fixed points (u_des = 0 at a labelled stop, paper section 4 and Fig. 5): the
path is split at every labelled stop and at every zero-length interval (both wheels still),
and consecutive pieces share their fixed point. Past either end a piece is prolonged by a
constant-curvature continuation: u_des held at its end value, u_des' = 0.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from itertools import pairwise
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from sirius_cli import elementwise as ew
from sirius_cli.config import RobotGeometry
from sirius_cli.elementwise import R
from sirius_cli.errors import BadInputError
from sirius_cli.kinematics import arc_step, body_speeds
from sirius_cli.odometry import windowed_speeds
from sirius_cli.records import EncoderSample
from sirius_cli.samples import SampleColumns
from sirius_cli.spline import not_a_knot_tables

FloatArray = NDArray[np.float64]
Pose = tuple[float, float, float]

Samples = SampleColumns | Sequence[EncoderSample]
"""What :func:`build_path` takes: a recording's columns, or records."""

SUB = 4
"""Sub-intervals per sample interval for the X, Y quadrature and Hermite interpolation."""

_GAUSS_X = np.array([-0.7745966692414834, 0.0, 0.7745966692414834])
_GAUSS_W = np.array([0.5555555555555557, 0.8888888888888888, 0.5555555555555557])
"""3-point Gauss–Legendre nodes and weights on [−1, 1]: ``numpy.polynomial.legendre.leggauss(3)``
to the last bit (tests compare), without importing ``numpy.polynomial``."""


class PathPoint(NamedTuple):
    """The desired path at one parameter value r.

    ``x, y, phi``: q_des(r) in m, m, rad. ``nu, omega``: u_des(r) in m and rad per unit r.
    ``dnu, domega``: their derivatives with respect to r.
    """

    x: float
    y: float
    phi: float
    nu: float
    omega: float
    dnu: float
    domega: float


class PathArrays(NamedTuple):
    """:class:`PathPoint` fields for many r at once, each an array of the shape of r."""

    x: FloatArray
    y: FloatArray
    phi: FloatArray
    nu: FloatArray
    omega: FloatArray
    dnu: FloatArray
    domega: FloatArray


class InputArrays(NamedTuple):
    """u_des and its derivative for many r at once: the input fields of :class:`PathArrays`."""

    nu: FloatArray
    omega: FloatArray
    dnu: FloatArray
    domega: FloatArray


class Splines(NamedTuple):
    """A piece's knots r and its splines s(r), p(r): cubic coefficients (rows, highest
    power first) of each interval (columns), shape (2, 4, n − 1) — scipy's not-a-knot
    ``CubicSpline``, without importing scipy."""

    knots: FloatArray
    tables: FloatArray


def piece_splines(pieces: Sequence[tuple[FloatArray, FloatArray]],
                  geometry: RobotGeometry) -> list[Splines]:
    """The :class:`Splines` of pieces given by their wheel angles (θ_R, θ_L), rad: the
    knots of :func:`chord_knots` and the splines of the arc s and the turn p, from 0 at the
    piece's first sample; all pieces' splines computed together (each the same, to the bit,
    as alone: :func:`sirius_cli.spline.not_a_knot_tables`)."""
    radius, half = geometry.wheel_radius, geometry.half_track
    knots, values = [], []
    for right, left in pieces:
        knots.append(chord_knots(right, left))
        arc, turn = body_speeds(right, left, radius, half)
        values.append(np.column_stack((arc - arc[0], turn - turn[0])))
    return [Splines(r, t) for r, t in zip(knots, not_a_knot_tables(knots, values),
                                          strict=True)]


def _cubic(a: R, b: R, c: R, d: R, u: R) -> tuple[R, R, R]:
    """Value, first and second derivative of the cubic a u³ + b u² + c u + d at u."""
    value = ((a * u + b) * u + c) * u + d
    first, second = _cubic_rates(a, b, c, u)
    return value, first, second


def _cubic_rates(a: R, b: R, c: R, u: R) -> tuple[R, R]:
    """First and second derivative of the cubic a u³ + b u² + c u + d at u."""
    return (3.0 * a * u + 2.0 * b) * u + c, 6.0 * a * u + 2.0 * b


def _slope_in_place(a: FloatArray, b: FloatArray, c: FloatArray, u: FloatArray) -> FloatArray:
    """The first derivative of :func:`_cubic_rates` for a grid ``u`` (coefficients broadcast
    against its rows), by the same operations in place: the same values, without the second
    derivative or a temporary per operation."""
    first: FloatArray = (3.0 * a) * u
    first += 2.0 * b
    first *= u
    first += c
    return first


def _rates_in_place(a: FloatArray, b: FloatArray, c: FloatArray,
                    u: FloatArray) -> tuple[FloatArray, FloatArray]:
    """:func:`_cubic_rates` for a grid ``u``, in place (the same values)."""
    second: FloatArray = (6.0 * a) * u
    second += 2.0 * b
    return _slope_in_place(a, b, c, u), second


def _hermite_basis(u: R) -> tuple[R, R, R, R]:
    """The cubic Hermite basis on [0, 1] at u: weights of p0, m0, p1, m1."""
    u2 = u * u
    u3 = u2 * u
    return 2 * u3 - 3 * u2 + 1, u3 - 2 * u2 + u, -2 * u3 + 3 * u2, u3 - u2


def _hermite(p0: R, p1: R, m0: R, m1: R, u: R) -> R:
    """Cubic Hermite interpolation on [0, 1] with end values p and end slopes m (per unit u)."""
    return _hermite_at(_hermite_basis(u), p0, p1, m0, m1)


def _hermite_at(basis: tuple[R, R, R, R], p0: R, p1: R, m0: R, m1: R) -> R:
    """Cubic Hermite interpolation with a basis from :func:`_hermite_basis`."""
    h00, h10, h01, h11 = basis
    return h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1


def _sub_interval(u: R, width: R) -> tuple[R, R]:
    """The Hermite sub-interval k ∈ [0, SUB) of local coordinate u in an interval of
    ``width``, and the coordinate v ∈ [0, 1] within it (as floats)."""
    q = u / (width / SUB)
    k = ew.minimum(ew.floor(q), float(SUB - 1))
    return k, q - k


def _evaluate(
    s: tuple[R, R, R, R],
    p: tuple[R, R, R, R],
    xy: tuple[R, ...] | FloatArray,
    phi0: R,
    u: R,
    width: R,
    v: R,
) -> tuple[R, R, R, R, R, R, R]:
    """(x, y, φ, ν, ω, ν', ω') at local coordinate u of an interval of ``width``.

    ``s``, ``p``: the interval's cubic coefficients of s(r) and p(r); ``xy``: the Hermite
    end rows (X, Y, X', Y') of the sub-interval holding u, eight values — or, for many
    points, those rows as an (8, n) array, whose X and Y rows are interpolated together
    (the same operations on a (2, n) pair); ``v`` the coordinate within it. Floats (one
    point) or arrays (many points) alike.
    """
    nu, dnu = _cubic_rates(s[0], s[1], s[2], u)
    turn, omega, domega = _cubic(*p, u)
    h = width / SUB
    basis = _hermite_basis(v)
    if isinstance(xy, np.ndarray):  # many points: then u, v and width are arrays too
        h00, h10, h01, h11 = (ew.as_array(b) for b in basis)
        step = ew.as_array(h)
        pair = _hermite_at((h00, h10, h01, h11), xy[0:2], xy[4:6], step * xy[2:4],
                           step * xy[6:8])
        x_row: R = pair[0]
        y_row: R = pair[1]
        return x_row, y_row, phi0 + turn, nu, omega, dnu, domega
    x = _hermite_at(basis, xy[0], xy[4], h * xy[2], h * xy[6])
    y = _hermite_at(basis, xy[1], xy[5], h * xy[3], h * xy[7])
    return x, y, phi0 + turn, nu, omega, dnu, domega


def _at(columns: FloatArray, i: NDArray[np.intp]
        ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """The four rows of a coefficient table laid out one column per interval (shape (4,
    n − 1): a, b, c, d) at intervals ``i``, each gathered into an array of its own."""
    picked = np.take(columns, i, axis=1)
    return picked[0], picked[1], picked[2], picked[3]


def _columns(
    table: FloatArray, rows: NDArray[np.intp]
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """The four columns of a table (X, Y, X', Y') at ``rows``, each
    gathered into an array of its own (contiguous: the arithmetic on them runs faster than
    on the strided columns of ``table[rows]``). The rows are gathered first, then turned:
    ``np.take`` along the columns of ``table.T`` would first copy the whole table into
    that order (for one row, 0.15 ms of a piece of an hour's recording)."""
    picked = np.ascontiguousarray(np.moveaxis(np.take(table, rows, axis=0), -1, 0))
    return picked[0], picked[1], picked[2], picked[3]


def _velocity(nu: FloatArray, phi: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(X', Y') = ν (cos φ, sin φ) (eq. 1 along the path): the cosine and the sine, each a
    real ufunc over a contiguous array (the complex exponential gives the same bits, but
    casts φ to complex through a buffer and leaves strided halves: 40 % slower here),
    each multiplied by ν in place."""
    vx, vy = np.cos(phi), np.sin(phi)
    vx *= nu
    vy *= nu
    return vx, vy


def median(values: FloatArray) -> float:
    """``np.median`` of a 1-D array of finite numbers, the same value (the mean of the two
    middle ones for an even count), without the import of ``numpy.ma`` that ``np.median``
    makes on first use (10 ms of every ``sirius check``)."""
    n = len(values)
    if n == 0:
        return math.nan
    half = n // 2
    if n % 2:
        return float(np.partition(values, half)[half])
    part = np.partition(values, (half - 1, half))
    return float((part[half - 1] + part[half]) / 2.0)


def _by_interval(grid: FloatArray) -> FloatArray:
    """A grid laid out interval last (…, n − 1) as rows in interval order, each row the
    interval's points in order: shape (points, …) → (n − 1, points), C-contiguous."""
    flat = grid.reshape(-1, grid.shape[-1])
    return np.ascontiguousarray(flat.T)


def _end_to_end(grid: FloatArray, last: float) -> FloatArray:
    """The points of an interval-last grid in r order, interval by interval, and then
    the value at the last knot: the 1-D arrays of :meth:`Piece.dense` (turned straight
    into place: one copy, not two)."""
    flat = grid.reshape(-1, grid.shape[-1])
    out = np.empty(flat.size + 1)
    out[:-1].reshape(flat.shape[1], flat.shape[0])[...] = flat.T
    out[-1] = last
    return out


def _prolong_arrays(values: tuple[FloatArray, ...], beyond: FloatArray) -> PathArrays:
    """The constant-curvature continuation ``beyond`` units of r past the evaluated ends."""
    x, y, phi, nu, omega, dnu, domega = values
    outside = beyond != 0.0
    if np.any(outside):
        x, y, phi = arc_step(x, y, phi, nu * beyond, omega * beyond)
        dnu = np.where(outside, 0.0, dnu)
        domega = np.where(outside, 0.0, domega)
    return PathArrays(x, y, phi, nu, omega, dnu, domega)


@dataclass(frozen=True, eq=False)
class Piece:
    """One piece of the path between two fixed points, parametrised by r ∈ [0, r_max].

    Build pieces with :func:`build_path`; the constructor takes the samples of one piece.

    Parameters
    ----------
    index
        Position of the piece in the recording (driving order), from 0.
    first_sample
        Index, in the recording's samples, of the sample at r = 0.
    t
        Sample times, s.
    theta_right, theta_left
        Wheel angles at the samples, rad, counted from the recording's first sample.
    geometry
        The robot's wheel radius and half-track.
    start_pose
        q_des(0): the pose at the piece's first sample (m, m, rad); its φ must equal
        φ_0 + R/(2d)(θ_R(0) − θ_L(0)) for the heading of the whole recording.
    sample_indices
        Index in the recording of each sample given; default ``first_sample`` onwards.
    splines
        The piece's :func:`piece_splines`, when :func:`build_path` computed them for all
        pieces at once; by default computed here (the same values).
    """

    index: int
    first_sample: int
    t: FloatArray
    theta_right: FloatArray
    theta_left: FloatArray
    geometry: RobotGeometry
    start_pose: Pose
    sample_indices: tuple[int, ...] = ()
    splines: Splines | None = field(default=None, repr=False)
    knots: FloatArray = field(init=False, repr=False)
    _widths: FloatArray = field(init=False, repr=False)
    _knot_list: list[float] = field(init=False, repr=False)
    _s: FloatArray = field(init=False, repr=False)
    _p: FloatArray = field(init=False, repr=False)
    _s_cols: FloatArray = field(init=False, repr=False)
    _p_cols: FloatArray = field(init=False, repr=False)
    _phi0: float = field(init=False, repr=False)
    _xy_nodes: FloatArray = field(init=False, repr=False)
    _nodes_in_columns: bool = field(init=False, repr=False)

    def __post_init__(self) -> None:
        n = len(self.t)
        if n < 2:
            raise BadInputError(f"piece {self.index} has {n} sample(s); a piece needs two")
        if not self.sample_indices:
            object.__setattr__(self, "sample_indices", tuple(range(self.first_sample,
                                                                   self.first_sample + n)))
        splines = self.splines
        if splines is None:
            (splines,) = piece_splines([(self.theta_right, self.theta_left)], self.geometry)
            object.__setattr__(self, "splines", splines)
        r, tables = splines
        object.__setattr__(self, "knots", r)
        object.__setattr__(self, "_widths", np.diff(r))  # each sample interval's width in r
        object.__setattr__(self, "_knot_list", r.tolist())
        object.__setattr__(self, "_s_cols", tables[0])  # (4, n − 1)
        object.__setattr__(self, "_p_cols", tables[1])
        object.__setattr__(self, "_s", tables[0].T)  # (n − 1, 4): a row per interval
        object.__setattr__(self, "_p", tables[1].T)
        object.__setattr__(self, "_phi0", float(self.start_pose[2]))
        object.__setattr__(self, "_xy_nodes", self._integrate_xy())

    # -- construction helpers ---------------------------------------------------------------

    def _interval(self, r: FloatArray) -> tuple[NDArray[np.intp], FloatArray]:
        """Interval index and local coordinate u = r − knot of each r (vectorised)."""
        i = np.clip(np.searchsorted(self.knots, r, side="right") - 1, 0, len(self._widths) - 1)
        return i, r - self.knots[i]

    def _body(self, r: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(φ_des, ν_des) at r inside the piece (r ∈ [0, r_max])."""
        i, u = self._interval(r)
        _, nu, _ = _cubic(*_at(self._s_cols, i), u)
        p, _, _ = _cubic(*_at(self._p_cols, i), u)
        return self._phi0 + p, nu

    def _in_columns(self, grid: FloatArray) -> bool:
        """Whether column i of ``grid`` — shape (…, n − 1), the interval last, increasing
        through the leading axes in order — lies in interval i (knot i ≤ r < knot i + 1,
        the last interval holding its end): the interval of every r is its column, as
        :meth:`_interval` would find it."""
        flat = grid.reshape(-1, grid.shape[-1])
        knots = self.knots
        return bool(np.all(flat[0] >= knots[:-1]) and np.all(flat[-1, :-1] < knots[1:-1])
                    and flat[-1, -1] <= knots[-1])

    def _body_columns(self, grid: FloatArray) -> tuple[FloatArray, FloatArray]:
        """:meth:`_body` of a grid laid out one column per sample interval (the same values,
        without searching for the intervals); ``grid`` must pass :meth:`_in_columns`.

        Interval-last, each interval's coefficient broadcasts along the rows of the grid,
        whose long contiguous rows numpy runs through fast (one interval per row, with a
        few points each, costs three times as much)."""
        return self._body_of(grid - self.knots[:-1], self._s_cols, self._p_cols)

    def _body_of(self, u: FloatArray, s: FloatArray, p: FloatArray
                 ) -> tuple[FloatArray, FloatArray]:
        """(φ_des, ν_des) at local coordinates ``u`` of intervals with the coefficient
        columns ``s``, ``p`` (shape (4, …), broadcasting against u)."""
        nu = _slope_in_place(s[0], s[1], s[2], u)
        phi = p[0] * u  # φ_0 + ((a u + b) u + c) u + d, in place (the same operations)
        phi += p[1]
        phi *= u
        phi += p[2]
        phi *= u
        phi += p[3]
        phi += self._phi0
        return phi, nu

    def _speed_columns(self, u: FloatArray) -> FloatArray:
        """ν_des at the local coordinates ``u`` of a grid laid out as in
        :meth:`_body_columns` (the same values as :meth:`_body`'s)."""
        s = self._s_cols
        return _slope_in_place(s[0], s[1], s[2], u)

    def _grid(self, steps: int) -> FloatArray:
        """``steps`` equal sub-steps of every sample interval, interval last: shape
        (steps, n − 1), the intervals' first knots in row 0."""
        h = self._widths / steps
        grid: FloatArray = self.knots[:-1] + h * np.arange(steps)[:, None]
        return grid

    def _subdivide(self, steps: int) -> tuple[FloatArray, FloatArray]:
        """``steps`` equal sub-steps of every sample interval: the (steps(n−1)+1) nodes, and
        the spacing of each sub-step."""
        h = self._widths / steps
        return _end_to_end(self._grid(steps), self.knots[-1]), np.repeat(h, steps)

    def _integrate_xy(self) -> FloatArray:
        """(X, Y) at every sub-node, shape (SUB(n−1)+1, 2); X' = ν cos φ and Y' there are
        left to :attr:`_xy` (``sirius check`` needs poses only: of a few points, of the
        pieces' ends)."""
        grid = self._grid(SUB)
        h = self._widths / SUB
        mids = grid[:, None, :] + (0.5 * h) * (1.0 + _GAUSS_X)[:, None]  # (SUB, 3, n − 1)
        if self._in_columns(mids):  # always, but for knots at the rounding scale
            phi, nu = self._body_columns(mids)
        else:
            phi, nu = self._body(mids)
        vx, vy = _velocity(nu, phi)
        weight = 0.5 * np.repeat(h, SUB)
        dx = _by_interval(vx).reshape(-1, 3) @ _GAUSS_W * weight
        dy = _by_interval(vy).reshape(-1, 3) @ _GAUSS_W * weight
        object.__setattr__(self, "_nodes_in_columns", self._in_columns(grid))
        x0, y0, _ = self.start_pose
        table = np.empty((grid.size + 1, 2))
        table[:, 0] = x0 + np.concatenate(([0.0], np.cumsum(dx)))
        table[:, 1] = y0 + np.concatenate(([0.0], np.cumsum(dy)))
        return table

    @cached_property
    def _xy(self) -> FloatArray:
        """The table of (X, Y, X', Y') at every sub-node, shape (SUB(n−1)+1, 4): the
        Hermite end rows of every sub-interval (X' = ν cos φ, Y' = ν sin φ, eq. 1)."""
        grid = self._grid(SUB)
        phi_e, nu_e = self._body(self.knots[-1:])
        if self._nodes_in_columns:
            phi_g, nu_g = self._body_columns(grid)
            phi_n, nu_n = _end_to_end(phi_g, phi_e[0]), _end_to_end(nu_g, nu_e[0])
        else:
            phi_n, nu_n = self._body(_end_to_end(grid, self.knots[-1]))
        table = np.empty((len(phi_n), 4))
        table[:, :2] = self._xy_nodes
        table[:, 2], table[:, 3] = _velocity(nu_n, phi_n)
        return table

    def _xy_rows(self, j: int) -> list[float]:
        """Rows j and j + 1 of :attr:`_xy`, as eight floats (the same values), without
        the whole table's X', Y' when it has not been needed yet: those of the two
        sub-nodes alone, by the same operations."""
        if "_xy" in self.__dict__:
            rows: list[float] = self._xy[j : j + 2].ravel().tolist()
            return rows
        nodes = np.array([j, j + 1], dtype=np.intp)
        last = SUB * len(self._widths)  # the last knot's node: in the last interval
        i, k = np.minimum(nodes // SUB, len(self._widths) - 1), nodes % SUB
        r = np.where(nodes < last, self.knots[i] + (self._widths[i] / SUB) * k, self.knots[-1])
        if self._nodes_in_columns:
            phi, nu = self._body_of(r - self.knots[i], self._s_cols[:, i], self._p_cols[:, i])
        else:
            phi, nu = self._body(r)
        vx, vy = _velocity(nu, phi)
        xy = self._xy_nodes[j : j + 2]
        return [float(xy[0, 0]), float(xy[0, 1]), float(vx[0]), float(vy[0]),
                float(xy[1, 0]), float(xy[1, 1]), float(vx[1]), float(vy[1])]

    # -- public API ---------------------------------------------------------------------------

    @property
    def r_max(self) -> float:
        """Largest r of the piece (at its last sample); r = 0 is its first."""
        return self._knot_list[-1]

    @property
    def n_samples(self) -> int:
        """Number of samples (knots) the piece is built on."""
        return len(self.t)

    @property
    def last_sample(self) -> int:
        """Index, in the recording's samples, of the piece's last sample (its end)."""
        return self.sample_indices[-1]

    @property
    def duration(self) -> float:
        """Time the user took to drive the piece, s."""
        return float(self.t[-1] - self.t[0])

    @cached_property
    def length(self) -> float:
        """Distance travelled by P_o along the piece, m: ∫ |ν_des| dr."""
        h = self._widths
        mids = self.knots[:-1] + 0.5 * h * (1.0 + _GAUSS_X)[:, None]  # (3, n − 1)
        if self._in_columns(mids):
            nu = self._speed_columns(mids - self.knots[:-1])
        else:
            _, nu = self._body(mids)
        return float(np.sum(np.abs(_by_interval(nu)) @ _GAUSS_W * (0.5 * h)))

    @cached_property
    def xy_rate(self) -> float:
        """An upper bound of |d(X, Y)/dr| over the piece and its prolongations, m per unit r.

        On each Hermite sub-interval of width h the derivative of (X, Y) is a quadratic
        Bézier curve in the local coordinate, with control points (per unit r) the end
        slopes m₀, m₁ and 3 (p₁ − p₀)/h − m₀ − m₁, so its norm is at most theirs (the convex
        hull); the prolongations move at the end slopes. Two path points r apart are thus at
        most ``xy_rate`` |Δr| apart in the plane (the carrot search relies on it,
        :func:`sirius_cli.peers.carrot_rows`)."""
        table = self._xy
        h = np.repeat(self._widths / SUB, SUB)[:, None]
        slopes = table[:, 2:]
        middle = 3.0 * (table[1:, :2] - table[:-1, :2]) / h - slopes[:-1] - slopes[1:]
        return float(max(np.hypot(slopes[:, 0], slopes[:, 1]).max(),
                         np.hypot(middle[:, 0], middle[:, 1]).max()))

    @property
    def end_pose(self) -> Pose:
        """q_des(r_max), m, m, rad."""
        return self.pose(self.r_max)

    def pose(self, r: float) -> Pose:
        """q_des(r) = (X, Y, φ) in m, m, rad."""
        point = self.point(r)
        return point.x, point.y, point.phi

    def point(self, r: float) -> PathPoint:
        """The desired pose, inputs and input derivatives at a scalar r (fast path)."""
        if r < 0.0:
            return self._prolong(0.0, r)
        if r > self.r_max:
            return self._prolong(self.r_max, r - self.r_max)
        knots = self._knot_list
        i = min(max(bisect_right(knots, r) - 1, 0), len(knots) - 2)
        u = r - knots[i]
        width = knots[i + 1] - knots[i]
        k, v = _sub_interval(u, width)
        j = i * SUB + int(k)
        xy = self._xy_rows(j)
        s, p = self._s[i].tolist(), self._p[i].tolist()
        return PathPoint(*_evaluate((s[0], s[1], s[2], s[3]), (p[0], p[1], p[2], p[3]),
                                    tuple(xy), self._phi0, u, width, v))

    def _prolong(self, r_end: float, beyond: float) -> PathPoint:
        """Constant-curvature continuation ``beyond`` units of r past the end at ``r_end``."""
        end = self.point(r_end)
        x, y, phi = arc_step(end.x, end.y, end.phi, end.nu * beyond, end.omega * beyond)
        return PathPoint(x, y, phi, end.nu, end.omega, 0.0, 0.0)

    def points(self, r: FloatArray | Sequence[float]) -> PathArrays:
        """:meth:`point` for an array of r, vectorised; same values."""
        r = np.asarray(r, dtype=np.float64)
        inside = np.clip(r, 0.0, self.r_max)
        i, u = self._interval(inside)
        width = self.knots[i + 1] - self.knots[i]
        k, v = _sub_interval(u, width)
        j = i * SUB + k.astype(np.intp)
        xy = (*_columns(self._xy, j), *_columns(self._xy, j + 1))
        values = _evaluate(_at(self._s_cols, i), _at(self._p_cols, i),
                           xy, np.full_like(u, self._phi0), u, width, v)
        return _prolong_arrays(values, r - inside)

    def poses(self, r: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(X, Y, φ) of :meth:`points` for r in [0, r_max] (the same values), without the
        inputs: what drawing the path needs (:func:`sirius_cli.foxglove.path_poses`)."""
        r = np.asarray(r, dtype=np.float64)
        if r.size and not (r.min() >= 0.0 and r.max() <= self.r_max):
            fallback = self.points(r)
            return fallback.x, fallback.y, fallback.phi
        i, u = self._interval(r)
        width = self.knots[i + 1] - self.knots[i]
        k, v = _sub_interval(u, width)
        j = i * SUB + k.astype(np.intp)
        x0, y0, dx0, dy0 = _columns(self._xy, j)
        x1, y1, dx1, dy1 = _columns(self._xy, j + 1)
        a, b, c, d = _at(self._p_cols, i)
        h = width / SUB
        basis = _hermite_basis(v)
        return (_hermite_at(basis, x0, x1, h * dx0, h * dx1),
                _hermite_at(basis, y0, y1, h * dy0, h * dy1),
                self._phi0 + (((a * u + b) * u + c) * u + d))

    def dense(self, per_sample: int = 8) -> tuple[FloatArray, PathArrays]:
        """``per_sample`` equal steps in every sample interval (every knot is on the grid).

        The values of :meth:`points` on that grid; each interval's coefficients are taken
        by its column of the grid instead of searched for and gathered point by point.
        """
        grid = self._grid(max(int(per_sample), 1))
        r = _end_to_end(grid, self.knots[-1])
        if not self._in_columns(grid):
            return r, self.points(r)
        u = grid - self.knots[:-1]
        k, v = _sub_interval(u, self._widths)
        j = np.arange(0, SUB * grid.shape[1], SUB) + k.astype(np.intp)
        xy_t = np.ascontiguousarray(self._xy.T)
        ends = np.take(xy_t, j, axis=1), np.take(xy_t, j + 1, axis=1)
        values = _evaluate(tuple(self._s_cols), tuple(self._p_cols), (*ends[0], *ends[1]),
                           self._phi0, u, self._widths, v)
        last = self.points(self.knots[-1:])
        return r, PathArrays(*(_end_to_end(g, float(e[0]))
                               for g, e in zip(values, last, strict=True)))

    def dense_inputs(self, per_sample: int = 8) -> tuple[FloatArray, InputArrays]:
        """:meth:`dense`'s grid and the inputs on it (the same values), without the poses:
        what the curvature bounds need (:mod:`sirius_cli.bound`), at a third of the work."""
        grid = self._grid(max(int(per_sample), 1))
        r = _end_to_end(grid, self.knots[-1])
        if not self._in_columns(grid):
            p = self.points(r)
            return r, InputArrays(p.nu, p.omega, p.dnu, p.domega)
        u = grid - self.knots[:-1]
        s, p_ = self._s_cols, self._p_cols
        nu, dnu = _rates_in_place(s[0], s[1], s[2], u)
        omega, domega = _rates_in_place(p_[0], p_[1], p_[2], u)
        i, u_end = self._interval(self.knots[-1:])
        nu_end, dnu_end = _cubic_rates(*_at(self._s_cols, i)[:3], u_end)
        omega_end, domega_end = _cubic_rates(*_at(self._p_cols, i)[:3], u_end)
        return r, InputArrays(*(_end_to_end(g, float(e[0])) for g, e in (
            (nu, nu_end), (omega, omega_end), (dnu, dnu_end), (domega, domega_end))))

    def times(self, r: FloatArray | Sequence[float]) -> FloatArray:
        """Recording time at parameter r, s (linear between samples)."""
        return np.interp(np.asarray(r, dtype=np.float64), self.knots, self.t)

    def sample_index(self, r: float) -> int:
        """Index, in the recording's samples, of the sample nearest to parameter r."""
        k = int(np.argmin(np.abs(self.knots - min(max(r, 0.0), self.r_max))))
        return self.sample_indices[k]

    def r_at_sample(self, index: int) -> float:
        """Parameter r at the recording's sample ``index`` (between first and last sample);
        a sample left out of the knots (see :func:`trim_short_ends`) is interpolated."""
        return float(np.interp(index, self.sample_indices, self.knots))


def chord_knots(theta_right: FloatArray, theta_left: FloatArray) -> FloatArray:
    """r at each sample: wheel-space chord lengths, scaled so the median interval is 1.

    Intervals of zero length cannot occur inside a piece (they split pieces).
    """
    chords = np.hypot(np.diff(theta_right), np.diff(theta_left))
    scale = median(chords)
    return np.concatenate(([0.0], np.cumsum(chords / scale)))


@dataclass(frozen=True, eq=False)
class StackedGrids:
    """Several increasing grids end to end, to find many (grid, x) intervals at once.

    :meth:`interval` gives, for each x, the i of its own grid with grid[i] ≤ x < grid[i+1]
    (clipped to the grid's first and last interval) — what :func:`bisect.bisect_right` − 1
    gives one value — with one search over the stacked grids.

    Parameters
    ----------
    grids
        The grids, numbered 0 … n − 1; each increasing, of two values or more.
    """

    grids: tuple[FloatArray, ...]
    values: FloatArray = field(init=False, repr=False)
    first: NDArray[np.intp] = field(init=False, repr=False)
    last: NDArray[np.intp] = field(init=False, repr=False)
    end: FloatArray = field(init=False, repr=False)
    _keys: FloatArray = field(init=False, repr=False)
    _base: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        ends = np.array([g[-1] - g[0] for g in self.grids])
        base = np.concatenate(([0.0], np.cumsum(ends + 1.0)[:-1]))  # gaps keep grids apart
        sizes = np.array([len(g) for g in self.grids])
        put = object.__setattr__
        put(self, "values", np.concatenate(self.grids))
        put(self, "_keys", np.concatenate([g - g[0] + b for g, b in zip(self.grids, base,
                                                                          strict=True)]))
        put(self, "_base", base - np.array([g[0] for g in self.grids]))
        put(self, "first", np.concatenate(([0], np.cumsum(sizes)[:-1])).astype(np.intp))
        put(self, "last", (sizes - 2).astype(np.intp))
        put(self, "end", np.array([g[-1] for g in self.grids]))

    def near(self, which: NDArray[np.intp], x: FloatArray) -> NDArray[np.intp]:
        """A stacked index within one interval of each x in grid ``which`` (not settled:
        for uses that take any nearby value, such as a bound)."""
        found = np.searchsorted(self._keys, x + self._base[which])
        at: NDArray[np.intp] = np.minimum(np.maximum(found, self.first[which]),
                                          self.first[which] + self.last[which] + 1)
        return at

    def interval(self, which: NDArray[np.intp], x: FloatArray) -> NDArray[np.intp]:
        """The interval of each x in grid ``which`` (an index local to that grid)."""
        first, last = self.first[which], self.last[which]
        found = np.searchsorted(self._keys, x + self._base[which], side="right") - 1
        local = np.minimum(np.maximum(found - first, 0), last)
        # x + base is rounded: settle on the interval bisect gives on the grid itself
        local -= (self.values[first + local] > x) & (local > 0)
        local += (self.values[first + local + 1] <= x) & (local < last)
        found_interval: NDArray[np.intp] = local.astype(np.intp)
        return found_interval

    def interval_of(self, which: int, x: float) -> int:
        """:meth:`interval` of one x in grid ``which`` (an int): bisect on that grid."""
        grid = self.grids[which]
        local = int(np.searchsorted(grid, x, side="right")) - 1
        return min(max(local, 0), len(grid) - 2)


@dataclass(frozen=True, eq=False)
class PieceStack:
    """Several pieces' spline tables stacked, to evaluate many (piece, r) pairs at once.

    The batch engine (:mod:`sirius_cli.fleet`) steps many trials in lock step, each on its
    own piece; :meth:`points` evaluates them in one pass with the same formulas as
    :meth:`Piece.point` (:func:`_evaluate`, and the constant-curvature prolongation).

    Parameters
    ----------
    pieces
        The pieces, numbered 0 … n − 1 in :meth:`points` (e.g. the recovery order).
    """

    pieces: tuple[Piece, ...]
    r_max: FloatArray = field(init=False, repr=False)
    _knots: StackedGrids = field(init=False, repr=False)
    _widths: FloatArray = field(init=False, repr=False)
    _table: FloatArray = field(init=False, repr=False)
    _sub_first: NDArray[np.intp] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        pieces = self.pieces
        put = object.__setattr__
        put(self, "r_max", np.array([p.r_max for p in pieces]))
        put(self, "_knots", StackedGrids(tuple(p.knots for p in pieces)))
        put(self, "_widths", np.concatenate([np.append(np.diff(p.knots), 0.0) for p in pieces]))
        subs = np.array([SUB * (len(p.knots) - 1) for p in pieces])
        put(self, "_sub_first", np.concatenate(([0], np.cumsum(subs)[:-1])).astype(np.intp))
        put(self, "_table", np.ascontiguousarray(np.concatenate([_sub_rows(p) for p in pieces]).T))

    def at(self, piece: NDArray[np.intp]) -> Callable[[FloatArray], PathArrays]:
        """The path of each trial's piece as a function of r (arrays of the shape of
        ``piece``): :meth:`points` with the per-piece lookups done once.

        Successive calls (Newton's iterates) mostly stay in their knot interval and Hermite
        sub-interval: each call looks up, and gathers the table rows of, only the trials
        that left theirs (:class:`_Lookup`)."""
        r_max = self.r_max[piece]
        lookup = _Lookup(self, piece)

        def points(r: FloatArray) -> PathArrays:
            inside = np.minimum(np.maximum(r, 0.0), r_max)
            local, lo, width = lookup.interval(inside)
            u = inside - lo
            k, v = _sub_interval(u, width)
            g = lookup.rows(local * SUB + k.astype(np.intp))
            values = _evaluate((g[0], g[1], g[2], g[3]), (g[4], g[5], g[6], g[7]),
                               g[8:16], g[16], u, width, v)
            return _prolong_arrays(values, r - inside)

        return points

    def points(self, piece: NDArray[np.intp], r: FloatArray) -> PathArrays:
        """The path at r on the given pieces (arrays of one shape): :meth:`Piece.points`."""
        return self.at(piece)(r)


class _Lookup:
    """Where the last r of each trial of :meth:`PieceStack.at` fell: its knot interval
    (local index, start, end and width) and its table row with the row's values; the next
    call updates only the trials whose r left them (the same values as a fresh lookup)."""

    def __init__(self, stack: PieceStack, piece: NDArray[np.intp]) -> None:
        self.stack, self.piece = stack, piece
        grids = stack._knots
        self.first, self.last = grids.first[piece], grids.last[piece]
        self.sub_first = stack._sub_first[piece]
        self.local: NDArray[np.intp] | None = None
        self.lo = self.hi = self.width = np.empty(0)
        self.row: NDArray[np.intp] | None = None
        self.g = np.empty((0, 0))

    def interval(self, inside: FloatArray) -> tuple[NDArray[np.intp], FloatArray, FloatArray]:
        """Each r's knot interval on its piece (``inside`` the piece): local index, start
        knot and width (:meth:`StackedGrids.interval`, then the last interval holds its
        end too)."""
        grids = self.stack._knots
        if self.local is None:
            self.local = grids.interval(self.piece, inside)
            self._knots(slice(None))
            return self.local, self.lo, self.width
        left = np.flatnonzero(~((self.lo <= inside) & (inside < self.hi)))
        if len(left):
            self.local[left] = grids.interval(self.piece[left], inside[left])
            self._knots(left)
        return self.local, self.lo, self.width

    def _knots(self, rows: slice | NDArray[np.intp]) -> None:
        """Start, end (∞ for a piece's last interval) and width of the intervals at rows."""
        assert self.local is not None
        values, local = self.stack._knots.values, self.local[rows]
        knot = self.first[rows] + local
        if isinstance(rows, slice):
            self.lo, self.width = values[knot], self.stack._widths[knot]
            self.hi = np.where(local < self.last, values[knot + 1], np.inf)
            return
        self.lo[rows], self.width[rows] = values[knot], self.stack._widths[knot]
        self.hi[rows] = np.where(local < self.last[rows], values[knot + 1], np.inf)

    def rows(self, sub: NDArray[np.intp]) -> FloatArray:
        """``table[:, row]`` of each trial's Hermite sub-interval ``sub`` (counted from its
        piece's first), gathering only the columns whose row changed since the last call
        (none of the returned path values is a view of them)."""
        table = self.stack._table
        row = self.sub_first + sub
        if self.row is None:
            self.g = np.take(table, row, axis=1)
        else:
            moved = np.flatnonzero(row != self.row)
            if len(moved):
                self.g[:, moved] = table[:, row[moved]]
        self.row = row
        return self.g


def _sub_rows(piece: Piece) -> FloatArray:
    """One row per Hermite sub-interval of a piece: its interval's cubics s and p, the
    sub-interval's two (X, Y, X', Y') ends and φ_0; shape (SUB (n − 1), 17)."""
    xy = piece._xy
    n = len(piece._s)
    return np.column_stack((np.repeat(piece._s, SUB, axis=0), np.repeat(piece._p, SUB, axis=0),
                            xy[:-1], xy[1:], np.full(n * SUB, piece._phi0)))


@dataclass(frozen=True, eq=False)
class PathModel:
    """A recorded path: its pieces in driving order, split at the fixed points."""

    pieces: tuple[Piece, ...]
    geometry: RobotGeometry
    samples: SampleColumns
    start_pose: Pose

    @property
    def end_pose(self) -> Pose:
        """Where the drive ended, and so where recovery starts (m, m, rad)."""
        return self.pieces[-1].end_pose

    @property
    def length(self) -> float:
        """Total distance driven, m."""
        return sum(piece.length for piece in self.pieces)

    def recovery_order(self) -> tuple[Piece, ...]:
        """The pieces in the order replay goes through them (reversed), each with σ = −1."""
        return tuple(reversed(self.pieces))


def piece_bounds(samples: Samples) -> list[tuple[int, int]]:
    """Inclusive (first, last) sample indices of each piece.

    A labelled stop ends one piece and starts the next; a zero-length interval (both counts
    unchanged) separates pieces and belongs to neither. Pieces of one sample are dropped.
    """
    columns = sample_columns(samples)
    right, left = columns.n_right, columns.n_left
    still = (right[1:] == right[:-1]) & (left[1:] == left[:-1])
    bounds: list[tuple[int, int]] = []
    first = 0
    for k in (np.flatnonzero(still | columns.stop[1:]) + 1).tolist():  # where a piece ends
        if still[k - 1]:
            if k - 1 > first:
                bounds.append((first, k - 1))
        else:
            bounds.append((first, k))
        first = k
    if len(columns) - 1 > first:
        bounds.append((first, len(columns) - 1))
    return bounds


NEAR_STOP_SPEED = 0.25
"""rad/s of wheel-space speed ‖(θ̇_R, θ̇_L)‖ (the metric of the knots): a sample interval
slower than this (each wheel under 4 cm/s at the rim of a 0.165 m wheel) may be a *near
stop* (:func:`near_stops`). Measured on chairs with motor lags up to 0.5 s: the pauses
of the sample drives that the stillness rule did not label cross 0.09–0.16 rad/s; the
slowest interval of their ordinary driving, 0.57 rad/s."""


def near_stops(t: FloatArray, theta: FloatArray, bounds: Sequence[tuple[int, int]],
               limit: float = NEAR_STOP_SPEED) -> list[int]:
    """The samples at which the pieces ``bounds`` (:func:`piece_bounds`) are cut at *near
    stops*, in order.

    A sluggish chair (a motor lag of 0.4 s) braking from a walk still creeps a few mm/s two
    seconds after the joystick was released, more than the decimator's stillness rule
    (``still_counts`` in ``stop_time``) lets through: when the user then turns on the spot,
    the stop is not labelled and the piece runs on through a corner — straight line into a
    pivot, crossed at a few mm/s — that no projection is unique around (paper section 4).
    What the chair did there is a stop: the slowest interval of such a stretch, below
    ``limit`` (:data:`NEAR_STOP_SPEED`; 0 finds none) and slower than both its neighbours
    (the interval in which the motion turned), is cut at its first sample, which ends one
    piece and begins the next as a labelled stop does. The corner then lies at the next
    piece's start, where the recovery arrives at a fixed point below ``jump_speed``
    (``docs/fixed_points.md``, "Near stops").

    ``t``: the recording's sample times, s; ``theta``: its wheel angles (rows (θ_R, θ_L)),
    rad. Each part of a piece keeps at least two intervals. Speeds are measured over at
    least :data:`~sirius_cli.odometry.SPEED_WINDOW` (a burst of frames is no standstill).
    """
    speed = np.hypot(windowed_speeds(t, theta[:, 0]), windowed_speeds(t, theta[:, 1]))
    slow = np.nan_to_num(speed, nan=np.inf)  # ‖θ̇‖ of each interval, over one window
    inner = slow[1:-1]
    least = (inner < limit) & (inner <= slow[:-2]) & (inner < slow[2:])
    firsts = [first for first, _ in bounds]
    cuts: list[int] = []
    for k in (np.flatnonzero(least) + 1).tolist():  # interval k → k + 1, a few at most
        piece = bisect_right(firsts, k) - 1
        if piece < 0:
            continue
        first, last = bounds[piece]
        if first + 2 <= k <= last - 2 and (not cuts or k - cuts[-1] >= 2):
            cuts.append(k)
    return cuts


def split_near_stops(bounds: list[tuple[int, int]], t: FloatArray, theta: FloatArray,
                     limit: float = NEAR_STOP_SPEED) -> list[tuple[int, int]]:
    """``bounds`` (:func:`piece_bounds`) with the pieces also cut at their near stops
    (:func:`near_stops` below ``limit``, rad/s; 0 cuts nowhere); the cut sample ends one
    piece and begins the next."""
    cuts = near_stops(t, theta, bounds, limit)
    if not cuts:
        return bounds
    out: list[tuple[int, int]] = []
    for first, last in bounds:
        inside = [k for k in cuts if first < k < last]
        out += list(pairwise([first, *inside, last]))
    return out


SHORT_END = 0.25
"""An end interval shorter than this fraction of the piece's median is merged inward."""


def trim_short_ends(theta: FloatArray, first: int, last: int) -> list[int]:
    """Sample rows of the piece ``first..last``, without the neighbour of a very short end.

    A chair coming to rest creeps the last millimetre on its motor lag, and its two wheels
    brake at different moments, so the final interval before a stop is tiny and points a
    little off the path; the spline would bend sharply into it, right at the fixed point.
    Where an end interval's wheel-space chord is under ``SHORT_END`` of the median, the
    interior sample next to it is left out: the end sample (the fixed point) is kept, and
    the spline runs smoothly from the sample before. Pieces of fewer than four samples are
    kept whole.
    """
    rows = list(range(first, last + 1))
    if len(rows) < 4:
        return rows
    chords = np.hypot(*np.diff(theta[first : last + 1], axis=0).T)
    limit = SHORT_END * median(chords)
    if chords[-1] < limit:
        del rows[-2]
    if chords[0] < limit and len(rows) >= 4:
        del rows[1]
    return rows


def sample_columns(samples: Samples, source: str = "recording") -> SampleColumns:
    """The samples as columns (records are converted; columns pass through)."""
    if isinstance(samples, SampleColumns):
        return samples
    try:
        return SampleColumns.from_samples(samples)
    except ValueError as exc:
        raise BadInputError(f"{source}: {exc}") from None


def _validate(columns: SampleColumns, source: str) -> None:
    if len(columns) < 2:
        raise BadInputError(f"{source}: {len(columns)} sample(s); a path needs at least two")
    t = columns.t
    bad = np.flatnonzero(~np.isfinite(t))
    back = np.flatnonzero(t[1:] < t[:-1]) + 1
    if len(bad) and (not len(back) or bad[0] < back[0]):
        k = int(bad[0])
        raise BadInputError(f"{source}: sample {k} has a non-finite time {float(t[k])!r}")
    if len(back):
        k = int(back[0])
        raise BadInputError(f"{source}: sample {k} goes back in time ({float(t[k])} s)")


def build_path(
    samples: Samples,
    geometry: RobotGeometry,
    start_pose: Pose = (0.0, 0.0, 0.0),
    source: str = "recording",
    near_stop_speed: float = NEAR_STOP_SPEED,
) -> PathModel:
    """Build the path model of a recording (docs/design.md §5).

    Parameters
    ----------
    samples
        The kept encoder samples, in time order (unwrapped counts): columns, as a recording
        reads, or a sequence of records.
    geometry
        Wheel radius (m), half-track (m) and counts per wheel revolution.
    start_pose
        Pose (X, Y, φ) of the chair at the first sample, m, m, rad.
    source
        Name used in error messages (usually the file name).
    near_stop_speed
        rad/s of wheel-space speed below which a sample interval may be a near stop, where
        the path is also split (:func:`near_stops`); 0 splits only at labelled stops and
        zero-length intervals.

    Raises
    ------
    BadInputError
        Fewer than two samples, non-finite or decreasing times, or no motion at all.
    """
    columns = sample_columns(samples, source)
    _validate(columns, source)
    counts = np.column_stack((columns.n_right, columns.n_left)).astype(np.float64)
    theta = (counts - counts[0]) / geometry.counts_per_rad
    times = columns.t
    bounds = split_near_stops(piece_bounds(columns), times, theta, near_stop_speed)
    if not bounds:
        raise BadInputError(f"{source}: the wheels never moved; there is no path to follow")
    rows = [trim_short_ends(theta, first, last) for first, last in bounds]
    at = [np.array(kept, dtype=np.intp) for kept in rows]  # one conversion for the takes
    wheels = [(theta[a, 0], theta[a, 1]) for a in at]
    splines = piece_splines(wheels, geometry)
    pieces: list[Piece] = []
    pose = start_pose  # samples before the first piece do not move (zero-length intervals)
    for index, (first, _) in enumerate(bounds):
        if pieces:
            pose = pieces[-1].end_pose
        right, left = wheels[index]
        pieces.append(Piece(index, first, times[at[index]], right, left, geometry, pose,
                            tuple(rows[index]), splines[index]))
    return PathModel(tuple(pieces), geometry, columns, start_pose)

