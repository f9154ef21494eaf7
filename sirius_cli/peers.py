"""Two peer controllers on the path follower's interface, for comparison (issue 6).

**Kanayama's trajectory tracking** (the paper's ref. 4). A reference robot moves along the
piece with the motion exigency applied to *its* inputs, ṙ_ref = σ K_mov / sqrt(ν_des² +
b_φ² ω_des²) (K_mov m/s on a line, K_mov/b_φ rad/s on a zero-radius turn), so
v_r = ν_des ṙ_ref, ω_r = ω_des ṙ_ref. Its errors are in the *robot* frame::

    x_e =  cos φ (x_r − x) + sin φ (y_r − y),   y_e = −sin φ (x_r − x) + cos φ (y_r − y),
    θ_e = φ_r − φ,
    v = v_r cos θ_e + K_x x_e,                  ω = ω_r + v_r (K_y y_e + K_θ sin θ_e).

Units: ω must be rad/s, so K_y is 1/m² and K_θ 1/m. The paper quotes K_x = 20 s⁻¹,
K_y = 6.0 cm⁻¹, K_θ = 3.2 cm⁻¹, which cannot be dimensionally right; read in SI,
K_y = 6.0 m⁻², K_θ = 3.2 m⁻¹, the law linearised on a line at v_r = 0.5 m/s is
ë_y + v_r K_θ ė_y + v_r² K_y e_y = 0: ω_n = 1.22 rad/s, ζ = 0.65, against the path
follower's ω_n = K_mov/K_φ = 2 rad/s, ζ = 1/(2 τ ω_n) = 0.5 — "similar for small errors", as
the paper says. (Read literally in cm, K_y = 6 cm⁻² = 6·10⁴ m⁻² gives ω_n ≈ 120 rad/s, which
no 100 Hz loop or wheelchair could follow.) These SI values are the defaults.

**Pure pursuit with rotate-in-place**, after Nav2's Regulated Pure Pursuit and its rotation
shim: the carrot is the first path point at least ``lookahead`` from the robot beyond the
nearest point (the path end when there is none); in the robot frame (x_c, y_c) the curvature
is κ = 2 y_c / (x_c² + y_c²); the robot rotates in place at ``rotate_speed`` while the angle to
the carrot exceeds ``rotate_min_angle`` (0.785 rad), and at the end it rotates to the final
heading once within ``goal_tolerance``. The linear speed is regulated onto the same ellipse
(5) as the path follower, v = K_mov / sqrt(1 + b_φ² κ²), ω = v κ. Driving backwards
(σ ν_des < 0, as in replay) uses the reversed heading, as Nav2's ``allow_reversing``. Without
rotate-in-place ω = v κ vanishes with v: pure pursuit alone cannot turn on the spot.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from sirius_cli import elementwise as ew
from sirius_cli.control import (
    ControllerState,
    Law,
    Point,
    Pose,
    SolverSettings,
    Status,
    StepResult,
    distance,
    exigency,
    initial_projection,
    path_errors,
)
from sirius_cli.elementwise import Code, R, Truth
from sirius_cli.kinematics import wrap_angle
from sirius_cli.path import Piece, PieceStack

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]
CHUNK = 64
"""Grid steps of each chunk of the carrot search."""
FIRST_CHUNKS = 4
"""Chunks of the carrot search evaluated at once in its first round (then twice as many)."""
GRID_BUDGET = 1 << 19
"""Grid points a round of the carrot search evaluates at most (over all its trials), so that
a batch's rounds stay in the caches rather than in fresh memory."""
TRACE_ROUNDS = 40
"""Rounds of the carrot's certified trace (:func:`carrot_rows`) before the trials still
tracing are scanned point by point from where they are."""
TRACE_MARGIN = 1e-9
"""m: how much closer than the lookahead a grid point must be for its distance to vouch for
its neighbours (the rounding of the path's evaluation is about 1e-15 m)."""


class Rows(Protocol):
    """The path's (X, Y) on a grid of r for some of the trials stepped: ``rows(which, r)``, ``r``
    of shape (len(which), M), row i on the leg of trial ``which[i]`` (positions among the
    trials), m."""

    def __call__(self, which: IntArray, r: FloatArray) -> tuple[FloatArray, FloatArray]: ...

    def rate(self, which: IntArray) -> FloatArray:
        """Per trial of ``which``, an upper bound of |d(X, Y)/dr| on its leg, m per unit r
        (:attr:`sirius_cli.path.Piece.xy_rate`)."""
        ...


# -- formulas over floats (one trial) or arrays (one element per trial) --------------------------


def robot_frame_errors(q: tuple[R, R, R], ref: Point[R]) -> tuple[R, R, R]:
    """Kanayama's (x_e, y_e, θ_e): the reference pose seen from the robot, m, m, rad."""
    x, y, phi = q
    c, s = ew.cos(phi), ew.sin(phi)
    dx, dy = ref.x - x, ref.y - y
    return c * dx + s * dy, c * dy - s * dx, wrap_angle(ref.phi - phi)


def kanayama_law(
    v_r: R, w_r: R, errors: tuple[R, R, R], gains: KanayamaGains
) -> tuple[R, R]:
    """(v, ω) of Kanayama's tracking law, m/s and rad/s."""
    x_e, y_e, th_e = errors
    v = v_r * ew.cos(th_e) + gains.k_x * x_e
    w = w_r + v_r * (gains.k_y * y_e + gains.k_theta * ew.sin(th_e))
    return v, w


def reference_rate(des: Point[R], sigma: int, k_mov: R | float, b_phi: float) -> R:
    """ṙ_ref = σ K_mov / sqrt(ν_des² + b_φ² ω_des²): the reference on the exigency (5)."""
    scale = exigency(des.nu, des.omega, b_phi)
    moving = scale > 0.0
    return ew.select(moving, sigma * k_mov / ew.select(moving, scale, 1.0), 0.0)


def onto_ellipse(v: R, w: R, k_mov: R | float, b_phi: float) -> tuple[R, R]:
    """(v, ω) scaled down, if needed, to lie inside the ellipse (5) of radius K_mov."""
    size = exigency(v, w, b_phi)
    inside = (size <= k_mov) | (size == 0.0)
    safe = ew.select(inside, 1.0, size)
    return ew.select(inside, v, v * k_mov / safe), ew.select(inside, w, w * k_mov / safe)


def pursuit_curvature(x_c: R, y_c: R) -> R:
    """κ = 2 y_c / (x_c² + y_c²) of the arc through the carrot at (x_c, y_c) in the robot
    frame, 1/m (the carrot at the robot: as 1e-12 m² away)."""
    return 2.0 * y_c / ew.maximum(x_c * x_c + y_c * y_c, 1e-12)


def _nan(like: R) -> R:
    """NaN, of the kind of ``like`` (the D of a peer, which does not project)."""
    return like * math.nan


def _code(like: R, code: int) -> Code:
    """``code`` for every trial of ``like`` (an int for one trial)."""
    if isinstance(like, np.ndarray):
        return np.full(like.shape, code, dtype=np.intp)
    return code


# -- grid searches (arrays: one row per trial, a single trial as a row of one) --------------------


def grid_rows(lo: FloatArray, hi: FloatArray, n: IntArray) -> tuple[FloatArray, BoolArray]:
    """Row i: ``numpy.linspace(lo[i], hi[i], n[i])`` (n ≥ 2) with its arithmetic, padded with
    ``hi[i]`` to the longest row; and which entries are the grid's (not padding)."""
    k = np.arange(int(n.max()), dtype=np.float64)
    div = (n - 1).astype(np.float64)[:, None]
    return grid_point(k, lo[:, None], hi[:, None], div), k <= div


def grid_point(k: FloatArray, lo: FloatArray, hi: FloatArray, div: FloatArray) -> FloatArray:
    """Point k (0 … div) of ``numpy.linspace(lo, hi, div + 1)``, with its arithmetic
    (broadcasting arrays)."""
    delta = hi - lo
    step = delta / div
    r: FloatArray = np.where(k >= div, hi, np.where(step == 0.0, k / div * delta, k * step) + lo)
    return r


def nearest_rows(rows: Rows, x: FloatArray, y: FloatArray, r_from: FloatArray,
                 r_to: FloatArray, step: float) -> FloatArray:
    """Per trial, the r of a grid from ``r_from`` to ``r_to`` (steps of about ``step``) nearest
    to (x, y) in the plane (the first such r of the grid)."""
    n = np.maximum((np.abs(r_to - r_from) / step).astype(np.intp), 1) + 1
    r, valid = grid_rows(r_from, r_to, n)
    px, py = rows(np.arange(len(r)), r)
    d2 = np.where(valid, (px - x[:, None]) ** 2 + (py - y[:, None]) ** 2, np.inf)
    found: FloatArray = np.take_along_axis(r, np.argmin(d2, axis=1)[:, None], axis=1)[:, 0]
    return found


def carrot_rows(rows: Rows, x: FloatArray, y: FloatArray, r_near: FloatArray, sigma: int,
                r_end: FloatArray, params: PursuitParams) -> FloatArray:
    """Per trial, the first r beyond ``r_near`` (direction σ) at distance ≥ L from (x, y),
    linear between grid points; ``r_end`` where there is none.

    The grid goes in chunks of :data:`CHUNK` steps of ``resolution`` from ``r_near`` (the last
    chunk to ``r_end``), each chunk a :func:`grid_rows` row: the grid of :func:`_scan`, which
    evaluates it point by point. Here it is traced instead (:class:`_Trace`): the path moves
    at most V (``rows.rate``) in the plane per unit r, so a grid point at distance D < L from
    (x, y) vouches for every point less than (L − D)/V from it — none of them can be the
    first at L. From ``r_near``, each round evaluates the last grid point so vouched for
    (at least the next one) and stops at the first point at L or beyond, or at the end: the
    scan's crossing, from the same evaluated distances, bit for bit — in about ten path
    evaluations per trial instead of L / (V resolution) (a thousand on a sample recording).
    """
    found = r_end.copy()
    todo = np.flatnonzero(sigma * (r_end - r_near) > 0.0)
    if len(todo):
        trace = _Trace(rows, todo, x[todo], y[todo], r_near[todo], r_end[todo], sigma, params)
        traced, r_c, scan, lo = trace.run()
        found[traced] = r_c
        if len(scan):
            found[scan] = _scan(rows, x, y, lo, sigma, r_end, params, scan)
    return found


def _scan(rows: Rows, x: FloatArray, y: FloatArray, r_from: FloatArray, sigma: int,
          r_end: FloatArray, params: PursuitParams, todo: IntArray) -> FloatArray:
    """:func:`carrot_rows` of the trials ``todo`` by evaluating every grid point from the chunk
    starts ``r_from`` (one per trial of ``todo``) on.

    The trials still searching evaluate their next few chunks at once, twice as many each
    round up to :data:`GRID_BUDGET` points (:func:`_chunks`): the same grid points and the
    same first crossing as one chunk at a time.
    """
    found, lo = r_end[todo].copy(), r_from.copy()
    going = np.arange(len(todo))
    block = max(1, min(FIRST_CHUNKS, GRID_BUDGET // (CHUNK * max(len(going), 1))))
    while len(going):
        end, which = r_end[todo[going]], todo[going]
        starts, ends, usable = _chunks(lo[going], end, sigma, block, params.resolution)
        n = np.maximum(np.rint(np.abs(ends - starts) / params.resolution).astype(np.intp), 1) + 1
        r, valid = grid_rows(starts.ravel(), ends.ravel(), n.ravel())
        px, py = rows(np.repeat(which, block), r)
        dist = np.hypot(px - np.repeat(x[which], block)[:, None],
                        py - np.repeat(y[which], block)[:, None])
        beyond: BoolArray = (valid & (dist >= params.lookahead)).reshape(len(going), block, -1)
        beyond &= usable[:, :, None]
        crossed: BoolArray = np.any(beyond, axis=2)
        hit = crossed.any(axis=1)
        row = np.arange(len(going)) * block + np.argmax(crossed, axis=1)  # its first chunk
        k = np.argmax(beyond.reshape(len(going) * block, -1)[row], axis=1)
        before = np.maximum(k - 1, 0)
        d0, d1, r0, r1 = dist[row, before], dist[row, k], r[row, before], r[row, k]
        first = k == 0
        f = (params.lookahead - d0) / np.where(first, 1.0, d1 - d0)
        found[going[hit]] = np.where(first, r1, r0 + f * (r1 - r0))[hit]
        lo[going] = ends[:, -1]
        going = going[~hit & (sigma * (end - ends[:, -1]) > 0.0)]
        block = max(1, min(2 * block, GRID_BUDGET // (CHUNK * max(len(going), 1))))
    return found


class _Trace:
    """The certified trace of :func:`carrot_rows` for its trials ``todo`` (one element each).

    Each trial is at a grid point (c, k) — chunk c, point k of it — whose distance D from
    the trial's (x, y) is known. The chunk starts are the scan's own sums (``r_near`` plus
    CHUNK × resolution, chunk after chunk: :class:`_ChunkStarts`), so every grid point has
    the scan's r, and so the same path point and distance.
    """

    def __init__(self, rows: Rows, todo: IntArray, x: FloatArray, y: FloatArray,
                 r_near: FloatArray, r_end: FloatArray, sigma: int,
                 params: PursuitParams) -> None:
        self.rows, self.todo, self.sigma, self.params = rows, todo, sigma, params
        self.x, self.y, self.end = x, y, r_end
        self.rate = rows.rate(todo) * (1.0 + 1e-9) + 1e-300  # m per unit r, never zero
        self.width = CHUNK * params.resolution
        self.starts = _ChunkStarts(r_near, CHUNK * params.resolution * sigma)
        m = len(todo)
        self.col = np.arange(m)  # each live trial's element of the arrays above
        self.c = np.zeros(m, dtype=np.intp)
        self.k = np.zeros(m)
        self.lo, self.hi, self.div = self._chunk(self.col, self.c)
        self.r = r_near.copy()
        self.prev_r, self.prev_d = np.full(m, np.nan), np.full(m, np.nan)
        self.follows = np.zeros(m, dtype=bool)  # whether prev is the grid point before (c, k)

    def _chunk(self, col: IntArray, c: IntArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Chunk c's start, end and number of steps (as the scan's :func:`_chunks`)."""
        lo, end, res = self.starts.at(col, c), self.end[col], self.params.resolution
        hi = np.where(self.sigma * (end - lo) < self.width, end, lo + CHUNK * res * self.sigma)
        n = np.maximum(np.rint(np.abs(hi - lo) / res).astype(np.intp), 1) + 1
        return lo, hi, (n - 1).astype(np.float64)

    def run(self) -> tuple[IntArray, FloatArray, IntArray, FloatArray]:
        """(trials traced, their carrots, trials left to the scan, their scan starts): the
        trials as positions among the search's, the scan's starts as chunk starts."""
        done: list[tuple[IntArray, FloatArray]] = []
        left: list[tuple[IntArray, FloatArray]] = []
        for _ in range(TRACE_ROUNDS):
            if not len(self.col):
                break
            self._round(done, left)
        if len(self.col):  # still tracing: scan from the chunk before (its points are vouched)
            back = np.maximum(self.c - 1, 0)
            left.append((self.col, self.starts.at(self.col, back)))
        traced = np.concatenate([self.todo[i] for i, _ in done] + [np.empty(0, np.intp)])
        scan = np.concatenate([self.todo[i] for i, _ in left] + [np.empty(0, np.intp)])
        return (traced, np.concatenate([v for _, v in done] + [np.empty(0)]), scan,
                np.concatenate([v for _, v in left] + [np.empty(0)]))

    def _round(self, done: list[tuple[IntArray, FloatArray]],
               left: list[tuple[IntArray, FloatArray]]) -> None:
        """Evaluate every live trial's grid point; finish those at L or past the end;
        move the others to their next point."""
        col, sigma, lookahead = self.col, self.sigma, self.params.lookahead
        px, py = self.rows(self.todo[col], self.r[:, None])
        d = np.hypot(px[:, 0] - self.x[col], py[:, 0] - self.y[col])
        at = d >= lookahead
        first = at & (self.c == 0) & (self.k == 0.0)
        follows = at & ~first & self.follows
        unsure = at & ~first & ~self.follows  # at L after a jump: only rounding does that
        d0, r0 = self.prev_d, self.prev_r
        f = (lookahead - d0) / np.where(follows, d - d0, 1.0)
        done.append((col[first | follows], np.where(first, self.r, r0 + f * (self.r - r0))[
            first | follows]))
        if unsure.any():
            left.append((col[unsure], self.starts.at(col[unsure],
                                                     np.maximum(self.c[unsure] - 1, 0))))
        gap = lookahead - TRACE_MARGIN - d
        beyond = sigma * (self.end[col] - self.r)
        none = ~at & ((beyond <= 0.0) | (beyond * self.rate[col] < gap))  # the end vouched
        done.append((col[none], self.end[col][none]))
        going = ~(at | none)
        self._keep(going)
        self._move(d[going], gap[going])

    def _keep(self, going: BoolArray) -> None:
        for name in ("col", "c", "k", "lo", "hi", "div", "r", "prev_r", "prev_d", "follows"):
            setattr(self, name, getattr(self, name)[going])

    def _move(self, d: FloatArray, gap: FloatArray) -> None:
        """From each grid point at distance ``d``, to the last point it vouches for (its
        successor at least)."""
        col, sigma = self.col, self.sigma
        reach = np.where(gap > 0.0, gap, 0.0) / self.rate[col]  # units of r
        t = self.r + sigma * reach
        c = np.maximum(np.floor(sigma * (t - self.starts.at(col, 0)) / self.width)
                       .astype(np.intp), self.c)
        while True:  # the chunk holding t: its start at or before t
            lo = self.starts.at(col, c)
            over = (sigma * (lo - t) > 0.0) & (c > self.c)
            if not over.any():
                break
            c = c - over
        lo, hi, div = self._chunk(col, c)
        step = np.abs((hi - lo) / div)
        k = np.clip(np.floor(sigma * (t - lo) / np.where(step > 0.0, step, 1.0)), 0.0, div)
        r = grid_point(k, lo, hi, div)
        k = np.where((sigma * (r - t) > 0.0) & (k > 0.0), k - 1.0, k)
        ahead = (c > self.c) | ((c == self.c) & (k > self.k))
        # no further vouched point: the successor, in this chunk or at the next's point 1
        nxt = ~ahead & (self.k >= self.div)
        c = np.where(ahead, c, self.c + nxt)
        if nxt.any():
            lo_n, hi_n, div_n = self._chunk(col[nxt], c[nxt])
            lo[nxt], hi[nxt], div[nxt] = lo_n, hi_n, div_n
        stay = ~ahead & ~nxt
        lo, hi, div = (np.where(stay, old, new) for old, new in
                       ((self.lo, lo), (self.hi, hi), (self.div, div)))
        k = np.where(ahead, k, np.where(nxt, 1.0, self.k + 1.0))
        self.prev_r, self.prev_d = self.r, d
        self.follows = ~ahead
        self.c, self.k, self.lo, self.hi, self.div = c, k, lo, hi, div
        self.r = grid_point(k, lo, hi, div)


class _ChunkStarts:
    """The carrot search's chunk starts: ``r_near``, then each plus ``advance`` (σ CHUNK
    resolution), summed one after the other as the scan does — row c is chunk c's start;
    rows are added as the trace reaches them."""

    def __init__(self, r_near: FloatArray, advance: float) -> None:
        self.advance = advance
        self.table = r_near[None, :].copy()

    def at(self, col: IntArray, c: IntArray | int) -> FloatArray:
        """Chunk ``c`` start of the trials ``col`` (elements of ``r_near``)."""
        need = int(np.max(c)) + 1 if np.size(c) else 1
        if need > len(self.table):
            more = max(need - len(self.table), len(self.table))
            block = np.full((more + 1, self.table.shape[1]), self.advance)
            block[0] = self.table[-1]
            self.table = np.concatenate([self.table, np.add.accumulate(block, axis=0)[1:]])
        starts: FloatArray = self.table[c, col]
        return starts


def _chunks(lo: FloatArray, end: FloatArray, sigma: int, count: int,
            resolution: float) -> tuple[FloatArray, FloatArray, BoolArray]:
    """The next ``count`` chunks of the carrot search from ``lo`` towards ``end`` (per trial):
    their first and last r (shape (trials, count)), and which are before the end."""
    starts, ends, usable = [], [], []
    for _ in range(count):
        hi = np.where(sigma * (end - lo) < CHUNK * resolution, end, lo + CHUNK * resolution * sigma)
        starts.append(lo)
        ends.append(hi)
        usable.append(sigma * (end - lo) > 0.0)
        lo = hi
    return np.column_stack(starts), np.column_stack(ends), np.column_stack(usable)


def _lifted(value: R) -> FloatArray:
    """A float as an array of one (a single trial as a row); an array as it is."""
    return np.atleast_1d(np.asarray(value, dtype=np.float64))


def _like(values: FloatArray, kind: R) -> R:
    """A search's values (one per trial) in the kind of ``kind``: a float for one trial."""
    if isinstance(kind, np.ndarray):
        return values
    return float(values[0])


@dataclass(frozen=True)
class _PieceRows:
    """:data:`Rows` of trials on one piece."""

    piece: Piece

    def __call__(self, which: IntArray, r: FloatArray) -> tuple[FloatArray, FloatArray]:
        x, y, _ = self.piece.poses(r.ravel())
        return x.reshape(r.shape), y.reshape(r.shape)

    def rate(self, which: IntArray) -> FloatArray:
        return np.full(len(which), self.piece.xy_rate)


@dataclass(frozen=True)
class _StackRows:
    """:data:`Rows` of trials on ``legs`` of a stack (a loop over the few legs)."""

    stack: PieceStack
    legs: IntArray

    def __call__(self, which: IntArray, r: FloatArray) -> tuple[FloatArray, FloatArray]:
        on = self.legs[which]
        x, y = np.empty(r.shape), np.empty(r.shape)
        for leg in np.unique(on).tolist():
            mine = on == leg
            x[mine], y[mine] = _PieceRows(self.stack.pieces[leg])(which[mine], r[mine])
        return x, y

    def rate(self, which: IntArray) -> FloatArray:
        rates = np.array([piece.xy_rate for piece in self.stack.pieces])
        picked: FloatArray = rates[self.legs[which]]
        return picked


def piece_rows(piece: Piece) -> Rows:
    """:data:`Rows` of one trial on ``piece``: :meth:`Piece.poses` (the X, Y of
    :meth:`Piece.points`, without the inputs the searches do not need)."""
    return _PieceRows(piece)


def stack_rows(stack: PieceStack, legs: IntArray) -> Rows:
    """:data:`Rows` of trials on ``legs`` of ``stack``: :func:`piece_rows` of each leg's
    trials (a loop over the few legs, not the trials)."""
    return _StackRows(stack, legs)


def nearest_xy(piece: Piece, x: float, y: float, r_from: float, r_to: float, step: float) -> float:
    """The r in [r_from, r_to] (either order) nearest to (x, y) in the plane, on a grid."""
    x_, y_, lo, hi = map(_lifted, (x, y, r_from, r_to))
    return float(nearest_rows(piece_rows(piece), x_, y_, lo, hi, step)[0])


def carrot(piece: Piece, q: Pose, r_near: float, sigma: int, params: PursuitParams) -> float:
    """The first r beyond ``r_near`` (direction σ) at distance ≥ L from q; else the end."""
    x, y, near, end = map(_lifted, (q[0], q[1], r_near, _end(piece.r_max, sigma)))
    return float(carrot_rows(piece_rows(piece), x, y, near, sigma, end, params)[0])


def _end(r_max: R, sigma: int) -> R:
    """Where a leg followed the way σ ends: r_max, or 0."""
    return r_max if sigma > 0 else 0.0 * r_max


# -- the peers ----------------------------------------------------------------------------------


class Peer(Protocol):
    """A peer's control step over floats (one trial) or arrays (one element per trial)."""

    def values(self, path: Callable[[R], Point[R]], rows: Rows, r_max: R, q: tuple[R, R, R],
               r_prev: R, dt: R, sigma: int, k_mov: R) -> StepResult[R]:
        """One step at poses ``q``, ``dt`` s after the step that reached ``r_prev``.

        ``path``: each trial's leg at r (:meth:`Piece.point`, or a stacked table); ``rows``:
        the same legs on grids of r; ``r_max``: the legs' ends. Status and law as ints.
        """
        ...


def _enums(step: StepResult[float]) -> StepResult[float]:
    """A step of one trial with its status and law as enums (the :class:`Controller`'s)."""
    return step._replace(status=Status(int(step.status)), law=Law(int(step.law)))


@dataclass(frozen=True)
class KanayamaGains:
    """Kanayama's gains in SI (see the module docstring) and the reference's exigency.

    Attributes
    ----------
    k_x
        1/s.
    k_y
        1/m².
    k_theta
        1/m.
    b_phi
        m: the ellipse (5) the reference moves on (and the optional saturation).
    k_phi
        m: K_φ of the reported d_q (6) only.
    saturate
        Scale commands onto the ellipse (5) when they leave it; the paper's comparison does
        not (False).
    """

    k_x: float = 20.0
    k_y: float = 6.0
    k_theta: float = 3.2
    b_phi: float = 0.25
    k_phi: float = 0.25
    saturate: bool = False


@dataclass(frozen=True)
class Kanayama:
    """Kanayama's trajectory tracking with a reference moving at K_mov along the piece."""

    gains: KanayamaGains = field(default_factory=KanayamaGains)

    def start(
        self, piece: Piece, q: Pose, sigma: int, k_mov: float, r_guess: float | None = None
    ) -> ControllerState:
        """The reference starts at ``r_guess``, else at the projection (7) of ``q``."""
        if r_guess is not None:
            return ControllerState(r_guess)
        proj = initial_projection(piece, q, self.gains.k_phi, SolverSettings())
        return ControllerState(proj.r)

    def step(
        self, piece: Piece, q: Pose, prev: ControllerState, dt: float, sigma: int, k_mov: float
    ) -> StepResult[float]:
        """Advance the reference by dt and apply the tracking law at pose q."""
        return _enums(self.values(piece.point, piece_rows(piece), piece.r_max, q, prev.r, dt,
                                  sigma, k_mov))

    def values(self, path: Callable[[R], Point[R]], rows: Rows, r_max: R, q: tuple[R, R, R],
               r_prev: R, dt: R, sigma: int, k_mov: R) -> StepResult[R]:
        """:meth:`step` over floats or arrays (:class:`Peer`); ``rows``, ``r_max`` unused."""
        gains = self.gains
        r = ew.select(dt > 0.0, self._advance(path, r_prev, dt, sigma, k_mov), r_prev)
        des = path(r)
        rate = reference_rate(des, sigma, k_mov, gains.b_phi)
        v, w = kanayama_law(des.nu * rate, des.omega * rate, robot_frame_errors(q, des), gains)
        if gains.saturate:
            v, w = onto_ellipse(v, w, k_mov, gains.b_phi)
        e_x, e_y, e_phi = path_errors(q[0], q[1], q[2], des)
        d_q = distance(e_x, e_y, e_phi, gains.k_phi)
        return StepResult._make((r, rate, e_x, e_y, e_phi, d_q, v, w, _nan(r),
                                 _code(r, Status.OK), _code(r, Law.TRACK), des))

    def _advance(self, path: Callable[[R], Point[R]], r: R, dt: R, sigma: int, k_mov: R) -> R:
        """The reference parameter after dt (midpoint rule)."""
        b_phi = self.gains.b_phi
        half = r + 0.5 * dt * reference_rate(path(r), sigma, k_mov, b_phi)
        return r + dt * reference_rate(path(half), sigma, k_mov, b_phi)


@dataclass(frozen=True)
class PursuitParams:
    """Pure pursuit with rotate-in-place, Nav2 RPP names and defaults where they apply.

    Attributes
    ----------
    lookahead
        Lookahead distance L, m (Nav2 ``lookahead_dist`` 0.6).
    rotate
        Rotate in place (Nav2 ``use_rotate_to_heading`` / rotation shim); False is plain pure
        pursuit.
    rotate_min_angle
        Rotate in place while |angle to the carrot| exceeds this, rad (0.785).
    rotate_speed
        Angular speed of the rotation, rad/s (1.8), capped at K_mov/b_φ.
    goal_tolerance
        Within this distance of the path end, rotate to its heading, m (tighter than Nav2's
        0.25 m: a wheelchair in a bathroom).
    yaw_tolerance
        Final heading tolerance, rad.
    b_phi
        m: the ellipse (5) that regulates the linear speed.
    k_phi
        m: K_φ of the reported d_q (6) only.
    window
        How far (units of r) beyond the last nearest point to search for the next one.
    resolution
        Grid step of the nearest-point and carrot searches, units of r.
    """

    lookahead: float = 0.6
    rotate: bool = True
    rotate_min_angle: float = 0.785
    rotate_speed: float = 1.8
    goal_tolerance: float = 0.05
    yaw_tolerance: float = 0.05
    b_phi: float = 0.25
    k_phi: float = 0.25
    window: float = 2.0
    resolution: float = 0.05


@dataclass(frozen=True)
class PurePursuit:
    """Pure pursuit (curvature 2y/L²) with Nav2-style rotate-in-place."""

    params: PursuitParams = field(default_factory=PursuitParams)

    def start(
        self, piece: Piece, q: Pose, sigma: int, k_mov: float, r_guess: float | None = None
    ) -> ControllerState:
        """Nearest path point in the plane: global over the piece unless ``r_guess``."""
        if r_guess is not None:
            return ControllerState(r_guess)
        return ControllerState(nearest_xy(piece, q[0], q[1], 0.0, piece.r_max, 0.25))

    def step(
        self, piece: Piece, q: Pose, prev: ControllerState, dt: float, sigma: int, k_mov: float
    ) -> StepResult[float]:
        """Nearest point, carrot, then rotate, pursue or finish."""
        return _enums(self.values(piece.point, piece_rows(piece), piece.r_max, q, prev.r, dt,
                                  sigma, k_mov))

    def values(self, path: Callable[[R], Point[R]], rows: Rows, r_max: R, q: tuple[R, R, R],
               r_prev: R, dt: R, sigma: int, k_mov: R) -> StepResult[R]:
        """:meth:`step` over floats or arrays (:class:`Peer`)."""
        params = self.params
        x, y = _lifted(q[0]), _lifted(q[1])
        r_to = ew.clip(r_prev + sigma * params.window, 0.0, r_max)
        r_near = _like(nearest_rows(rows, x, y, _lifted(r_prev), _lifted(r_to),
                                    params.resolution), r_prev)
        near, r_end = path(r_near), _end(r_max, sigma)
        r_c = _like(carrot_rows(rows, x, y, _lifted(r_near), sigma, _lifted(r_end), params),
                    r_prev)
        at_end: Truth = r_c == r_end
        nu, omega, law = self._command(q, path(r_end), at_end, path(r_c), near, sigma, k_mov)
        e_x, e_y, e_phi = path_errors(q[0], q[1], q[2], near)
        d_q = distance(e_x, e_y, e_phi, params.k_phi)
        moved = dt > 0.0
        r_dot = ew.select(moved, (r_near - r_prev) / ew.select(moved, dt, 1.0), 0.0)
        status = ew.select_code(law == int(Law.HOLD), int(Status.END), int(Status.OK))
        return StepResult._make((r_near, r_dot, e_x, e_y, e_phi, d_q, nu, omega, _nan(r_near),
                                 status, law, near))

    def _command(self, q: tuple[R, R, R], goal: Point[R], at_end: Truth, target: Point[R],
                 near: Point[R], sigma: int, k_mov: R) -> tuple[R, R, Code]:
        """(ν, ω, law): within the goal tolerance of the path end (the carrot at the end),
        rotate to its heading or stop; else rotate towards the carrot, or pursue it on the
        ellipse (5), v = K_mov / sqrt(1 + b_φ² κ²), ω = v κ (backwards where σ ν_des < 0)."""
        p = self.params
        speed = ew.minimum(k_mov / p.b_phi, p.rotate_speed)
        heading = wrap_angle(goal.phi - q[2])
        within = at_end & ew.negate(ew.hypot(goal.x - q[0], goal.y - q[1]) > p.goal_tolerance)
        hold = within & (ew.fabs(heading) <= p.yaw_tolerance)
        finish = within & ew.negate(hold) & p.rotate
        direction = ew.select(sigma * near.nu < 0.0, -1.0, 1.0)
        x_c, y_c, _ = robot_frame_errors(q, target)
        angle = ew.atan2(y_c, x_c)
        angle = ew.select(direction < 0.0, wrap_angle(angle + math.pi), angle)
        turn = ew.negate(hold | finish) & p.rotate & (ew.fabs(angle) > p.rotate_min_angle)
        kappa = pursuit_curvature(x_c, y_c)
        v = direction * k_mov / ew.hypot(p.b_phi * kappa, 1.0)
        track = ew.negate(hold | finish | turn)
        omega = ew.select(finish, ew.copysign(speed, heading),
                          ew.select(turn, ew.copysign(speed, angle), v * kappa))
        law = ew.select_code(track, int(Law.TRACK),
                             ew.select_code(hold, int(Law.HOLD), int(Law.ROTATE)))
        return ew.select(track, v, 0.0), ew.select(hold, 0.0, omega), law
