"""The recovery engine: every replay of a recording, one array element per trial.

This is the one implementation of the recovery (paper sections 4–6; docs/design.md §6):
the projection (7), the law (14) on the motion exigency (5), the K_mov ramps, the jumps
between pieces (paper Fig. 5), the end, and the safety supervisor's path-side guards with
their reason texts. ``sirius replay`` runs it as a batch of one trial
(:class:`sirius_cli.recovery.Recovery`, fed from the bus); ``sirius batch`` runs it over
thousands of simulated chairs in lock step (:mod:`sirius_cli.fleet`). Each quantity of a
trial — leg, r, ṙ, last command, ramp and progress marks — is one element of an array, and
:meth:`RecoveryEngine.step` advances any subset of the trials (those that got an encoder
reading) at once. A step is pure computation: no I/O, no clock; the caller hands it the
time and the odometry pose of each trial and sends the command it returns.

The controllers are :class:`Follower` objects: :class:`PaperFollower` (the path follower,
over arrays) and :class:`PeerFollower` (Kanayama, pure pursuit: their laws over the same
arrays, judged by the same minimal-distance projection as the follower's, so every
controller meets the same guards).
"""

from __future__ import annotations

import dataclasses
import math
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol, TypeVar, cast

import numpy as np
from numpy.typing import NDArray

from sirius_cli import elementwise as ew
from sirius_cli.bound import Tube
from sirius_cli.config import RecoveryTuning, SiriusConfig
from sirius_cli.control import (
    Controller,
    PathFollower,
    Point,
    SolverSettings,
    Status,
    StepResult,
    distance,
    newton,
    start_r,
    step_values,
)
from sirius_cli.dynamics import coast, coasting_speed, lead_command, limit_command
from sirius_cli.elementwise import Code, Real, Truth
from sirius_cli.kinematics import arc_step, body_speeds, wheel_speeds
from sirius_cli.odometry import SPEED_WINDOW
from sirius_cli.path import PathModel, PathPoint, Piece, PieceStack, StackedGrids
from sirius_cli.peers import Kanayama, Peer, PurePursuit, piece_rows, stack_rows
from sirius_cli.planner import PlanLimits, plan_speeds, wheel_rates
from sirius_cli.records import Event, ReplayState
from sirius_cli.recovery import (
    SIGMA,
    StepOutput,
    Verdict,
    breached,
    end_tolerance,
    failure_reason,
    k_mov_at,
    limit_breach,
    measured_speed,
    mismatch_reason,
    motion_distance,
    overshoot_reason,
    progress_mark,
    remaining_in,
    stall_reason,
    tube_reason,
    verdict,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]
Poses = tuple[Real, Real, Real]
Pose = tuple[float, float, float]
Rows = int | IntArray
"""The trials a step is for: one trial's number — a replay, whose values are then floats, as
fast as :mod:`math` — or an array of them (the batch), whose values are arrays."""
Picked = TypeVar("Picked", Real, Rows)
"""A per-trial value, or trial number, of which :func:`_pick` takes some trials."""

COMPLETED = "completed"
ABORTED = "aborted"
INTERRUPTED = "interrupted"
ARRIVED = "reached the start of the recording"
"""The reason of a completed replay."""


# -- per-trial settings as arrays ---------------------------------------------------------------


_GAINS = ("k_phi", "b_phi", "tau_xy", "tau_phi", "k_mov")
_LIMITS = ("e_x_max", "e_y_max", "e_phi_max")
_TUNING = ("ramp_distance", "k_mov_min", "jump_distance", "jump_speed", "ramp_up_time",
           "encoder_timeout", "stall_time", "rest_distance", "response_time", "mismatch_speed",
           "mismatch_time")
_GEOMETRY = ("wheel_radius", "half_track", "counts_per_rad")
_CHAIR = ("motor_lag", "delay", "max_wheel_accel", "max_wheel_speed", "motor_lag_left",
          "max_wheel_accel_left")


class Settings:
    """The trials' settings, one array element per trial, under their config names.

    It stands in for :class:`~sirius_cli.config.Gains`, ``Limits``, ``RecoveryTuning``,
    ``RobotGeometry`` and ``ChairDynamics`` in the formulas, which read ``k_phi``,
    ``e_y_max``, ``jump_speed``, ``motor_lag`` … from it (each a float array).
    """

    k_phi: Real
    b_phi: Real
    tau_xy: Real
    tau_phi: Real
    k_mov: Real
    e_x_max: Real
    e_y_max: Real
    e_phi_max: Real
    ramp_distance: Real
    k_mov_min: Real
    jump_distance: Real
    jump_speed: Real
    ramp_up_time: Real
    encoder_timeout: Real
    stall_time: Real
    rest_distance: Real
    response_time: Real
    mismatch_speed: Real
    mismatch_time: Real
    wheel_radius: Real
    half_track: Real
    counts_per_rad: Real
    motor_lag: Real
    delay: Real
    max_wheel_accel: Real
    max_wheel_speed: Real
    wheel_lag: FloatArray
    wheel_accel: FloatArray
    weak_lag: Real
    weak_decel: Real
    end_brake: Real
    drive_lag: FloatArray
    drive_accel: FloatArray
    drive_tau: FloatArray
    drive_knee: FloatArray

    def __init__(self, columns: dict[str, Real]) -> None:
        self.columns = columns
        for name, values in columns.items():
            setattr(self, name, values)
        self._stack: tuple[FloatArray, dict[str, slice | int]] | None = None

    @classmethod
    def of(cls, configs: Sequence[SiriusConfig]) -> Settings:
        """The settings of ``configs``, in order.

        Read once per distinct configuration object (a batch's trials share them) and
        copied to its trials; what is computed from them, once per trial as before.
        """
        which, distinct = _distinct(configs)
        columns: dict[str, Real] = {}
        for section, names in (("gains", _GAINS), ("limits", _LIMITS),
                               ("recovery", _TUNING), ("geometry", _GEOMETRY),
                               ("chair", _CHAIR)):
            for name in names:
                columns[name] = np.array([getattr(getattr(c, section), name)
                                          for c in distinct], dtype=np.float64)[which]
        wheels = [c.chair for c in distinct]
        columns["wheel_lag"] = np.array([c.lags for c in wheels], dtype=np.float64).T[..., which]
        columns["wheel_accel"] = np.array([c.accels for c in wheels],
                                          dtype=np.float64).T[..., which]
        weaker = [c.chair.weaker() for c in distinct]
        columns["weak_lag"] = np.array([c.motor_lag for c in weaker], dtype=np.float64)[which]
        columns["weak_decel"] = np.array([c.max_wheel_accel * g.geometry.wheel_radius
                                          for c, g in zip(weaker, distinct, strict=True)]
                                         )[which]
        # the braking at k_mov_min (planner.motion_coast of each trial, without the delay:
        # the pose is a delay ahead): the ramp ends where a stop command lands the chair on
        # the fixed point
        columns["end_brake"] = coast(columns["k_mov_min"], columns["weak_lag"], 0.0,
                                     columns["weak_decel"])
        lag, accel = _drives(columns)
        tau = np.where(lag > 0.0, lag, 1.0)  # a lag of 0: no lag (see _drive)
        columns.update(drive_lag=lag, drive_accel=accel, drive_tau=tau, drive_knee=accel * tau)
        return cls(columns)

    def take(self, rows: IntArray | BoolArray) -> Settings:
        """The settings of the trials at ``rows`` (the last axis: trials): every column
        gathered at once from their stack (one row per trial-wide row), each a view of it."""
        if self._stack is None:
            values = [ew.as_array(v).reshape(-1, ew.as_array(v).shape[-1])
                      for v in self.columns.values()]
            places: dict[str, slice | int] = {}
            top = 0
            for name, value in zip(self.columns, values, strict=True):
                one = ew.as_array(self.columns[name]).ndim == 1
                places[name] = top if one else slice(top, top + len(value))
                top += len(value)
            self._stack = (np.concatenate(values), places)
        stack, places = self._stack
        picked = stack[:, rows]
        return Settings({name: picked[at] for name, at in places.items()})

    def row(self, trial: int) -> Settings:
        """The settings of one trial, as floats (the drives' as arrays of six)."""
        one: dict[str, Real] = {}
        for k, v in self.columns.items():
            values = ew.as_array(v)
            one[k] = values[:, trial] if values.ndim > 1 else float(values[trial])
        return Settings(one)


def _distinct(configs: Sequence[SiriusConfig]) -> tuple[IntArray, list[SiriusConfig]]:
    """The distinct configuration objects of ``configs`` (by identity, in first-seen order)
    and, for each config, its position among them."""
    places: dict[int, int] = {}
    distinct: list[SiriusConfig] = []
    which = np.empty(len(configs), dtype=np.intp)
    for k, config in enumerate(configs):
        place = places.get(id(config))
        if place is None:
            place = places[id(config)] = len(distinct)
            distinct.append(config)
        which[k] = place
    return which, distinct


def _drives(columns: dict[str, Real]) -> tuple[FloatArray, FloatArray]:
    """The lag (s) and acceleration limit (rad/s²) of the six wheel drives the engine models
    (rows: :data:`DRIVES`, each for the right wheel then the left), one column per trial:
    each wheel's from the ``[chair]`` table for the inner loop, and for the mismatch guard's
    band the drive with the delay folded into the lag, ``MODEL_SPREAD`` times faster and
    slower."""
    lag, late, accel = columns["wheel_lag"], columns["delay"], columns["wheel_accel"]
    spread = MODEL_SPREAD
    lags = np.vstack((lag, (lag + late) / spread, (lag + late) * spread))
    accels = np.vstack((accel, accel * spread, accel / spread))
    return lags, accels


# -- the controllers ----------------------------------------------------------------------------


class Previous(NamedTuple):
    """What a controller carries between steps, per trial: r, ṙ (1/s), the last (ν, ω)."""

    r: Real
    r_dot: Real
    nu: Real
    omega: Real


class Follower(Protocol):
    """A controller of the trials ``ids`` (one: floats; many: arrays): start each trial on a
    leg, then step it."""

    def open(self, stack: PieceStack, ids: Rows, legs: Rows, q: Poses, s: Settings) -> Real:
        """The r each trial starts its leg from (its end, r_max, the shared fixed point)."""
        ...

    def step(self, stack: PieceStack, ids: Rows, legs: Rows, q: Poses, prev: Previous,
             dt: Real, k_mov: Real, s: Settings) -> StepResult:
        """One control step of each trial; errors as the supervisor judges them (by (7))."""
        ...


@dataclass(frozen=True)
class PaperFollower:
    """The paper's path follower (:mod:`sirius_cli.control`) over arrays."""

    settings: SolverSettings = field(default_factory=SolverSettings)

    def open(self, stack: PieceStack, ids: Rows, legs: Rows, q: Poses, s: Settings) -> Real:
        """:meth:`PathFollower.start` from r_max: Newton's projection, or r_max if it fails."""
        r_end: Real = stack.r_max[legs]
        proj = newton(_path_of(stack, legs), q, r_end, s.k_phi, self.settings)
        return start_r(proj.r, proj.status, r_end)

    def step(self, stack: PieceStack, ids: Rows, legs: Rows, q: Poses, prev: Previous,
             dt: Real, k_mov: Real, s: Settings) -> StepResult:
        """:func:`~sirius_cli.control.control_step`, over arrays or (one trial) floats."""
        proj = newton(_path_of(stack, legs), q, prev.r + prev.r_dot * dt, s.k_phi,
                      self.settings)
        return step_values(proj, s, SIGMA, k_mov, (prev.nu, prev.omega), self.settings)


def _path_of(stack: PieceStack, legs: Rows) -> Callable[[Real], Point]:
    """The path of each trial's leg as a function of r: one piece's scalar
    :meth:`Piece.point` for one trial, the stacked tables for many.

    Typed as taking either kind of r: it is called with the kind of ``legs`` (a float r for
    one leg, arrays for many), which the type checker cannot follow through the engine.
    """
    if isinstance(legs, np.ndarray):
        return cast("Callable[[Real], Point]", stack.at(legs))
    return cast("Callable[[Real], Point]", stack.pieces[int(legs)].point)


@dataclass
class PeerFollower:
    """A peer of :mod:`sirius_cli.peers` (Kanayama, pure pursuit) over floats or arrays.

    Its command is its own (:meth:`~sirius_cli.peers.Peer.values`, the same formulas for one
    trial and for many); its errors are those of the minimal-distance projection (7),
    Newton's (:func:`~sirius_cli.control.newton`) from the judge r of each trial's previous
    step (at first from the peer's own r), so a peer is judged — and logged — as the
    follower is, and where that projection fails the step fails with its status (loss of
    uniqueness is a guard for every controller). The judge r are one array element per
    trial, NaN until a trial's first judged step; :meth:`open` resets them.
    """

    peer: Peer
    settings: SolverSettings = field(default_factory=SolverSettings)
    _judge: FloatArray = field(default_factory=lambda: np.zeros(0), init=False, repr=False)

    def open(self, stack: PieceStack, ids: Rows, legs: Rows, q: Poses, s: Settings) -> Real:
        """Each trial starts its leg at r_max (:meth:`~sirius_cli.peers.Kanayama.start` from
        ``r_guess`` = r_max), unjudged."""
        size = int(np.max(ids)) + 1
        if size > len(self._judge):
            self._judge = np.concatenate((self._judge, np.full(size - len(self._judge), np.nan)))
        self._judge[ids] = np.nan
        r_end: Real = stack.r_max[legs]
        return r_end if isinstance(legs, np.ndarray) else float(r_end)

    def step(self, stack: PieceStack, ids: Rows, legs: Rows, q: Poses, prev: Previous,
             dt: Real, k_mov: Real, s: Settings) -> StepResult:
        """The peer's step of each trial, judged by the projection (7)."""
        path = _path_of(stack, legs)
        r_max: Real
        if isinstance(legs, np.ndarray):
            rows, r_max = stack_rows(stack, legs), ew.as_array(stack.r_max[legs])
        else:
            rows, r_max = piece_rows(stack.pieces[int(legs)]), float(stack.r_max[legs])
        own = self.peer.values(path, rows, r_max, q, prev.r, dt, SIGMA, k_mov)
        return self._judged(path, ids, q, own, s.k_phi)

    def _judged(self, path: Callable[[Real], Point], ids: Rows, q: Poses, own: StepResult,
                k_phi: Real) -> StepResult:
        """``own`` with the errors and d_q (6) of the projection (7), or its failure."""
        judge: Real = self._judge[ids]
        seed = ew.select(ew.isfinite(judge), judge, own.r)
        proj = newton(path, q, seed, k_phi, self.settings)
        judged: Truth = (own.status == int(Status.OK)) | (own.status == int(Status.END))
        projected: Truth = proj.status == int(Status.OK)
        ok = judged & projected
        self._judge[ids] = ew.select(ok, proj.r, judge)
        d_q = distance(proj.e_x, proj.e_y, proj.e_phi, k_phi)
        return own._replace(
            e_x=ew.select(ok, proj.e_x, own.e_x), e_y=ew.select(ok, proj.e_y, own.e_y),
            e_phi=ew.select(ok, proj.e_phi, own.e_phi), d_q=ew.select(ok, d_q, own.d_q),
            status=ew.select_code(judged & ew.negate(projected), proj.status, own.status))


def follower_for(controller: Controller) -> Follower:
    """The engine's follower for a controller: the path follower, or a peer."""
    if isinstance(controller, PathFollower):
        return PaperFollower(controller.settings)
    if isinstance(controller, Kanayama | PurePursuit):
        return PeerFollower(controller)
    raise TypeError(f"the recovery engine has no follower for {type(controller).__name__}")


# -- motion-distance tables ---------------------------------------------------------------------


@dataclass
class MotionTables:
    """Every leg's motion-distance table m(r) (:func:`~sirius_cli.recovery.motion_distance`)
    and planned motion K_mov(r) (:mod:`sirius_cli.planner`), stacked, to look up each
    trial's distance left to its fixed point and its planned motion at once.

    ``plans``: one row of planned K_mov (m/s) on the stacked grid per distinct
    :class:`~sirius_cli.planner.PlanLimits`.
    """

    grids: StackedGrids
    metres: FloatArray
    slope: FloatArray
    end: FloatArray
    plans: FloatArray

    @classmethod
    def of(cls, stack: PieceStack, b_phi: float, limits: Sequence[PlanLimits]) -> MotionTables:
        """The tables of the stack's pieces for exigency weight b_φ (m), planned for each of
        ``limits``."""
        tables = [motion_distance(piece, b_phi) for piece in stack.pieces]
        slope = np.array([m[1] / g[1] for g, m in tables])
        plans = np.array([np.concatenate([_leg_plan(piece, g, m, lim)
                                          for piece, (g, m) in zip(stack.pieces, tables,
                                                                   strict=True)])
                          for lim in limits]).reshape(len(limits), -1)
        return cls(StackedGrids(tuple(g for g, _ in tables)),
                   np.concatenate([m for _, m in tables]), slope,
                   np.array([m[-1] for _, m in tables]), plans)

    def interval(self, leg: Rows, r: Real, hint: IntArray | None = None) -> Rows:
        """The stacked index of the grid interval holding r on each leg (one leg: an int),
        as :meth:`StackedGrids.interval` finds it (r off the grid: its first or last).

        ``hint``: a stacked index per trial, such as the interval of its last r; where it
        holds r it is the answer, and only the other trials are searched (the same
        indices: the hint is checked, not trusted)."""
        grids = self.grids
        if not isinstance(leg, np.ndarray):
            return int(grids.first[leg]) + grids.interval_of(leg, ew.as_float(r))
        x = ew.as_array(r)
        if hint is None:
            found: IntArray = grids.first[leg] + grids.interval(leg, x)
            return found
        first, last = grids.first[leg], grids.last[leg]
        local = hint - first
        on_leg = (local >= 0) & (local <= last)
        k = np.where(on_leg, hint, first)
        g = grids.values
        holds = on_leg & ((local == 0) | (g[k] <= x)) & ((local == last) | (x < g[k + 1]))
        if not holds.all():
            miss = np.flatnonzero(~holds)
            k[miss] = first[miss] + grids.interval(leg[miss], x[miss])
        return k

    def tube_radii(self, tubes: Sequence[Tube], pieces: Sequence[Piece]) -> FloatArray:
        """The d_q (m) the recovery may have at each point of the stacked grid: inf, or the
        radius of the tubes ``check`` certified there (the least where they overlap). A
        tube covers the grid points of its stretch and the one on either side, so every
        grid interval that meets the stretch has it at an end (:meth:`tube_radius`)."""
        radii = np.full(len(self.grids.values), np.inf)
        leg_of = {piece.index: leg for leg, piece in enumerate(pieces)}
        for tube in tubes:
            leg = leg_of[tube.piece]
            first = int(self.grids.first[leg])
            grid = self.grids.grids[leg]
            lo = max(int(np.searchsorted(grid, tube.r_start, side="right")) - 1, 0)
            hi = min(int(np.searchsorted(grid, tube.r_end, side="left")), len(grid) - 1)
            span = slice(first + lo, first + hi + 1)
            radii[span] = np.minimum(radii[span], tube.radius)
        return radii

    def tube_radius(self, radii: FloatArray, leg: Rows, r: Real, k: Rows | None = None) -> Real:
        """The d_q (m) the recovery may have at r on each leg (:meth:`tube_radii`): the
        lesser of its grid interval's ends (``k``: the :meth:`interval` of r, if known)."""
        k = self.interval(leg, r) if k is None else k
        if isinstance(k, np.ndarray):
            return np.minimum(radii[k], radii[k + 1])
        return min(float(radii[k]), float(radii[k + 1]))

    def remaining(self, leg: Rows, r: Real, k: Rows | None = None) -> Real:
        """:func:`~sirius_cli.recovery.remaining_in` of each trial on its leg, m (``k``:
        the :meth:`interval` of r, if known)."""
        k = self.interval(leg, r) if k is None else k
        g, m = self.grids.values, self.metres
        return remaining_in(r, (g[k], g[k + 1]), (m[k], m[k + 1]), self.slope[leg],
                            (self.grids.end[leg], self.end[leg]))

    def planned(self, plan: Rows, leg: Rows, r: Real, hint: IntArray | None = None) -> Real:
        """Each trial's planned K_mov at r on its leg (plan row ``plan``), m/s: linear
        between grid points, the end values past the ends (``hint``: :meth:`interval`'s)."""
        inside = ew.clip(r, 0.0, self.grids.end[leg])
        k = self.interval(leg, inside, hint)
        g = self.grids.values
        share: Real = (inside - g[k]) / (g[k + 1] - g[k])
        low: Real
        high: Real
        low, high = self.plans[plan, k], self.plans[plan, k + 1]
        return low + (high - low) * share


def _leg_plan(piece: Piece, grid: FloatArray, metres: FloatArray,
              limits: PlanLimits) -> FloatArray:
    """The planned K_mov on a leg's grid (r increasing), travelled from r_max to 0.

    Planned on every ``PLAN_STRIDE``-th grid point (a quarter sample: the plan is smooth at
    that scale) and interpolated back; kept per piece and limits, since every replay and
    batch trial of a recording asks for the same plans.
    """
    known = _PLANS.setdefault(piece, {})
    if limits not in known:
        coarse = np.unique(np.append(np.arange(0, len(grid), PLAN_STRIDE), len(grid) - 1))
        points = piece.points(grid[coarse])
        rates = wheel_rates(points.nu, points.omega, limits)
        travel = (metres[-1] - metres[coarse])[::-1]
        planned = plan_speeds(travel, (rates[0][::-1], rates[1][::-1]), limits)[::-1]
        known[limits] = np.interp(metres, metres[coarse], planned)
    return known[limits]


PLAN_STRIDE = 2
"""Grid points (of eight per sample) per point of the K_mov plan."""
_PLANS: weakref.WeakKeyDictionary[Piece, dict[PlanLimits, FloatArray]] = (
    weakref.WeakKeyDictionary())
"""The plans made so far, per piece (forgotten with the piece)."""


# -- one step's result --------------------------------------------------------------------------


@dataclass(frozen=True)
class EngineStep:
    """What one :meth:`RecoveryEngine.step` did for the trials ``ids``.

    Arrays, one element per trial; floats (ints, bools) for a step of one trial number.
    ``values``: the controller's step (errors, the law's (ν, ω), r …); ``k_mov``
    the whole motion used, m/s; ``law_wheels``: the wheel speeds the law asks for,
    θ̇ = (ν ± d ω)/R, rad/s; ``command``: the wheel-speed command to send — the law's
    speeds led by the inner loop so the chair's wheels realise them — rad/s, zero where
    ``done``; ``code``: each trial's :class:`~sirius_cli.recovery.Verdict`; ``done``: the
    trial ended (completed or aborted) — send zero and step it no more; ``legs``: the leg
    each trial was on (before a jump); ``started``/``ramped``/``jumped``: the trial started,
    began ramping down, or jumped to its next leg at this step.
    """

    ids: Rows
    values: StepResult
    k_mov: Real
    law_wheels: tuple[Real, Real]
    command: tuple[Real, Real]
    code: Code
    done: Truth
    legs: Rows
    stalled: Real
    started: Truth
    ramped: Truth
    jumped: Truth


# -- the engine ---------------------------------------------------------------------------------


_COLUMNS = ("r", "r_dot", "nu", "omega", "leg_start", "t_prev", "px", "py", "pphi", "since",
            "remaining", "theta_t", "leg_metres")
_WHEELS = ("residual", "measured", "sent", "theta")
"""Per-wheel rows (2, N), right and left, one column per trial: the filtered residual of
the measured speed outside the mismatch guard's band; the measured speed; the last command
sent (rad/s); and the last measured wheel angle (rad)."""
DRIVES = ("model", "fast", "slow")
"""The modelled drives, each for both wheels (right, left), one above the other in the
engine's ``drives`` (6, N) array of wheel speeds (rad/s), one column per trial: the inner
loop's model at t + delay, and the guard's band of speeds now (the drive ``MODEL_SPREAD``
times faster and slower than the model). Wheels and drives are rows, trials the long
contiguous axis, so a per-trial value broadcasts against them along whole rows."""
_SENT = np.array([0, 1] * len(DRIVES), dtype=np.intp)
"""The command's rows for each of the six drives."""
MODEL_SPREAD = 2.0
"""How far off the ``[chair]`` model the guard still expects a chair to be: lag and delay
up to this factor shorter or longer, acceleration this factor higher or lower — wide
enough for any table within ±50 % of the chair, narrow enough for a blocked wheel."""
RESIDUAL_TIME = 0.1
"""s: time constant of the low-pass filter on the mismatch guard's residual."""
MISMATCH_SHARE = 0.2
"""The guard's bound grows by this share of the expected wheel speed."""
PERIOD = (0.005, 0.05)
"""s: the range of control periods the inner loop's lead assumes (the last step's)."""


@dataclass
class RecoveryEngine:
    """The recovery of ``model`` for trials with settings ``configs`` (module docstring).

    Parameters
    ----------
    model
        The recording's path model; its pieces are followed in reverse
        (:meth:`PathModel.recovery_order`), each towards decreasing r.
    configs
        One configuration per trial (gains, limits, recovery thresholds, geometry, the
        ``[chair]`` model); the trials must share b_φ (the motion-distance tables depend
        on it).
    follower
        The controller of every trial.
    tubes
        Where ``sirius check`` certified a stretch only for small errors
        (:attr:`sirius_cli.bound.CheckReport.tubes`): the braking neighbourhood a leg
        leaves a fixed point through, or a stretch inside a piece; on it the recovery aborts
        when d_q exceeds the tube's radius.
    """

    model: PathModel
    configs: Sequence[SiriusConfig]
    follower: Follower
    tubes: Sequence[Tube] = ()
    stack: PieceStack = field(init=False)
    tables: MotionTables = field(init=False)
    settings: Settings = field(init=False)
    _cols: dict[str, FloatArray] = field(init=False)
    _wheels: dict[str, FloatArray] = field(init=False)
    _drives: FloatArray = field(init=False)
    _rows: dict[int, Settings] = field(init=False, default_factory=dict)
    _radii: FloatArray = field(init=False)
    _subset: tuple[IntArray, Settings] | None = field(init=False, default=None)
    _leg: IntArray = field(init=False)
    _cell: IntArray = field(init=False)
    _every: IntArray | None = field(init=False, default=None)
    """The trials of the step under way when they are every trial in order (see _wide)."""
    """Each trial's motion-table interval (:meth:`MotionTables.interval`) of its last r."""
    _plan: IntArray = field(init=False)
    _jumps: IntArray = field(init=False)
    _flags: dict[str, BoolArray] = field(init=False)
    _best: FloatArray = field(init=False)
    _off: FloatArray = field(init=False)

    def __post_init__(self) -> None:
        self.stack = PieceStack(self.model.recovery_order())
        b_phi = {c.gains.b_phi for c in self.configs}
        if len(b_phi) > 1:
            raise ValueError(f"trials of one engine must share b_phi, not {sorted(b_phi)}")
        which, configs = _distinct(self.configs)  # the limits once per configuration object
        limits = [PlanLimits.of(c) for c in configs]
        distinct = list(dict.fromkeys(limits))
        self._plan = np.array([distinct.index(lim) for lim in limits], dtype=np.intp)[which]
        self.tables = MotionTables.of(self.stack, b_phi.pop() if b_phi else 0.25, distinct)
        self.settings = Settings.of(self.configs)
        n = len(self.configs)
        self._cols = {name: np.zeros(n) for name in _COLUMNS}
        self._wheels = {name: np.zeros((2, n)) for name in _WHEELS}
        self._drives = np.zeros((2 * len(DRIVES), n))
        self._best = np.full(n, np.inf)
        self._off = np.full(n, np.nan)
        self._leg = np.zeros(n, dtype=np.intp)
        self._cell = np.zeros(n, dtype=np.intp)
        self._jumps = np.zeros(n, dtype=np.intp)
        self._radii = self.tables.tube_radii(self.tubes, self.stack.pieces)
        self._flags = {name: np.zeros(n, dtype=bool)
                       for name in ("started", "moved", "ramping", "measured")}

    @property
    def legs(self) -> int:
        """How many pieces a recovery goes through."""
        return len(self.stack.pieces)

    def jumps(self, trial: int) -> int:
        """How many jumps trial ``trial`` has made."""
        return int(self._jumps[trial])

    def r(self, trial: int) -> float:
        """Trial ``trial``'s path parameter now (after a jump: on its new leg)."""
        return float(self._cols["r"][trial])

    def piece_index(self, leg: int) -> int:
        """The recording's piece number of leg ``leg`` (legs count in recovery order)."""
        return self.stack.pieces[leg].index

    def step(self, ids: Rows, t: Real, q: Poses,
             wheels: tuple[Real, Real] | None = None) -> EngineStep:
        """One control step of the trials ``ids`` at recovery times ``t`` (s), poses ``q``.

        ``ids``: an array of trial numbers, with ``t``, ``q`` and ``wheels`` arrays of theirs;
        or one trial's number, with floats (a replay: the same formulas on floats, as fast as
        :mod:`math`; the step's values are then floats too). ``wheels``: the measured wheel
        angles (θ_R, θ_L) from the encoders, rad, for the model-mismatch guard (``None``: not
        measured, the guard cannot trip). The first step of a trial starts it on its first
        leg from that leg's end; a trial whose step is ``done`` must not be stepped again.
        """
        s = self._settings(ids)
        started = ew.negate(self._flags["started"][ids])
        if ew.any_true(started):
            self._open(_pick(ids, started), _pick(self._leg[ids] * 0, started),
                       _pick(t, started), _pick_pose(q, started), _pick_settings(s, started))
            self._flags["started"][ids] = True
            self._cols["t_prev"][ids] = ew.select(started, t, self._cols["t_prev"][ids])
        legs = self._leg[ids]
        dt = t - self._cols["t_prev"][ids]
        mismatched = self._watch(ids, s, t, dt, wheels)
        speed, k_mov, ramped = self._inputs(ids, legs, s, t, q)
        values = self._follow(ids, legs, s, t, q, self._ahead(ids, s, q), k_mov)
        h = ew.clip(ew.select(dt > 0.0, dt, PERIOD[0] * 2.0), *PERIOD)  # the next period's
        code, stalled = self._supervise(ids, legs, s, t, values, speed, mismatched, h)
        last = legs == self.legs - 1
        done = (code != int(Verdict.GO)) & ((code != int(Verdict.ARRIVED)) | last)
        jumped = (code == int(Verdict.ARRIVED)) & ew.negate(done)
        if ew.any_true(jumped):
            self._jumps[_pick(ids, jumped)] += 1
            self._open(_pick(ids, jumped), _pick(legs, jumped) + 1, _pick(t, jumped),
                       _pick_pose(q, jumped), _pick_settings(s, jumped))
        law = wheel_speeds(values.nu, values.omega, s.wheel_radius, s.half_track)
        command = self._lead(ids, s, h, law, done)
        return EngineStep(ids, values, k_mov, law, command, code, done, legs, stalled,
                          started, ramped, jumped)

    def _settings(self, ids: Rows) -> Settings:
        """The settings of the trials ``ids`` (one trial's as floats, kept)."""
        if not isinstance(ids, np.ndarray):
            if ids not in self._rows:
                self._rows[ids] = self.settings.row(ids)
            return self._rows[ids]
        n = len(self.configs)
        every = len(ids) == n and (n == 1 or bool(ids[0] == 0 and ids[-1] == n - 1
                                                  and np.all(np.diff(ids) == 1)))
        self._every = ids if every else None
        if every:
            return self.settings
        last = self._subset
        if last is None or not np.array_equal(last[0], ids):  # the same trials as last time
            last = self._subset = (ids.copy(), self.settings.take(ids))
        return last[1]

    def reason(self, step: EngineStep, j: int) -> tuple[str, str]:
        """(outcome, reason) of the trial at position ``j`` of a ``done`` step (0 for a
        step of one trial)."""
        kind = Verdict(int(_at(step.code, j)))
        leg, trial = int(_at(step.legs, j)), int(_at(step.ids, j))
        piece, v = self.piece_index(leg), step.values
        r = float(_at(v.r, j))
        if kind is Verdict.ARRIVED:
            return COMPLETED, ARRIVED
        if kind is Verdict.FAILED:
            return ABORTED, failure_reason(Status(int(_at(v.status, j))), r, piece)
        if kind is Verdict.STALLED:
            return ABORTED, stall_reason(piece, float(_at(step.stalled, j)))
        if kind is Verdict.MISMATCH:
            return ABORTED, self._mismatch(trial)
        if kind is Verdict.TUBE:
            radius = self.tables.tube_radius(self._radii, leg, r)
            return ABORTED, tube_reason(piece, float(_at(v.d_q, j)), ew.as_float(radius))
        limits = self.configs[trial].limits
        if kind is Verdict.OVERSHOT:
            left = float(self.tables.remaining(leg, r))
            return ABORTED, overshoot_reason(piece, -left, limits.e_x_max)
        return ABORTED, f"{limit_breach(_trial_step(v, j), self.configs[trial])} on piece {piece}"

    def _mismatch(self, trial: int) -> str:
        """The mismatch guard's reason for ``trial``: the wheel furthest off its model."""
        w = self._wheels
        side = int(np.argmax(np.abs(w["residual"][:, trial])))
        lasted = float(self._cols["t_prev"][trial] - self._off[trial])
        ends = sorted((float(self._drives[2 + side, trial]),
                       float(self._drives[4 + side, trial])))
        return mismatch_reason(("right", "left")[side], float(w["measured"][side, trial]),
                               (ends[0], ends[1]), lasted)

    # -- parts of a step ------------------------------------------------------------------------

    def _inputs(self, ids: Rows, legs: Rows, s: Settings, t: Real,
                q: Poses) -> tuple[Real, Real, Truth]:
        """The measured speed (m/s; inf at the first step), K_mov (m/s: the ramps and the
        plan, whichever is lower), and which trials began to ramp down (their previous r
        came within ``ramp_distance`` of the point)."""
        c = self._cols
        t_prev = c["t_prev"][ids]
        moving = self._flags["moved"][ids] & (t > t_prev)
        before = (c["px"][ids], c["py"][ids], c["pphi"][ids])
        speed = ew.select(moving, measured_speed(q, before, ew.select(moving, t - t_prev, 1.0),
                                                 s.b_phi), math.inf)
        # of the previous step's r (or the leg's start), less the braking at k_mov_min
        remaining = c["remaining"][ids] - s.end_brake
        ramped = ew.negate(self._flags["ramping"][ids]) & (remaining < s.ramp_distance)
        self._flags["ramping"][ids] = self._flags["ramping"][ids] | ramped
        ramps = k_mov_at(remaining, t - c["leg_start"][ids], s.k_mov, s)
        planned = self.tables.planned(self._plan[ids], legs, c["r"][ids], self._hint(ids))
        return speed, ew.minimum(ew.minimum(ramps, planned), self._rest_cap(ids, legs, s)), ramped

    def _rest_cap(self, ids: Rows, legs: Rows, s: Settings) -> Real:
        """On the last leg, K_mov no faster than the speed from which the weaker wheel's
        braking ends on the start (:func:`~sirius_cli.dynamics.coasting_speed` of the distance
        left, not below ``k_mov_min``): a sluggish chair's coast outgrows the ramp's stop, and
        would carry it past the start before it is slow enough to end (m/s; inf elsewhere)."""
        reach = coasting_speed(self._cols["remaining"][ids], s.weak_lag, s.weak_decel)
        return ew.select(legs == self.legs - 1, ew.maximum(reach, s.k_mov_min), math.inf)

    def _follow(self, ids: Rows, legs: Rows, s: Settings, t: Real, q: Poses,
                ahead: Poses, k_mov: Real) -> StepResult:
        """The controller's step at the pose ``ahead`` (where the command will act), kept as
        the next step's previous state; ``q`` is the measured pose."""
        c = self._cols
        prev = Previous(c["r"][ids], c["r_dot"][ids], c["nu"][ids], c["omega"][ids])
        values = self.follower.step(self.stack, ids, legs, ahead, prev, t - c["t_prev"][ids],
                                    k_mov, s)
        self._put(ids, t_prev=t, px=q[0], py=q[1], pphi=q[2], r=values.r, r_dot=values.r_dot,
                  nu=values.nu, omega=values.omega)
        self._flags["moved"][ids] = True
        return values

    def _supervise(self, ids: Rows, legs: Rows, s: Settings, t: Real, values: StepResult,
                   speed: Real, mismatched: Truth, h: Real) -> tuple[Code, Real]:
        """Each step's :class:`Verdict` and the seconds since its last progress (``h``: the
        next step's period, s)."""
        v = values
        k = self.tables.interval(legs, v.r, self._hint(ids))
        self._cell[ids] = k
        remaining = self.tables.remaining(legs, v.r, k)
        best, since = progress_mark(self._best[ids], self._cols["since"][ids], t, remaining)
        self._best[ids] = best
        self._put(ids, since=since, remaining=remaining)
        breach = breached(v.e_x, v.e_y, v.e_phi, v.d_q, v.nu, v.omega, s, s.k_phi)
        outside: Truth = False
        if self.tubes:  # where check certified the path only for small errors
            outside = v.d_q > self.tables.tube_radius(self._radii, legs, v.r, k)
        # a jump goes on driving: it waits for the chair to be within jump_distance; the end
        # stops it: it comes when a zero command lets the chair coast to within rest_distance
        # and no nearer than stopping a period later would (end_tolerance)
        last = legs == self.legs - 1
        within = ew.select(last, end_tolerance(s.rest_distance, speed, h), s.jump_distance)
        coasting = ew.select(last, self._coast(ids, s) if ew.any_true(last) else 0.0, 0.0)
        code = verdict(v.status, breach, t - since, remaining, speed, s, s.e_x_max, coasting,
                       mismatched, within, outside)
        return code, t - since

    # -- the inner loop and the mismatch guard ---------------------------------------------------

    def _watch(self, ids: Rows, s: Settings, t: Real, dt: Real,
               wheels: tuple[Real, Real] | None) -> Truth:
        """Advance the wheel drives' models over ``dt`` with the command last sent; whether
        each trial's wheels have been off the model's prediction for ``mismatch_time``.

        The inner loop's model runs ``delay`` ahead (the command sent now acts then). The
        guard runs the same drive with the delay folded into the lag, ``MODEL_SPREAD``
        times faster and slower than the table says (:data:`DRIVES`): a measured speed
        between the two is expected; how far it falls outside, through a low-pass filter (so
        encoder steps and frame jitter do not count), is the mismatch — a blocked wheel, or
        a ``[chair]`` table far from the chair's.
        """
        w, h, at = self._wheels, dt, self._wide(ids)
        drives = _drive(self._drives[:, at], w["sent"][:, at][_SENT], h, s)
        self._drives[:, at] = drives
        low = np.minimum(drives[2:4], drives[4:])
        high = np.maximum(drives[2:4], drives[4:])
        if wheels is None:
            return self._flags["measured"][ids] & False
        theta = _pair(wheels)
        # the wheel speed over at least SPEED_WINDOW since the last estimate: frames that come
        # in a burst (an adapter's batch, a catch-up after a stall) are microseconds apart,
        # and a count over such a gap is no speed
        before = self._flags["measured"][ids]
        window = t - self._cols["theta_t"][ids]
        seen = before & (window >= SPEED_WINDOW)
        middle = 0.5 * (low + high)
        held = np.where(before, w["measured"][:, at], middle)  # wheel rows: arrays
        measured = np.where(seen, (theta - w["theta"][:, at])
                            / ew.select(seen, window, 1.0), held)
        outside = measured - np.minimum(np.maximum(measured, low), high)  # 0 inside the band
        blend = h / (RESIDUAL_TIME + h)
        residual = w["residual"][:, at] + blend * (outside - w["residual"][:, at])
        fresh = seen | ew.negate(before)  # a new reference for the next estimate
        w["theta"][:, at] = np.where(fresh, theta, w["theta"][:, at])
        self._cols["theta_t"][ids] = ew.select(fresh, t, self._cols["theta_t"][ids])
        w["measured"][:, at], w["residual"][:, at] = measured, residual
        self._flags["measured"][ids] = True
        beyond = np.abs(residual) > s.mismatch_speed + MISMATCH_SHARE * np.abs(middle)
        off: Truth = beyond[0] | beyond[1]
        off_since = self._off[ids]
        since = ew.select(off, ew.select(np.isnan(off_since), t, off_since), math.nan)
        self._off[ids] = since
        return off & (t - since >= s.mismatch_time)

    def _ahead(self, ids: Rows, s: Settings, q: Poses) -> Poses:
        """The pose each chair will have when the command sent now acts, ``delay`` seconds
        ahead: the odometry pose moved on by the wheels' mean speed over that time (measured
        now and modelled then), exactly along the arc (:func:`arc_step`). The law is stepped
        there, so its command suits the pose it will act from (a Smith predictor); with no
        delay it is the pose itself."""
        at = self._wide(ids)
        turned = 0.5 * (self._wheels["measured"][:, at] + self._drives[:2, at]) * s.delay
        ds, dphi = body_speeds(turned[0], turned[1], s.wheel_radius, s.half_track)
        return arc_step(q[0], q[1], q[2], ds, dphi)

    def _coast(self, ids: Rows, s: Settings) -> Real:
        """How far each chair still moves after a zero command sent now (motion distance,
        m) beyond the pose a delay ahead that its r and ``remaining`` are of (where the
        command acts, :meth:`_ahead`): each wheel braked from its modelled speed then through
        its lag and acceleration limit (:func:`~sirius_cli.dynamics.coast` without the delay,
        which the pose ahead has travelled), the two wheel angles as a motion."""
        model: FloatArray = self._drives[:2, self._wide(ids)]
        turned = np.copysign(coast(model, s.wheel_lag, 0.0, s.wheel_accel), model)
        right: Real = turned[0]
        left: Real = turned[1]
        ds, dphi = body_speeds(right, left, s.wheel_radius, s.half_track)
        return ew.hypot(ds, s.b_phi * dphi)

    def _lead(self, ids: Rows, s: Settings, h: Real, law: tuple[Real, Real],
              done: Truth) -> tuple[Real, Real]:
        """The command that makes the modelled wheels realise the law's speeds over the
        next ``h`` s (:func:`~sirius_cli.dynamics.lead_command`), within the wheel speed
        limit; zero where the trial ended. Kept as the command sent."""
        lag, accel = s.wheel_lag, s.wheel_accel  # wheel rows
        cap = accel * (lag + s.delay)
        at = self._wide(ids)
        model: Real = self._drives[:2, at]  # wheel rows, (2, N) or (2,) for one trial
        led = lead_command(model, _pair(law), h, lag, s.response_time, cap)
        assert isinstance(led, np.ndarray)  # wheel rows, as the model
        right, left = limit_command(led[0], led[1], s.max_wheel_speed)
        right, left = ew.select(done, 0.0, right), ew.select(done, 0.0, left)
        self._wheels["sent"][:, at] = _pair((right, left))
        return right, left

    # -- legs -----------------------------------------------------------------------------------

    def _open(self, ids: Rows, legs: Rows, t: Real, q: Poses, s: Settings) -> None:
        """Start following ``legs`` from their ends (the shared fixed point)."""
        r = self.follower.open(self.stack, ids, legs, q, s)
        self._leg[ids] = legs
        self._best[ids] = np.inf
        self._flags["ramping"][ids] = False
        k = self.tables.interval(legs, r)
        self._cell[ids] = k
        remaining = self.tables.remaining(legs, r, k)
        self._put(ids, r=r, r_dot=0.0, nu=0.0, omega=0.0, leg_start=t, since=0.0,
                  remaining=remaining, leg_metres=remaining)

    def _wide(self, ids: Rows) -> Rows | slice:
        """``ids`` as an index of the wheel and drive rows: a slice when they are every
        trial in order, so that reading the rows gives views rather than gathered copies
        (the step reads each before writing it, as for one trial's views)."""
        return slice(None) if ids is self._every else ids

    def _hint(self, ids: Rows) -> IntArray | None:
        """The trials' intervals of their last r, to look the next one up from (arrays)."""
        return self._cell[ids] if isinstance(ids, np.ndarray) else None

    def _put(self, ids: Rows, **values: Real) -> None:
        for name, value in values.items():
            self._cols[name][ids] = value


def _drive(speed: FloatArray, command: FloatArray, dt: Real, s: Settings) -> FloatArray:
    """The modelled wheel speeds after ``dt`` s of ``command``: the speed of
    :func:`~sirius_cli.dynamics.motor_response` without brake, bit for bit (tested), for
    the drives' lags τ (``s.drive_tau``) and acceleration limits A; a wheel of no lag takes
    the command at once.

    The speed alone, as the engine needs it, and with the trials' A τ (``s.drive_knee``)
    kept: a ramp at A while the error exceeds A τ, then the exponential approach. With no
    brake, a wheel is "braked" (to +0.0) only where the target is zero and the speed left is
    ±0 already: ``+ 0.0`` turns −0.0 into that +0.0 and changes no other value.
    """
    error = command - speed
    gain = np.minimum(np.maximum(np.abs(error) - s.drive_knee, 0.0), s.drive_accel * dt)
    jump = np.copysign(gain, error)  # the ramp's speed change, rad/s
    decay = np.exp(-(dt - gain / s.drive_accel) / s.drive_tau)  # over the rest of dt
    after: FloatArray = (command - (error - jump) * decay) + 0.0
    lagged = s.drive_lag > 0.0
    if lagged.all():
        return after
    out: FloatArray = np.where(lagged, after, np.where(dt > 0.0, command, speed))
    return out


def _pair(values: tuple[Real, Real]) -> FloatArray:
    """A (right, left) pair as wheel rows: (2, N) from arrays, (2,) from floats."""
    if isinstance(values[0], np.ndarray):
        return np.vstack(values)
    return np.array(values, dtype=np.float64)


def _at(value: Real | Code, j: int) -> float:
    """Element ``j`` of a step's value (an array), or the value itself (one trial's)."""
    if isinstance(value, np.ndarray):
        element: float = value[j]
        return element
    return value


def _trial_step(values: StepResult, j: int) -> StepResult[float]:
    """The step of the trial at position ``j`` of a step's ``values``, as floats."""
    des = PathPoint(*(float(_at(value, j)) for value in values.des))
    r, r_dot, e_x, e_y, e_phi, d_q, nu, omega, d = (float(_at(value, j)) for value in values[:9])
    return StepResult(r, r_dot, e_x, e_y, e_phi, d_q, nu, omega, d, int(_at(values.status, j)),
                      int(_at(values.law, j)), des)


def _pick(value: Picked, rows: Truth) -> Picked:
    """The ``rows`` (a mask) of an array; a single trial's value as it is (its mask, a
    bool, is true where this is asked)."""
    return value[rows] if isinstance(value, np.ndarray) else value


def _pick_pose(q: Poses, rows: Truth) -> Poses:
    return _pick(q[0], rows), _pick(q[1], rows), _pick(q[2], rows)


def _pick_settings(s: Settings, rows: Truth) -> Settings:
    return s.take(rows) if isinstance(rows, np.ndarray) else s


# -- one replay ---------------------------------------------------------------------------------


@dataclass
class Recovery:
    """One replay: the engine with a single trial, its steps as log records and events.

    Parameters
    ----------
    path
        The recorded path; recovery goes through :meth:`PathModel.recovery_order`.
    controller
        The path follower (:class:`sirius_cli.control.PathFollower`) or a peer.
    config
        Gains (``k_mov`` nominal, K_φ, b_φ), limits, geometry and the ramp and jump
        thresholds (``config.recovery``).
    tubes
        :attr:`RecoveryEngine.tubes`.
    """

    path: PathModel
    controller: Controller
    config: SiriusConfig
    tubes: tuple[Tube, ...] = ()
    finished: bool = field(init=False, default=False)
    _engine: RecoveryEngine = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._engine = RecoveryEngine(self.path, (self.config,), follower_for(self.controller),
                                      self.tubes)

    @property
    def tuning(self) -> RecoveryTuning:
        """The ramp and jump thresholds in use."""
        return self.config.recovery

    @property
    def jumps(self) -> int:
        """Jumps made so far."""
        return self._engine.jumps(0)

    def step(self, t: float, q: Pose, wheels: tuple[float, float] | None = None) -> StepOutput:
        """One control step at time ``t`` (s) with the chair at odometry pose ``q``.

        ``wheels``: the measured wheel angles (θ_R, θ_L), rad, for the model-mismatch guard
        (``None``: not measured).
        """
        if self.finished:
            return StepOutput(0.0, 0.0, None, done=True)
        engine = self._engine
        out = engine.step(0, t, q, wheels)
        events = self._progress_events(t, out)
        state = self._state(t, q, out)
        if out.done:
            self.finished = True
            state = dataclasses.replace(state, nu=0.0, omega=0.0, wheel_right=0.0,
                                        wheel_left=0.0, command_right=0.0, command_left=0.0)
            outcome, reason = engine.reason(out, 0)
            if outcome == COMPLETED:
                detail = f"reached the start of the recording after {self.jumps} jump(s)"
                events.append(Event(t, "end", detail))
                return StepOutput(0.0, 0.0, state, tuple(events), done=True)
            events.append(Event(t, "abort", reason))
            return StepOutput(0.0, 0.0, state, tuple(events), done=True, abort=reason)
        if out.jumped:
            leg = int(out.legs)
            detail = (f"piece {engine.piece_index(leg)} → piece {engine.piece_index(leg + 1)}"
                      f" at r = {engine.r(0):.3f}")
            events.append(Event(t, "jump", detail))
        return StepOutput(float(out.command[0]), float(out.command[1]), state, tuple(events))

    def _progress_events(self, t: float, out: EngineStep) -> list[Event]:
        events: list[Event] = []
        if out.started:
            events.append(Event(t, "start", f"{self._engine.legs} piece(s), from the end pose"))
        if out.ramped:
            last = int(out.legs) == self._engine.legs - 1
            kind = "the start of the recording" if last else "a fixed point"
            events.append(Event(t, "ramp", f"K_mov ramps down before {kind}"))
        return events

    def _state(self, t: float, q: Pose, out: EngineStep) -> ReplayState:
        v, des = out.values, out.values.des
        return ReplayState(
            t=t, piece=self._engine.piece_index(int(out.legs)), r=float(v.r),
            e_x=float(v.e_x), e_y=float(v.e_y), e_phi=float(v.e_phi), d_q=float(v.d_q),
            nu=float(v.nu), omega=float(v.omega), k_mov=float(out.k_mov), x=q[0], y=q[1],
            phi=q[2], x_des=float(des.x), y_des=float(des.y), phi_des=float(des.phi),
            wheel_right=float(out.law_wheels[0]), wheel_left=float(out.law_wheels[1]),
            command_right=float(out.command[0]), command_left=float(out.command[1]),
        )
