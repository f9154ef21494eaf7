"""The batch engine: many trials of one recording stepped in lock step over numpy arrays.

A batch trial is a replay of a recording on the simulated chair (:mod:`sirius_cli.batch`).
Run one at a time, each control step is a few dozen microseconds of Python; here every
quantity of a trial — pose, projection, command, the recovery's leg and ramps, the chair's
motors and random draws — is one element of an array, and one pass of the same formulas
steps every trial at once:

- the chairs: :class:`sirius_drivers.chair.ChairFleet` (the formulas of
  :class:`~sirius_drivers.chair.Chair`, each chair's own seeded draws);
- the odometry: :func:`sirius_cli.odometry.odometry_step`;
- the path: :class:`sirius_cli.path.PieceStack` (the formulas of :meth:`Piece.point`);
- the controller: :func:`sirius_cli.control.newton` and :func:`~sirius_cli.control.step_values`
  (the path follower's projection (7), law (14) ∩ exigency (5) and ṙ (8));
- the recovery: :func:`~sirius_cli.recovery.k_mov_at`, :func:`~sirius_cli.recovery.breached`,
  :func:`~sirius_cli.recovery.verdict` and the same jump (a Newton search from the next
  piece's end);
- the schedule of :class:`~sirius_cli.batch.SimLink` and :func:`sirius_cli.replay.run_link`:
  encoder frames at 100 Hz with the node's seeded losses, status frames at 10 Hz, the
  200 ms encoder timeout counted exactly as the loop counts it, commands quantised as the
  ``WheelSpeedCmd`` frame quantises them.

So a trial gives the same metrics here as one :func:`~sirius_cli.batch.simulate_trial`
(tested to 1e-9). What the engine does not model it leaves to that per-trial loop, by
returning ``None`` for the trial: delayed frames (``chair.delay_rate > 0``), a command outside
the DBC signal's range (which the frame encoder refuses), a node schedule other than
100 Hz / 10 Hz, and a speed signal that is not linear.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from sirius_cli.config import Gains, SiriusConfig
from sirius_cli.control import (
    SolverSettings,
    Status,
    StepResult,
    newton,
    start_r,
    step_values,
)
from sirius_cli.kinematics import wheel_speeds
from sirius_cli.odometry import odometry_step
from sirius_cli.path import PathArrays, PathModel, PieceStack, StackedGrids
from sirius_cli.recovery import (
    SIGMA,
    Verdict,
    breached,
    failure_reason,
    k_mov_at,
    limit_breach,
    measured_speed,
    motion_distance,
    overshoot_reason,
    progress_mark,
    remaining_in,
    stall_reason,
    verdict,
)
from sirius_cli.replay import ABORTED, ARRIVED, COMPLETED, timeout_reason
from sirius_drivers.chair import ChairFleet, ChairParams
from sirius_drivers.codec import ChairCodec
from sirius_drivers.simbus import SimOptions

Pose = tuple[float, float, float]
FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]

RATE = SimOptions().rate
"""Hz: the simulated chair's encoder frames, as batch runs it (:class:`SimOptions`)."""
STATUS_EVERY = round(RATE / SimOptions().status_rate)
"""Encoder ticks per status frame: the status ticks coincide with encoder ticks."""
_ERRORS = ("e_x", "e_y", "e_phi", "d_q", "nu", "omega")
"""The step fields :func:`~sirius_cli.recovery.limit_breach` words its reason from."""
FLUSH_EVERY = 8
"""Ticks between measurements of the buffered true positions' deviation from the path."""


class Reference(Protocol):
    """The recorded path as a polyline (:class:`sirius_cli.batch.PathReference`)."""

    @property
    def points(self) -> FloatArray: ...
    def distances(self, xy: FloatArray) -> FloatArray: ...


@dataclass(frozen=True)
class FleetTrial:
    """One trial: its settings (gains, limits, recovery, the replaying chair's geometry),
    its start pose (m, m, rad), the simulated chair and its seed."""

    config: SiriusConfig
    start: Pose
    chair: ChairParams
    seed: int


@dataclass(frozen=True)
class Sums:
    """What a trial's metrics are made of: counts, sums and extremes over its logged steps.

    The per-trial loop takes them from the run log's records
    (:func:`sirius_cli.batch.trial_metrics`), the lock-step engine accumulates them step by
    step; :func:`sirius_cli.batch.metrics_of` turns either into the metrics. ``states``:
    finite logged steps; ``duration``: the last one's t, s; ``sum_e_y2``: Σ e_y², m²;
    ``travelled``: odometry path length, m; positions in m, angles in rad.
    """

    jumps: int = 0
    states: int = 0
    duration: float = 0.0
    sum_e_y2: float = 0.0
    max_e_y: float = 0.0
    max_e_phi: float = 0.0
    travelled: float = 0.0
    last_odometry: tuple[float, float] = (math.nan, math.nan)
    last_truth: tuple[float, float] = (math.nan, math.nan)
    max_deviation: float = math.nan


@dataclass
class FleetOutcome:
    """How a trial ended, and the :class:`Sums` of its steps.

    ``supported`` False: the engine left the trial to the per-trial loop (module docstring);
    nothing else is meaningful then.
    """

    supported: bool = True
    outcome: str = ""
    reason: str = ""
    sums: Sums = field(default_factory=Sums)


def receive_until(now: float, deadline: FloatArray) -> FloatArray:
    """Until when a receive waits for the next frame, s: the loop asks for the time left to
    its deadline (never negative) and the link adds it to its clock, as
    :meth:`sirius_cli.batch.SimLink.receive` does — rounded twice, like the loop."""
    until: FloatArray = now + np.maximum(deadline - now, 0.0)
    return until


def supported(trial: FleetTrial) -> bool:
    """Whether the engine models this trial's chair (no delayed frames)."""
    return trial.chair.delay_rate == 0.0


# -- per-trial settings as arrays ---------------------------------------------------------------


_GAINS = ("k_phi", "b_phi", "tau_xy", "tau_phi", "k_mov")
_LIMITS = ("e_x_max", "e_y_max", "e_phi_max")
_TUNING = ("ramp_distance", "k_mov_min", "jump_distance", "jump_speed", "ramp_up_time",
           "encoder_timeout", "stall_time")
_GEOMETRY = ("wheel_radius", "half_track", "counts_per_rad")


class Settings:
    """The trials' settings, one array element per trial, under their config names.

    It stands in for :class:`~sirius_cli.config.Gains`, ``Limits``, ``RecoveryTuning`` and
    ``RobotGeometry`` in the formulas (which read ``k_phi``, ``e_y_max``, ``jump_speed``,
    ``counts_per_rad`` … from it).
    """

    def __init__(self, columns: dict[str, FloatArray]) -> None:
        self.columns = columns
        for name, values in columns.items():
            setattr(self, name, values)

    @classmethod
    def of(cls, configs: Sequence[SiriusConfig]) -> Settings:
        """The settings of ``configs``, in order."""
        columns: dict[str, FloatArray] = {}
        for section, names in (("gains", _GAINS), ("limits", _LIMITS),
                               ("recovery", _TUNING), ("geometry", _GEOMETRY)):
            for name in names:
                columns[name] = np.array([getattr(getattr(c, section), name) for c in configs],
                                         dtype=np.float64)
        return cls(columns)

    def take(self, rows: IntArray | BoolArray) -> Settings:
        """The settings of the trials at ``rows``."""
        return Settings({k: v[rows] for k, v in self.columns.items()})

    def __getattr__(self, name: str) -> Any:  # the columns, for the type checker
        raise AttributeError(name)


# -- the live trials ----------------------------------------------------------------------------


_STATE = ("ids", "started", "t0", "deadline", "chain", "n_right", "n_left", "x", "y", "phi",
          "leg", "r", "r_dot", "nu", "omega", "leg_start", "t_prev", "has_prev", "px", "py",
          "pphi", "best", "since", "jumps", "states", "sum_e_y2", "max_e_y", "max_e_phi",
          "travelled", "has_state", "last_t", "last_x", "last_y", "truth_x", "truth_y",
          "remaining")


@dataclass
class _Live:
    """Every running trial's state, one array element per trial (compacted as they end)."""

    columns: dict[str, Any]
    settings: Settings

    def __getattr__(self, name: str) -> Any:
        columns = self.__dict__.get("columns")
        if columns is not None and name in columns:
            return columns[name]
        raise AttributeError(name)

    def set(self, **values: Any) -> None:
        """Replace whole columns."""
        self.columns.update(values)

    def put(self, rows: IntArray, **values: Any) -> None:
        """Write ``values`` into the rows ``rows`` of their columns."""
        for name, value in values.items():
            self.columns[name][rows] = value

    def keep(self, rows: BoolArray) -> None:
        """Drop the trials outside ``rows``."""
        self.columns = {k: v[rows] for k, v in self.columns.items()}
        self.settings = self.settings.take(rows)

    def __len__(self) -> int:
        return len(self.columns["ids"])


def _live(trials: Sequence[FleetTrial], rows: IntArray) -> _Live:
    n = len(rows)
    zeros, falses = np.zeros(n), np.zeros(n, dtype=bool)
    timeout = np.array([trials[i].config.recovery.encoder_timeout for i in rows])
    starts = np.array([trials[i].start for i in rows], dtype=np.float64).reshape(n, 3)
    columns: dict[str, Any] = {name: zeros.copy() for name in _STATE}
    columns.update(
        ids=rows.astype(np.intp), started=falses.copy(), has_prev=falses.copy(),
        has_state=falses.copy(), leg=np.zeros(n, dtype=np.intp), jumps=np.zeros(n, np.intp),
        states=np.zeros(n, np.intp), deadline=timeout.copy(), chain=receive_until(0.0, timeout),
        x=starts[:, 0].copy(), y=starts[:, 1].copy(), phi=starts[:, 2].copy(),
        best=np.full(n, np.inf), truth_x=np.full(n, np.nan), truth_y=np.full(n, np.nan),
        last_x=np.full(n, np.nan), last_y=np.full(n, np.nan),
    )
    return _Live(columns, Settings.of([trials[i].config for i in rows]))


# -- the engine ---------------------------------------------------------------------------------


@dataclass
class _Metres:
    """Every leg's motion-distance table m(r) (:func:`motion_distance`), stacked."""

    grids: StackedGrids
    metres: FloatArray
    slope: FloatArray
    end: FloatArray

    @classmethod
    def of(cls, stack: PieceStack, b_phi: float) -> _Metres:
        """The tables of the stack's pieces for exigency weight b_φ (m)."""
        tables = [motion_distance(piece, b_phi) for piece in stack.pieces]
        slope = np.array([m[1] / g[1] for g, m in tables])
        return cls(StackedGrids(tuple(g for g, _ in tables)),
                   np.concatenate([m for _, m in tables]), slope,
                   np.array([m[-1] for _, m in tables]))

    def remaining(self, leg: IntArray, r: FloatArray) -> FloatArray:
        """:func:`~sirius_cli.recovery.motion_remaining` of each trial on its leg, m."""
        k = self.grids.first[leg] + self.grids.interval(leg, r)
        g, m = self.grids.values, self.metres
        value: FloatArray = remaining_in(r, (g[k], g[k + 1]), (m[k], m[k + 1]), self.slope[leg],
                                         (self.grids.end[leg], self.end[leg]))
        return value


@dataclass
class Fleet:
    """Trials of one recording, stepped together (module docstring).

    Parameters
    ----------
    model
        The recording's path model (its pieces are followed in reverse).
    trials
        The trials; they must share b_φ (the motion-distance tables depend on it).
    codec
        The chair's frame layout (command quantisation); :class:`ValueError` when its speed
        signals are not linear (the per-trial loop handles any DBC).
    reference
        The recorded path's polyline (vertices ``per_sample`` per sample interval of each
        piece in driving order) and the distance of true positions from it, m.
    settings
        The projection's solver settings.
    """

    model: PathModel
    trials: Sequence[FleetTrial]
    codec: ChairCodec
    reference: Reference
    settings: SolverSettings = field(default_factory=SolverSettings)
    per_sample: int = 4
    outcomes: list[FleetOutcome] = field(init=False)
    _stack: PieceStack = field(init=False)
    _metres: _Metres = field(init=False)
    _vertices: _Vertices | None = field(init=False)
    _worst: FloatArray = field(init=False)
    _buffer: list[tuple[IntArray, FloatArray]] = field(init=False, default_factory=list)

    def __post_init__(self) -> None:
        self._stack = PieceStack(self.model.recovery_order())
        b_phi = {t.config.gains.b_phi for t in self.trials}
        if len(b_phi) > 1:
            raise ValueError(f"trials of one fleet must share b_phi, not {sorted(b_phi)}")
        self._metres = _Metres.of(self._stack, b_phi.pop() if b_phi else Gains().b_phi)
        self.codec.quantise_commands(np.zeros(1), np.zeros(1))  # ValueError: not linear
        self.outcomes = [FleetOutcome(supported=supported(t)) for t in self.trials]
        self._vertices = _Vertices.of(self.model, self.reference, self.per_sample)
        self._worst = np.full(len(self.trials), -np.inf)

    def run(self) -> list[FleetOutcome]:
        """Run every supported trial to its end; one outcome per trial, in order."""
        rows = np.array([i for i, o in enumerate(self.outcomes) if o.supported], dtype=np.intp)
        if len(rows) == 0:
            return self.outcomes
        chairs = ChairFleet([self.trials[i].chair for i in rows],
                            [self.trials[i].config.geometry for i in rows],
                            np.array([self.trials[i].start for i in rows]).reshape(-1, 3),
                            [self.trials[i].seed for i in rows])
        live = _live(self.trials, rows)
        live.set(slot=np.arange(len(rows), dtype=np.intp))
        k = 0
        while len(live):
            self._tick(live, chairs, k)
            k += 1
            if k % FLUSH_EVERY == 0:
                self._flush()
        self._flush()
        for out, worst in zip(self.outcomes, self._worst, strict=True):
            out.sums = replace(out.sums, max_deviation=float(worst) if math.isfinite(worst)
                               else math.nan)
        return self.outcomes

    # -- one tick -----------------------------------------------------------------------------

    def _tick(self, live: _Live, chairs: ChairFleet, k: int) -> None:
        """The node's tick k at t = k/100 s, then the replay loop's reaction in every trial."""
        t = k / RATE
        self._end(live, t > live.chain, self._timeout_reasons(live))  # no frame in time
        if not len(live):
            return
        mask = self._mask(chairs, live.slot)
        chairs.advance_to(t, mask)
        lost = chairs.frame_lost(mask)[live.slot]
        got = ~lost
        counts = chairs.read_encoders(self._mask(chairs, live.slot[got]))[live.slot]
        late = got & (t > live.deadline)  # the loop's own clock check
        self._end(live, late, self._timeout_reasons(live))
        got, counts = got[~late], counts[~late]
        if np.any(got):
            self._step(live, chairs, t, np.flatnonzero(got), counts[got])
        if k % STATUS_EVERY == 0 and len(live):
            self._status(live, t)

    @staticmethod
    def _mask(chairs: ChairFleet, slots: IntArray) -> BoolArray:
        mask = np.zeros(len(chairs.t), dtype=bool)
        mask[slots] = True
        return mask

    @staticmethod
    def _timeout_reasons(live: _Live) -> Callable[[int], tuple[str, str]]:
        timeout = live.settings.encoder_timeout
        return lambda row: (ABORTED, timeout_reason(float(timeout[row])))

    def _status(self, live: _Live, t: float) -> None:
        """A status frame at t: the loop checks its clock and waits again (no e-stop here)."""
        self._end(live, t > live.deadline, self._timeout_reasons(live))
        live.set(chain=receive_until(t, live.deadline))

    # -- one control step of the trials that got an encoder frame --------------------------------

    def _step(self, live: _Live, chairs: ChairFleet, t: float, rows: IntArray,
              counts: NDArray[np.int64]) -> None:
        """Odometry, then one recovery step, for the trials at ``rows`` (frames at t)."""
        s = live.settings if len(rows) == len(live) else live.settings.take(rows)
        n_r, n_l = counts[:, 0].astype(np.float64), counts[:, 1].astype(np.float64)
        first = ~live.started[rows]
        prev_r = np.where(first, n_r, live.n_right[rows])
        prev_l = np.where(first, n_l, live.n_left[rows])
        pose = (live.x[rows], live.y[rows], live.phi[rows])
        x, y, phi = odometry_step(pose, n_r - prev_r, n_l - prev_l, s)
        t0 = np.where(first, t, live.t0[rows])
        tr = t - t0
        live.put(rows, n_right=n_r, n_left=n_l, x=x, y=y, phi=phi, t0=t0, started=True)
        if np.any(first):
            opened = rows[first]
            self._open(live, opened, np.zeros(len(opened), dtype=np.intp), tr[first])
            live.put(opened, t_prev=tr[first])
        self._control(live, chairs, rows, s, t, tr, (x, y, phi))

    def _control(self, live: _Live, chairs: ChairFleet, rows: IntArray, s: Settings,
                 t: float, tr: FloatArray, q: tuple[FloatArray, FloatArray, FloatArray]) -> None:
        """:meth:`Recovery.step` for every trial at ``rows`` (recovery time ``tr``)."""
        leg = live.leg[rows]
        speed, k_mov = self._inputs(live, rows, s, tr, q)
        values = self._follow(live, rows, s, tr, q, k_mov)
        code, stalled = self._supervise(live, rows, s, tr, values, speed)
        last = leg == len(self._stack.pieces) - 1
        done = (code != int(Verdict.GO)) & ((code != int(Verdict.ARRIVED)) | last)
        self._log(live, chairs, rows, s, tr, q, values, k_mov, done)
        jump = (code == int(Verdict.ARRIVED)) & ~done
        if np.any(jump):
            live.put(rows[jump], jumps=live.jumps[rows[jump]] + 1)
            self._open(live, rows[jump], leg[jump] + 1, tr[jump])
        nu, omega = values.nu, values.omega
        going = ~done
        if going.all():
            refused = self._command(live, chairs, rows, s, nu, omega, t)
        else:
            refused = self._command(live, chairs, rows[going], s.take(going), nu[going],
                                    omega[going], t)
        reasons = {int(rows[j]): self._reason(live, int(rows[j]), int(leg[j]), int(code[j]),
                                              values, int(j), float(stalled[j]))
                   for j in np.flatnonzero(done)}
        self._finish(live, reasons, refused)

    def _inputs(self, live: _Live, rows: IntArray, s: Settings, tr: FloatArray,
                q: tuple[FloatArray, FloatArray, FloatArray]) -> tuple[FloatArray, FloatArray]:
        """The measured speed (m/s; inf at the first step) and K_mov (m/s) of each step."""
        t_prev = live.t_prev[rows]
        moving = live.has_prev[rows] & (tr > t_prev)
        before = (live.px[rows], live.py[rows], live.pphi[rows])
        speed = np.where(moving, measured_speed(q, before, np.where(moving, tr - t_prev, 1.0),
                                                s.b_phi), np.inf)
        remaining = live.remaining[rows]  # of the previous step's r (or the leg's start)
        return speed, k_mov_at(remaining, tr - live.leg_start[rows], s.k_mov, s)

    def _follow(self, live: _Live, rows: IntArray, s: Settings, tr: FloatArray,
                q: tuple[FloatArray, FloatArray, FloatArray], k_mov: FloatArray,
                ) -> StepResult:
        """The path follower's step (:func:`control_step`, over arrays), kept as the next
        step's previous state."""
        r, r_dot, dt = live.r[rows], live.r_dot[rows], tr - live.t_prev[rows]
        proj = newton(self._path(live.leg[rows]), q, r + r_dot * dt, s.k_phi, self.settings)
        values = step_values(proj, s, SIGMA, k_mov, (live.nu[rows], live.omega[rows]),
                             self.settings)
        live.put(rows, t_prev=tr, px=q[0], py=q[1], pphi=q[2], has_prev=True, r=values.r,
                 r_dot=values.r_dot, nu=values.nu, omega=values.omega)
        return values

    def _supervise(self, live: _Live, rows: IntArray, s: Settings, tr: FloatArray,
                   values: StepResult, speed: FloatArray) -> tuple[IntArray, FloatArray]:
        """Each step's :class:`Verdict` and the seconds since its last progress."""
        v = values
        remaining = self._metres.remaining(live.leg[rows], v.r)
        best, since = progress_mark(live.best[rows], live.since[rows], tr, remaining)
        live.put(rows, best=best, since=since, remaining=remaining)
        breach = breached(v.e_x, v.e_y, v.e_phi, v.d_q, v.nu, v.omega, s, s.k_phi)
        code = verdict(v.status, breach, tr - since, remaining, speed, s, s.e_x_max)
        return code, tr - since

    def _path(self, leg: IntArray) -> Callable[[FloatArray], PathArrays]:
        return self._stack.at(leg)

    def _open(self, live: _Live, rows: IntArray, legs: IntArray, tr: FloatArray) -> None:
        """Start following ``legs`` from their ends (:meth:`PathFollower.start` from r_max)."""
        s = live.settings.take(rows)
        r_end = self._stack.r_max[legs]
        q = (live.x[rows], live.y[rows], live.phi[rows])
        proj = newton(self._path(legs), q, r_end, s.k_phi, self.settings)
        r = start_r(proj.r, proj.status, r_end)
        live.put(rows, leg=legs, r=r, r_dot=0.0, nu=0.0, omega=0.0, leg_start=tr,
                 best=np.inf, since=0.0, remaining=self._metres.remaining(legs, r))

    def _log(self, live: _Live, chairs: ChairFleet, rows: IntArray, s: Settings,
             tr: FloatArray, q: tuple[FloatArray, FloatArray, FloatArray],
             values: StepResult, k_mov: FloatArray, done: BoolArray) -> None:
        """What the run log would hold: the finite states' metrics, every true pose."""
        r, e_x, e_y, e_phi, d_q, des = values.r, values.e_x, values.e_y, values.e_phi, \
            values.d_q, values.des
        nu = np.where(done, 0.0, values.nu)  # halted at the end
        omega = np.where(done, 0.0, values.omega)
        wr, wl = wheel_speeds(nu, omega, s.wheel_radius, s.half_track)
        logged = (tr, r, e_x, e_y, e_phi, d_q, nu, omega, k_mov, *q, des.x, des.y, des.phi, wr,
                  wl)
        finite = np.logical_and.reduce([np.isfinite(v) for v in logged])
        keep = rows[finite]
        step = np.hypot(q[0] - live.last_x[rows], q[1] - live.last_y[rows])
        add = np.where(live.has_state[rows], step, 0.0)[finite]
        ay, ap = np.abs(e_y[finite]), np.abs(e_phi[finite])
        live.put(keep, states=live.states[keep] + 1, sum_e_y2=live.sum_e_y2[keep] + ay * ay,
                 max_e_y=np.maximum(live.max_e_y[keep], ay), travelled=live.travelled[keep] + add,
                 max_e_phi=np.maximum(live.max_e_phi[keep], ap), has_state=True,
                 last_t=tr[finite], last_x=q[0][finite], last_y=q[1][finite])
        slots = live.slot[rows]
        tx, ty = chairs.x[slots], chairs.y[slots]
        live.put(rows, truth_x=tx, truth_y=ty)
        ids = live.ids[rows]
        if self._vertices is not None:  # only positions that may raise a trial's maximum
            bound = self._vertices.bound(live.leg[rows], r, tx, ty)
            maybe = ~(bound <= self._worst[ids])
            ids, tx, ty = ids[maybe], tx[maybe], ty[maybe]
        self._buffer.append((ids, np.column_stack((tx, ty))))

    def _reason(self, live: _Live, row: int, leg: int, code: int, values: StepResult,
                j: int, stalled: float) -> tuple[str, str]:
        """(outcome, reason) of a trial whose step ended it, worded as :class:`Recovery`."""
        kind = Verdict(code)
        piece = self._stack.pieces[leg].index
        if kind is Verdict.ARRIVED:
            return COMPLETED, ARRIVED
        if kind is Verdict.FAILED:
            r = float(values.r[j])
            return ABORTED, failure_reason(Status(int(values.status[j])), r, piece)
        if kind is Verdict.STALLED:
            return ABORTED, stall_reason(piece, stalled)
        if kind is Verdict.OVERSHOT:
            remaining = self._metres.remaining(np.array([leg]), np.array([float(values.r[j])]))
            limit = float(live.settings.e_x_max[row])
            return ABORTED, overshoot_reason(piece, -float(remaining[0]), limit)
        e_x, e_y, e_phi, d_q, nu, omega = (float(getattr(values, k)[j]) for k in _ERRORS)
        step = values._replace(e_x=e_x, e_y=e_y, e_phi=e_phi, d_q=d_q, nu=nu, omega=omega)
        config = self.trials[int(live.ids[row])].config
        return ABORTED, f"{limit_breach(step, config)} on piece {piece}"

    def _command(self, live: _Live, chairs: ChairFleet, rows: IntArray, s: Settings,
                 nu: FloatArray, omega: FloatArray, t: float) -> IntArray:
        """Send each step's command, quantised, and wait ``encoder_timeout`` for the next
        frame; returns the rows whose command the frame encoder would refuse."""
        wr, wl = wheel_speeds(nu, omega, s.wheel_radius, s.half_track)
        right, left, ok = self.codec.quantise_commands(wr, wl)
        slots = live.slot[rows]
        full_r, full_l = np.zeros(len(chairs.t)), np.zeros(len(chairs.t))
        full_r[slots], full_l[slots] = right, left
        chairs.command(full_r, full_l, self._mask(chairs, slots[ok]))
        deadline = t + s.encoder_timeout
        live.put(rows, deadline=deadline, chain=receive_until(t, deadline))
        return rows[~ok]

    # -- ends ----------------------------------------------------------------------------------

    def _finish(self, live: _Live, reasons: dict[int, tuple[str, str]],
                refused: IntArray) -> None:
        """End the trials of ``reasons``; leave those of ``refused`` to the per-trial loop."""
        for row in refused:
            self.outcomes[int(live.ids[row])].supported = False
        if not reasons and not len(refused):
            return
        rows = np.zeros(len(live), dtype=bool)
        rows[list(reasons)] = True
        rows[refused] = True
        self._end(live, rows, lambda row: reasons.get(row, ("", "")))

    def _end(self, live: _Live, rows: BoolArray,
             ending: Callable[[int], tuple[str, str]]) -> None:
        """Finish the trials at ``rows`` with their (outcome, reason); drop them from ``live``."""
        if not np.any(rows):
            return
        for row in np.flatnonzero(rows):
            out = self.outcomes[int(live.ids[row])]
            out.outcome, out.reason = ending(int(row))
            out.sums = Sums(
                jumps=int(live.jumps[row]), states=int(live.states[row]),
                duration=float(live.last_t[row]), sum_e_y2=float(live.sum_e_y2[row]),
                max_e_y=float(live.max_e_y[row]), max_e_phi=float(live.max_e_phi[row]),
                travelled=float(live.travelled[row]),
                last_odometry=(float(live.last_x[row]), float(live.last_y[row])),
                last_truth=(float(live.truth_x[row]), float(live.truth_y[row])))
        live.keep(~rows)

    def _flush(self) -> None:
        """Measure the buffered true positions' distance from the path; keep each maximum."""
        if not self._buffer:
            return
        ids = np.concatenate([i for i, _ in self._buffer])
        xy = np.concatenate([p for _, p in self._buffer])
        self._buffer = []
        if len(ids):
            np.maximum.at(self._worst, ids, self.reference.distances(xy))


@dataclass(frozen=True)
class _Vertices:
    """Where each leg's r falls among the reference polyline's vertices.

    The reference distance of a point p (:meth:`PathReference.distances`) is its distance
    from the segments next to its nearest vertex, so it is at most |p − v| for *any* vertex
    v. The vertices nearest to the trial's projection give a bound: a true position whose
    bound does not exceed the trial's largest deviation so far cannot change it, and need
    not be measured (the maximum stays exact).
    """

    grids: StackedGrids
    points: FloatArray

    @classmethod
    def of(cls, model: PathModel, reference: Reference, per_sample: int) -> _Vertices | None:
        """The lookup for the legs of ``model``; None when ``reference`` is not its polyline
        of ``per_sample`` vertices per sample interval (no bound then)."""
        grids = [piece.dense(per_sample)[0] for piece in model.pieces]
        sizes = np.array([len(r) for r in grids])
        if sizes.sum() != len(reference.points):
            return None
        offsets = np.concatenate(([0], np.cumsum(sizes)[:-1])).astype(np.intp)
        legs = list(reversed(range(len(grids))))  # the recovery order
        order = np.concatenate([np.arange(sizes[i]) + offsets[i] for i in legs])
        return cls(StackedGrids(tuple(grids[i] for i in legs)), reference.points[order])

    def bound(self, leg: IntArray, r: FloatArray, x: FloatArray, y: FloatArray) -> FloatArray:
        """An upper bound of each position's reference distance, m (inf off the piece)."""
        end = self.grids.end[leg]
        inside = (r >= 0.0) & (r <= end)
        v = self.points[self.grids.near(leg, np.clip(r, 0.0, end))]  # any vertex bounds
        return np.where(inside, np.hypot(x - v[:, 0], y - v[:, 1]), np.inf)
