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
over arrays) and :class:`PeerFollower` (Kanayama, pure pursuit: their scalar laws run per
trial, and their steps are judged by the same minimal-distance projection as the
follower's, so every controller meets the same guards).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

from sirius_cli.config import RecoveryTuning, SiriusConfig
from sirius_cli.control import (
    Controller,
    ControllerState,
    PathFollower,
    SolverSettings,
    Status,
    StepResult,
    distance,
    newton,
    project,
    start_r,
    step_values,
)
from sirius_cli.dynamics import coast, lead_command, limit_command, motor_response
from sirius_cli.kinematics import wheel_speeds
from sirius_cli.path import PathArrays, PathModel, Piece, PieceStack, StackedGrids
from sirius_cli.planner import PlanLimits, plan_speeds, wheel_rates
from sirius_cli.records import Event, ReplayState
from sirius_cli.recovery import (
    SIGMA,
    StepOutput,
    Verdict,
    breached,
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
    verdict,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]
Poses = tuple[FloatArray, FloatArray, FloatArray]
Pose = tuple[float, float, float]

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
_CHAIR = ("motor_lag", "delay", "max_wheel_accel", "max_wheel_speed")


class Settings:
    """The trials' settings, one array element per trial, under their config names.

    It stands in for :class:`~sirius_cli.config.Gains`, ``Limits``, ``RecoveryTuning``,
    ``RobotGeometry`` and ``ChairDynamics`` in the formulas, which read ``k_phi``,
    ``e_y_max``, ``jump_speed``, ``motor_lag`` … from it (each a float array).
    """

    k_phi: FloatArray
    b_phi: FloatArray
    tau_xy: FloatArray
    tau_phi: FloatArray
    k_mov: FloatArray
    e_x_max: FloatArray
    e_y_max: FloatArray
    e_phi_max: FloatArray
    ramp_distance: FloatArray
    k_mov_min: FloatArray
    jump_distance: FloatArray
    jump_speed: FloatArray
    ramp_up_time: FloatArray
    encoder_timeout: FloatArray
    stall_time: FloatArray
    rest_distance: FloatArray
    response_time: FloatArray
    mismatch_speed: FloatArray
    mismatch_time: FloatArray
    wheel_radius: FloatArray
    half_track: FloatArray
    counts_per_rad: FloatArray
    motor_lag: FloatArray
    delay: FloatArray
    max_wheel_accel: FloatArray
    max_wheel_speed: FloatArray

    def __init__(self, columns: dict[str, FloatArray]) -> None:
        self.columns = columns
        for name, values in columns.items():
            setattr(self, name, values)

    @classmethod
    def of(cls, configs: Sequence[SiriusConfig]) -> Settings:
        """The settings of ``configs``, in order."""
        columns: dict[str, FloatArray] = {}
        for section, names in (("gains", _GAINS), ("limits", _LIMITS),
                               ("recovery", _TUNING), ("geometry", _GEOMETRY),
                               ("chair", _CHAIR)):
            for name in names:
                columns[name] = np.array([getattr(getattr(c, section), name) for c in configs],
                                         dtype=np.float64)
        return cls(columns)

    def take(self, rows: IntArray | BoolArray) -> Settings:
        """The settings of the trials at ``rows``."""
        return Settings({k: v[rows] for k, v in self.columns.items()})


# -- the controllers ----------------------------------------------------------------------------


class Previous(NamedTuple):
    """What a controller carries between steps, per trial: r, ṙ (1/s), the last (ν, ω)."""

    r: FloatArray
    r_dot: FloatArray
    nu: FloatArray
    omega: FloatArray


class Follower(Protocol):
    """A controller over arrays: start each trial on a leg, then step it."""

    def open(self, stack: PieceStack, ids: IntArray, legs: IntArray, q: Poses,
             s: Settings) -> FloatArray:
        """The r each trial starts its leg from (its end, r_max, the shared fixed point)."""
        ...

    def step(self, stack: PieceStack, ids: IntArray, legs: IntArray, q: Poses, prev: Previous,
             dt: FloatArray, k_mov: FloatArray, s: Settings) -> StepResult:
        """One control step of each trial; errors as the supervisor judges them (by (7))."""
        ...


@dataclass(frozen=True)
class PaperFollower:
    """The paper's path follower (:mod:`sirius_cli.control`) over arrays."""

    settings: SolverSettings = field(default_factory=SolverSettings)

    def open(self, stack: PieceStack, ids: IntArray, legs: IntArray, q: Poses,
             s: Settings) -> FloatArray:
        """:meth:`PathFollower.start` from r_max: Newton's projection, or r_max if it fails."""
        r_end = stack.r_max[legs]
        proj = newton(stack.at(legs), q, r_end, s.k_phi, self.settings)
        r: FloatArray = start_r(proj.r, proj.status, r_end)
        return r

    def step(self, stack: PieceStack, ids: IntArray, legs: IntArray, q: Poses, prev: Previous,
             dt: FloatArray, k_mov: FloatArray, s: Settings) -> StepResult:
        """:func:`~sirius_cli.control.control_step` over arrays.

        One trial (a replay) takes the same formulas on floats (:mod:`sirius_cli.elementwise`
        dispatches them to :mod:`math`), which is 20 times faster than on arrays of one.
        """
        if len(ids) == 1:
            piece, seed = stack.pieces[int(legs[0])], float(prev.r[0] + prev.r_dot[0] * dt[0])
            gains = _OneGains(float(s.k_phi[0]), float(s.b_phi[0]), float(s.tau_xy[0]),
                              float(s.tau_phi[0]))
            proj = newton(piece.point, _pose(q, 0), seed, gains.k_phi, self.settings)
            return _arrays(step_values(proj, gains, SIGMA, float(k_mov[0]),
                                       (float(prev.nu[0]), float(prev.omega[0])),
                                       self.settings))
        proj = newton(stack.at(legs), q, prev.r + prev.r_dot * dt, s.k_phi, self.settings)
        return step_values(proj, s, SIGMA, k_mov, (prev.nu, prev.omega), self.settings)


@dataclass
class PeerFollower:
    """A scalar controller (a peer of :mod:`sirius_cli.peers`) run trial by trial.

    Its command is its own; its errors are those of the minimal-distance projection (7),
    tracked from the peer's own r, so a peer is judged — and logged — as the follower is,
    and where that projection fails the step fails (loss of uniqueness is a guard for every
    controller).
    """

    controller: Controller
    settings: SolverSettings = field(default_factory=SolverSettings)
    _judge: dict[int, float] = field(default_factory=dict)

    def open(self, stack: PieceStack, ids: IntArray, legs: IntArray, q: Poses,
             s: Settings) -> FloatArray:
        """Each trial's :meth:`Controller.start` on its leg from r_max."""
        out = np.empty(len(ids))
        for j, (i, leg) in enumerate(zip(ids.tolist(), legs.tolist(), strict=True)):
            piece = stack.pieces[leg]
            self._judge.pop(i, None)
            start = self.controller.start(piece, _pose(q, j), SIGMA, float(s.k_mov_min[j]),
                                          r_guess=piece.r_max)
            out[j] = start.r
        return out

    def step(self, stack: PieceStack, ids: IntArray, legs: IntArray, q: Poses, prev: Previous,
             dt: FloatArray, k_mov: FloatArray, s: Settings) -> StepResult:
        """Each trial's scalar step, judged by the projection, stacked into arrays."""
        steps = [self._one(stack.pieces[leg], i, _pose(q, j), _state(prev, j), float(dt[j]),
                           float(k_mov[j]), float(s.k_phi[j]))
                 for j, (i, leg) in enumerate(zip(ids.tolist(), legs.tolist(), strict=True))]
        return _stacked(steps)

    def _one(self, piece: Piece, trial: int, q: Pose, prev: ControllerState, dt: float,
             k_mov: float, k_phi: float) -> StepResult:
        result = self.controller.step(piece, q, prev, dt, SIGMA, k_mov)
        if result.status not in (Status.OK, Status.END):
            return result
        proj = project(piece, q, self._judge.get(trial, float(result.r)), k_phi, self.settings)
        if proj.status is not Status.OK:
            return result._replace(status=proj.status)
        self._judge[trial] = float(proj.r)
        d_q = distance(proj.e_x, proj.e_y, proj.e_phi, k_phi)
        return result._replace(e_x=proj.e_x, e_y=proj.e_y, e_phi=proj.e_phi, d_q=d_q)


def follower_for(controller: Controller) -> Follower:
    """The engine's follower for a controller: the array path follower, or a peer."""
    if isinstance(controller, PathFollower):
        return PaperFollower(controller.settings)
    return PeerFollower(controller)


def _pose(q: Poses, j: int) -> Pose:
    return float(q[0][j]), float(q[1][j]), float(q[2][j])


def _state(prev: Previous, j: int) -> ControllerState:
    return ControllerState(float(prev.r[j]), float(prev.r_dot[j]), float(prev.nu[j]),
                           float(prev.omega[j]))


class _OneGains(NamedTuple):
    """One trial's K_φ, b_φ (m), τ_xy, τ_φ (s), as the law's formulas read them."""

    k_phi: float
    b_phi: float
    tau_xy: float
    tau_phi: float


def _arrays(step: StepResult) -> StepResult:
    """One scalar step as a :class:`StepResult` of one-element arrays."""
    return _stacked((step,))


def _stacked(steps: Sequence[StepResult]) -> StepResult:
    """Scalar steps as one :class:`StepResult` of arrays (status and law as ints)."""
    des = PathArrays._make(np.array([tuple(s.des) for s in steps], dtype=np.float64).T)
    columns = [np.array([float(v) for v in values]) for values in zip(*(s[:9] for s in steps),
                                                                       strict=True)]
    status = np.array([int(s.status) for s in steps], dtype=np.intp)
    law = np.array([int(s.law) for s in steps], dtype=np.intp)
    return StepResult._make((*columns, status, law, des))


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

    def _interval(self, leg: IntArray, r: FloatArray) -> IntArray:
        found: IntArray = self.grids.first[leg] + self.grids.interval(leg, r)
        return found

    def remaining(self, leg: IntArray, r: FloatArray) -> FloatArray:
        """:func:`~sirius_cli.recovery.remaining_in` of each trial on its leg, m."""
        k = self._interval(leg, r)
        g, m = self.grids.values, self.metres
        value: FloatArray = remaining_in(r, (g[k], g[k + 1]), (m[k], m[k + 1]), self.slope[leg],
                                         (self.grids.end[leg], self.end[leg]))
        return value

    def planned(self, plan: IntArray, leg: IntArray, r: FloatArray) -> FloatArray:
        """Each trial's planned K_mov at r on its leg (plan row ``plan``), m/s: linear
        between grid points, the end values past the ends."""
        inside = np.clip(r, 0.0, self.grids.end[leg])
        k = self._interval(leg, inside)
        g = self.grids.values
        share = (inside - g[k]) / (g[k + 1] - g[k])
        low, high = self.plans[plan, k], self.plans[plan, k + 1]
        value: FloatArray = low + (high - low) * share
        return value


def _leg_plan(piece: Piece, grid: FloatArray, metres: FloatArray,
              limits: PlanLimits) -> FloatArray:
    """The planned K_mov on a leg's grid (r increasing), travelled from r_max to 0."""
    points = piece.points(grid)
    rates = wheel_rates(points.nu, points.omega, limits)
    travel = (metres[-1] - metres)[::-1]
    planned = plan_speeds(travel, (rates[0][::-1], rates[1][::-1]), limits)
    flipped: FloatArray = planned[::-1]
    return flipped


# -- one step's result --------------------------------------------------------------------------


@dataclass(frozen=True)
class EngineStep:
    """What one :meth:`RecoveryEngine.step` did for the trials ``ids``.

    ``values``: the controller's step (errors, the law's (ν, ω), r …, arrays); ``k_mov``
    the whole motion used, m/s; ``law_wheels``: the wheel speeds the law asks for,
    θ̇ = (ν ± d ω)/R, rad/s; ``command``: the wheel-speed command to send — the law's
    speeds led by the inner loop so the chair's wheels realise them — rad/s, zero where
    ``done``; ``code``: each trial's :class:`~sirius_cli.recovery.Verdict`; ``done``: the
    trial ended (completed or aborted) — send zero and step it no more; ``legs``: the leg
    each trial was on (before a jump); ``started``/``ramped``/``jumped``: the trial started,
    began ramping down, or jumped to its next leg at this step.
    """

    ids: IntArray
    values: StepResult
    k_mov: FloatArray
    law_wheels: tuple[FloatArray, FloatArray]
    command: tuple[FloatArray, FloatArray]
    code: IntArray
    done: BoolArray
    legs: IntArray
    stalled: FloatArray
    started: BoolArray
    ramped: BoolArray
    jumped: BoolArray


# -- the engine ---------------------------------------------------------------------------------


_COLUMNS = ("r", "r_dot", "nu", "omega", "leg_start", "t_prev", "px", "py", "pphi", "since",
            "remaining")
_WHEELS = ("model", "guard", "residual", "measured", "sent", "theta")
"""Per-wheel columns (N, 2): the inner loop's model speed at t + delay, the guard's model
speed now, the filtered residual measured − guard, the measured speed, the last command
sent (rad/s), and the last measured wheel angle (rad)."""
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
    """

    model: PathModel
    configs: Sequence[SiriusConfig]
    follower: Follower
    stack: PieceStack = field(init=False)
    tables: MotionTables = field(init=False)
    settings: Settings = field(init=False)
    _cols: dict[str, FloatArray] = field(init=False)
    _wheels: dict[str, FloatArray] = field(init=False)
    _leg: IntArray = field(init=False)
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
        limits = [PlanLimits.of(c) for c in self.configs]
        distinct = list(dict.fromkeys(limits))
        self._plan = np.array([distinct.index(lim) for lim in limits], dtype=np.intp)
        self.tables = MotionTables.of(self.stack, b_phi.pop() if b_phi else 0.25, distinct)
        self.settings = Settings.of(self.configs)
        n = len(self.configs)
        self._cols = {name: np.zeros(n) for name in _COLUMNS}
        self._wheels = {name: np.zeros((n, 2)) for name in _WHEELS}
        self._best = np.full(n, np.inf)
        self._off = np.full(n, np.nan)
        self._leg = np.zeros(n, dtype=np.intp)
        self._jumps = np.zeros(n, dtype=np.intp)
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

    def step(self, ids: IntArray, t: FloatArray, q: Poses,
             wheels: tuple[FloatArray, FloatArray] | None = None) -> EngineStep:
        """One control step of the trials ``ids`` at recovery times ``t`` (s), poses ``q``.

        ``wheels``: the measured wheel angles (θ_R, θ_L) from the encoders, rad, for the
        model-mismatch guard (``None``: not measured, the guard cannot trip). The first
        step of a trial starts it on its first leg from that leg's end; a trial whose step
        is ``done`` must not be stepped again.
        """
        s = self.settings.take(ids)
        started = ~self._flags["started"][ids]
        if np.any(started):
            self._open(ids[started], np.zeros(int(started.sum()), dtype=np.intp), t[started],
                       _take(q, started), s.take(started))
            self._flags["started"][ids[started]] = True
            self._cols["t_prev"][ids[started]] = t[started]
        legs = self._leg[ids]
        dt = t - self._cols["t_prev"][ids]
        mismatched = self._watch(ids, s, t, dt, wheels)
        speed, k_mov, ramped = self._inputs(ids, legs, s, t, q)
        values = self._follow(ids, legs, s, t, q, k_mov)
        code, stalled = self._supervise(ids, legs, s, t, values, speed, mismatched)
        last = legs == self.legs - 1
        done = (code != int(Verdict.GO)) & ((code != int(Verdict.ARRIVED)) | last)
        jumped = (code == int(Verdict.ARRIVED)) & ~done
        if np.any(jumped):
            self._jumps[ids[jumped]] += 1
            self._open(ids[jumped], legs[jumped] + 1, t[jumped], _take(q, jumped), s.take(jumped))
        law = wheel_speeds(values.nu, values.omega, s.wheel_radius, s.half_track)
        command = self._lead(ids, s, dt, law, done)
        return EngineStep(ids, values, k_mov, law, command, code, done, legs, stalled,
                          started, ramped, jumped)

    def reason(self, step: EngineStep, j: int) -> tuple[str, str]:
        """(outcome, reason) of the trial at position ``j`` of a ``done`` step."""
        kind = Verdict(int(step.code[j]))
        leg, trial = int(step.legs[j]), int(step.ids[j])
        piece, v = self.piece_index(leg), step.values
        if kind is Verdict.ARRIVED:
            return COMPLETED, ARRIVED
        if kind is Verdict.FAILED:
            return ABORTED, failure_reason(Status(int(v.status[j])), float(v.r[j]), piece)
        if kind is Verdict.STALLED:
            return ABORTED, stall_reason(piece, float(step.stalled[j]))
        if kind is Verdict.MISMATCH:
            return ABORTED, self._mismatch(trial)
        limits = self.configs[trial].limits
        if kind is Verdict.OVERSHOT:
            left = self.tables.remaining(np.array([leg]), np.array([float(v.r[j])]))
            return ABORTED, overshoot_reason(piece, -float(left[0]), limits.e_x_max)
        one = v._replace(e_x=float(v.e_x[j]), e_y=float(v.e_y[j]), e_phi=float(v.e_phi[j]),
                         d_q=float(v.d_q[j]), nu=float(v.nu[j]), omega=float(v.omega[j]))
        return ABORTED, f"{limit_breach(one, self.configs[trial])} on piece {piece}"

    def _mismatch(self, trial: int) -> str:
        """The mismatch guard's reason for ``trial``: the wheel furthest off its model."""
        w = self._wheels
        side = int(np.argmax(np.abs(w["residual"][trial])))
        lasted = float(self._cols["t_prev"][trial] - self._off[trial])
        return mismatch_reason(("right", "left")[side], float(w["measured"][trial, side]),
                               float(w["guard"][trial, side]), lasted)

    # -- parts of a step ------------------------------------------------------------------------

    def _inputs(self, ids: IntArray, legs: IntArray, s: Settings, t: FloatArray,
                q: Poses) -> tuple[FloatArray, FloatArray, BoolArray]:
        """The measured speed (m/s; inf at the first step), K_mov (m/s: the ramps and the
        plan, whichever is lower), and which trials began to ramp down (their previous r
        came within ``ramp_distance`` of the point)."""
        c = self._cols
        t_prev = c["t_prev"][ids]
        moving = self._flags["moved"][ids] & (t > t_prev)
        before = (c["px"][ids], c["py"][ids], c["pphi"][ids])
        speed = np.where(moving, measured_speed(q, before, np.where(moving, t - t_prev, 1.0),
                                                s.b_phi), np.inf)
        # of the previous step's r (or the leg's start), less the coast at k_mov_min: the
        # ramp ends where a stop command lands the chair on the fixed point
        remaining = c["remaining"][ids] - coast(s.k_mov_min, s.motor_lag, s.delay)
        ramped = ~self._flags["ramping"][ids] & (remaining < s.ramp_distance)
        self._flags["ramping"][ids[ramped]] = True
        ramps = k_mov_at(remaining, t - c["leg_start"][ids], s.k_mov, s)
        planned = self.tables.planned(self._plan[ids], legs, c["r"][ids])
        k_mov: FloatArray = np.minimum(ramps, planned)
        return speed, k_mov, ramped

    def _follow(self, ids: IntArray, legs: IntArray, s: Settings, t: FloatArray, q: Poses,
                k_mov: FloatArray) -> StepResult:
        """The controller's step, kept as the next step's previous state."""
        c = self._cols
        prev = Previous(c["r"][ids], c["r_dot"][ids], c["nu"][ids], c["omega"][ids])
        values = self.follower.step(self.stack, ids, legs, q, prev, t - c["t_prev"][ids],
                                    k_mov, s)
        self._put(ids, t_prev=t, px=q[0], py=q[1], pphi=q[2], r=values.r, r_dot=values.r_dot,
                  nu=values.nu, omega=values.omega)
        self._flags["moved"][ids] = True
        return values

    def _supervise(self, ids: IntArray, legs: IntArray, s: Settings, t: FloatArray,
                   values: StepResult, speed: FloatArray,
                   mismatched: BoolArray) -> tuple[IntArray, FloatArray]:
        """Each step's :class:`Verdict` and the seconds since its last progress."""
        v = values
        remaining = self.tables.remaining(legs, v.r)
        best, since = progress_mark(self._best[ids], self._cols["since"][ids], t, remaining)
        self._best[ids] = best
        self._put(ids, since=since, remaining=remaining)
        breach = breached(v.e_x, v.e_y, v.e_phi, v.d_q, v.nu, v.omega, s, s.k_phi)
        # a jump goes on driving: it waits for the chair to be within jump_distance; the end
        # stops it: it comes when a zero command lets the chair coast to within rest_distance
        last = legs == self.legs - 1
        within = np.where(last, s.rest_distance, s.jump_distance)
        coasting = np.where(last, self._coast(ids, s), 0.0)
        code: IntArray = verdict(v.status, breach, t - since, remaining, speed, s, s.e_x_max,
                                 coasting, mismatched, within)
        return code, t - since

    # -- the inner loop and the mismatch guard ---------------------------------------------------

    def _watch(self, ids: IntArray, s: Settings, t: FloatArray, dt: FloatArray,
               wheels: tuple[FloatArray, FloatArray] | None) -> BoolArray:
        """Advance both wheel models over ``dt`` with the command last sent; whether each
        trial's wheels have been off the model's prediction for ``mismatch_time``.

        The inner loop's model runs ``delay`` ahead (the command sent now acts then); the
        guard's model is the same drive with the delay folded into the lag, compared with
        the measured speeds through a low-pass filter, so encoder steps and frame jitter
        do not count — a blocked wheel or a wrong ``[chair]`` does.
        """
        w, col = self._wheels, (slice(None), None)
        sent, h = w["sent"][ids], dt[col]
        lag, accel = s.motor_lag[col], s.max_wheel_accel[col]
        w["model"][ids] = _drive(w["model"][ids], sent, h, lag, accel)
        guard = _drive(w["guard"][ids], sent, h, lag + s.delay[col], accel)
        w["guard"][ids] = guard
        if wheels is None:
            return np.zeros(len(ids), dtype=bool)
        theta = np.column_stack(wheels)
        seen = self._flags["measured"][ids][col] & (h > 0.0)
        measured = np.where(seen, (theta - w["theta"][ids]) / np.where(seen, h, 1.0), guard)
        blend = h / (RESIDUAL_TIME + h)
        residual = w["residual"][ids] + blend * (measured - guard - w["residual"][ids])
        w["theta"][ids], w["measured"][ids], w["residual"][ids] = theta, measured, residual
        self._flags["measured"][ids] = True
        bound = s.mismatch_speed[col] + MISMATCH_SHARE * np.abs(guard)
        off = np.any(np.abs(residual) > bound, axis=1)
        since = np.where(off, np.where(np.isnan(self._off[ids]), t, self._off[ids]), np.nan)
        self._off[ids] = since
        lasted: BoolArray = off & (t - since >= s.mismatch_time)
        return lasted

    def _coast(self, ids: IntArray, s: Settings) -> FloatArray:
        """How far each chair still moves after a zero command (motion distance, m): its
        modelled speed through the delay and the lag (:func:`~sirius_cli.dynamics.coast`)."""
        model = self._wheels["model"][ids]
        radius = s.wheel_radius
        nu = radius * (model[:, 0] + model[:, 1]) / 2.0
        omega = radius * (model[:, 0] - model[:, 1]) / (2.0 * s.half_track)
        far: FloatArray = coast(np.hypot(nu, s.b_phi * omega), s.motor_lag, s.delay)
        return far

    def _lead(self, ids: IntArray, s: Settings, dt: FloatArray,
              law: tuple[FloatArray, FloatArray], done: BoolArray) -> tuple[FloatArray, FloatArray]:
        """The command that makes the modelled wheels realise the law's speeds
        (:func:`~sirius_cli.dynamics.lead_command`), within the wheel speed limit; zero
        where the trial ended. Kept as the command sent."""
        col = (slice(None), None)
        h = np.clip(np.where(dt > 0.0, dt, PERIOD[0] * 2.0), *PERIOD)[col]
        lag, accel = s.motor_lag[col], s.max_wheel_accel[col]
        cap = accel * (lag + s.delay[col])
        led = lead_command(self._wheels["model"][ids], np.column_stack(law), h, lag,
                           s.response_time[col], cap)
        right, left = limit_command(led[:, 0], led[:, 1], s.max_wheel_speed)
        right, left = np.where(done, 0.0, right), np.where(done, 0.0, left)
        self._wheels["sent"][ids] = np.column_stack((right, left))
        return right, left

    # -- legs -----------------------------------------------------------------------------------

    def _open(self, ids: IntArray, legs: IntArray, t: FloatArray, q: Poses,
              s: Settings) -> None:
        """Start following ``legs`` from their ends (the shared fixed point)."""
        r = self.follower.open(self.stack, ids, legs, q, s)
        self._leg[ids] = legs
        self._best[ids] = np.inf
        self._flags["ramping"][ids] = False
        self._put(ids, r=r, r_dot=0.0, nu=0.0, omega=0.0, leg_start=t, since=0.0,
                  remaining=self.tables.remaining(legs, r))

    def _put(self, ids: IntArray, **values: FloatArray | float) -> None:
        for name, value in values.items():
            self._cols[name][ids] = value


def _drive(speed: FloatArray, command: FloatArray, dt: FloatArray, lag: FloatArray,
           accel: FloatArray) -> FloatArray:
    """The modelled wheel speeds after ``dt`` s of ``command`` (:func:`motor_response`
    without brake); a wheel of no lag takes the command at once."""
    lagged = lag > 0.0
    after, _ = motor_response(speed, command, dt, np.where(lagged, lag, 1.0), accel, 0.0)
    out: FloatArray = np.where(lagged, after, np.where(dt > 0.0, command, speed))
    return out


def _take(q: Poses, rows: BoolArray) -> Poses:
    return q[0][rows], q[1][rows], q[2][rows]


def _one(value: float) -> FloatArray:
    return np.array([value], dtype=np.float64)


_TRIAL = np.zeros(1, dtype=np.intp)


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
    """

    path: PathModel
    controller: Controller
    config: SiriusConfig
    finished: bool = field(init=False, default=False)
    _engine: RecoveryEngine = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._engine = RecoveryEngine(self.path, (self.config,), follower_for(self.controller))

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
        angles = None if wheels is None else (_one(wheels[0]), _one(wheels[1]))
        out = engine.step(_TRIAL, _one(t), (_one(q[0]), _one(q[1]), _one(q[2])), angles)
        events = self._progress_events(t, out)
        state = self._state(t, q, out)
        if out.done[0]:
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
        if out.jumped[0]:
            leg = int(out.legs[0])
            detail = (f"piece {engine.piece_index(leg)} → piece {engine.piece_index(leg + 1)}"
                      f" at r = {engine.r(0):.3f}")
            events.append(Event(t, "jump", detail))
        return StepOutput(float(out.command[0][0]), float(out.command[1][0]), state,
                          tuple(events))

    def _progress_events(self, t: float, out: EngineStep) -> list[Event]:
        events: list[Event] = []
        if out.started[0]:
            events.append(Event(t, "start", f"{self._engine.legs} piece(s), from the end pose"))
        if out.ramped[0]:
            last = int(out.legs[0]) == self._engine.legs - 1
            kind = "the start of the recording" if last else "a fixed point"
            events.append(Event(t, "ramp", f"K_mov ramps down before {kind}"))
        return events

    def _state(self, t: float, q: Pose, out: EngineStep) -> ReplayState:
        v = out.values
        nu, omega = float(v.nu[0]), float(v.omega[0])
        des = v.des
        assert isinstance(des, PathArrays)
        return ReplayState(
            t=t, piece=self._engine.piece_index(int(out.legs[0])), r=float(v.r[0]),
            e_x=float(v.e_x[0]), e_y=float(v.e_y[0]), e_phi=float(v.e_phi[0]),
            d_q=float(v.d_q[0]), nu=nu, omega=omega, k_mov=float(out.k_mov[0]),
            x=q[0], y=q[1], phi=q[2], x_des=float(des.x[0]), y_des=float(des.y[0]),
            phi_des=float(des.phi[0]), wheel_right=float(out.law_wheels[0][0]),
            wheel_left=float(out.law_wheels[1][0]), command_right=float(out.command[0][0]),
            command_left=float(out.command[1][0]),
        )
