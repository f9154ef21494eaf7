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
- the schedule of :class:`~sirius_cli.trial.SimLink` and :func:`sirius_cli.replay.run_link`:
  encoder frames at 100 Hz with the node's seeded losses, status frames at 10 Hz, the
  200 ms encoder timeout counted exactly as the loop counts it, commands quantised as the
  ``WheelSpeedCmd`` frame quantises them.

So a trial gives the same metrics here as one :func:`~sirius_cli.trial.simulate_trial`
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

from sirius_cli import elementwise as ew
from sirius_cli.bound import Tube
from sirius_cli.config import SiriusConfig
from sirius_cli.control import SolverSettings
from sirius_cli.engine import (
    ABORTED,
    EngineStep,
    Follower,
    PaperFollower,
    RecoveryEngine,
    Settings,
)
from sirius_cli.metrics import Sums
from sirius_cli.odometry import odometry_step
from sirius_cli.path import PathModel, StackedGrids
from sirius_cli.replay import REST_WAIT, timeout_reason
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
    """The recorded path as a polyline (:class:`sirius_cli.metrics.PathReference`)."""

    @property
    def points(self) -> FloatArray: ...
    def distances(self, xy: FloatArray) -> FloatArray: ...


@dataclass(frozen=True)
class FleetTrial:
    """One trial: its settings (gains, limits, recovery, the replaying chair's geometry),
    its start pose (the odometry's, m, m, rad), the simulated chair, its seed, and where the
    chair truly starts (None: at ``start``; see :func:`sirius_cli.trial.plan_trial`)."""

    config: SiriusConfig
    start: Pose
    chair: ChairParams
    seed: int
    chair_start: Pose | None = None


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
    :meth:`sirius_cli.trial.SimLink.receive` does — rounded twice, like the loop."""
    until: FloatArray = now + np.maximum(deadline - now, 0.0)
    return until


def supported(trial: FleetTrial) -> bool:
    """Whether the engine models this trial's chair (no delayed frames)."""
    return trial.chair.delay_rate == 0.0


# -- the live trials ----------------------------------------------------------------------------


_STATE = ("ids", "started", "t0", "deadline", "chain", "n_right", "n_left", "x", "y", "phi",
          "states", "sum_e_y2", "max_e_y", "max_e_phi", "travelled", "has_state", "last_t",
          "last_x", "last_y", "truth_x", "truth_y")


Column = NDArray[Any]
"""A column of :class:`_Live`: one value per trial, of the column's dtype (float, int, bool)."""


@dataclass
class _Live:
    """Every running trial's state, one array element per trial (compacted as they end)."""

    columns: dict[str, Column]
    settings: Settings

    def __getattr__(self, name: str) -> Column:
        columns: dict[str, Column] | None = self.__dict__.get("columns")
        if columns is not None and name in columns:
            return columns[name]
        raise AttributeError(name)

    def set(self, **values: Column) -> None:
        """Replace whole columns."""
        self.columns.update(values)

    def put(self, rows: IntArray | slice, **values: Column | float) -> None:
        """Write ``values`` into the rows ``rows`` of their columns."""
        for name, value in values.items():
            self.columns[name][rows] = value

    def keep(self, rows: BoolArray) -> None:
        """Drop the trials outside ``rows``."""
        self.columns = {k: v[rows] for k, v in self.columns.items()}
        self.settings = self.settings.take(rows)

    def __len__(self) -> int:
        return len(self.columns["ids"])


def _live(trials: Sequence[FleetTrial], rows: IntArray, settings: Settings) -> _Live:
    """The trials at ``rows`` before their first tick; ``settings``: the settings of every
    trial (the engine's), of which the live trials take theirs."""
    n = len(rows)
    zeros, falses = np.zeros(n), np.zeros(n, dtype=bool)
    timeout = np.array([trials[i].config.recovery.encoder_timeout for i in rows])
    starts = np.array([trials[i].start for i in rows], dtype=np.float64).reshape(n, 3)
    columns: dict[str, Column] = {name: zeros.copy() for name in _STATE}
    columns.update(
        ids=rows.astype(np.intp), started=falses.copy(), has_state=falses.copy(),
        states=np.zeros(n, np.intp), deadline=timeout.copy(), chain=receive_until(0.0, timeout),
        x=starts[:, 0].copy(), y=starts[:, 1].copy(), phi=starts[:, 2].copy(),
        truth_x=np.full(n, np.nan), truth_y=np.full(n, np.nan),
        last_x=np.full(n, np.nan), last_y=np.full(n, np.nan),
    )
    return _Live(columns, settings if n == len(trials) else settings.take(rows))


# -- the engine ---------------------------------------------------------------------------------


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
    tubes
        The recording's tubes (:attr:`sirius_cli.bound.CheckReport.tubes`).
    follower
        The controller of every trial (:func:`sirius_cli.engine.follower_for`); default
        the paper's path follower with ``settings``.
    """

    model: PathModel
    trials: Sequence[FleetTrial]
    codec: ChairCodec
    reference: Reference
    settings: SolverSettings = field(default_factory=SolverSettings)
    tubes: Sequence[Tube] = ()
    per_sample: int = 4
    follower: Follower | None = None
    outcomes: list[FleetOutcome] = field(init=False)
    _engine: RecoveryEngine = field(init=False)
    _vertices: _Vertices | None = field(init=False)
    _worst: FloatArray = field(init=False)
    _buffer: list[tuple[IntArray, FloatArray]] = field(init=False, default_factory=list)
    _settling: list[tuple[IntArray, IntArray]] = field(init=False, default_factory=list)

    def __post_init__(self) -> None:
        self._engine = RecoveryEngine(self.model, [t.config for t in self.trials],
                                      self.follower or PaperFollower(self.settings),
                                      self.tubes)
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
                            np.array([self.trials[i].chair_start or self.trials[i].start
                                      for i in rows]).reshape(-1, 3),
                            [self.trials[i].seed for i in rows])
        live = _live(self.trials, rows, self._engine.settings)
        live.set(slot=np.arange(len(rows), dtype=np.intp))
        k = 0
        while len(live):
            self._tick(live, chairs, k)
            k += 1
            if k % FLUSH_EVERY == 0:
                self._flush()
        self._rest(chairs)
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
        whole = len(live) == len(chairs)  # every chair, in order: no masks, no gathers
        mask = None if whole else self._mask(chairs, live.slot)
        chairs.advance_to(t, mask)
        lost = chairs.frame_lost(mask)
        got = ~lost if whole else ~lost[live.slot]
        counts = chairs.read_encoders(mask if whole and got.all() else
                                      self._mask(chairs, live.slot[got]))
        if not whole:
            counts = counts[:, live.slot]
        late = got & (t > live.deadline)  # the loop's own clock check
        if late.any():
            self._end(live, late, self._timeout_reasons(live))
            got, counts = got[~late], counts[:, ~late]
        if len(got) and got.all():
            self._step(live, chairs, t, np.arange(len(got)), counts)
        elif np.any(got):
            self._step(live, chairs, t, np.flatnonzero(got), counts[:, got])
        if k % STATUS_EVERY == 0 and len(live):
            self._status(live, t)

    @staticmethod
    def _mask(chairs: ChairFleet, slots: IntArray) -> BoolArray:
        mask = np.zeros(len(chairs.t), dtype=bool)
        mask[slots] = True
        return mask

    @staticmethod
    def _timeout_reasons(live: _Live) -> Callable[[int], tuple[str, str]]:
        timeout = ew.as_array(live.settings.encoder_timeout)
        return lambda row: (ABORTED, timeout_reason(float(timeout[row])))

    def _status(self, live: _Live, t: float) -> None:
        """A status frame at t: the loop checks its clock and waits again (no e-stop here)."""
        self._end(live, t > live.deadline, self._timeout_reasons(live))
        live.set(chain=receive_until(t, live.deadline))

    # -- one control step of the trials that got an encoder frame --------------------------------

    def _step(self, live: _Live, chairs: ChairFleet, t: float, rows: IntArray,
              counts: NDArray[np.int64]) -> None:
        """Odometry, then one recovery step, for the trials at ``rows`` (frames at t)."""
        at = _all(rows, live)  # a slice when the rows are every trial: views, not copies
        s = live.settings if isinstance(at, slice) else live.settings.take(rows)
        n_r, n_l = counts[0].astype(np.float64), counts[1].astype(np.float64)
        first = ~live.started[at]
        prev_r, prev_l, t0 = live.n_right[at], live.n_left[at], live.t0[at]
        if first.any():  # a trial's first frame: no motion yet, its clock starts
            prev_r, prev_l = np.where(first, n_r, prev_r), np.where(first, n_l, prev_l)
            t0 = np.where(first, t, t0)
        pose = (live.x[at], live.y[at], live.phi[at])
        x, y, phi = map(ew.as_array, odometry_step(pose, n_r - prev_r, n_l - prev_l, s))
        tr = t - t0
        live.put(at, n_right=n_r, n_left=n_l, x=x, y=y, phi=phi, t0=t0, started=True)
        wheels = (n_r / s.counts_per_rad, n_l / s.counts_per_rad)
        step = self._engine.step(live.ids[at], tr, (x, y, phi), wheels)
        self._log(live, chairs, rows, tr, (x, y, phi), step)
        going = ~step.done
        right, left = map(ew.as_array, step.command)
        refused = self._command(live, chairs, rows[going], ew.as_array(s.encoder_timeout)[going],
                                right[going], left[going], t)
        reasons = {int(rows[j]): self._engine.reason(step, int(j))
                   for j in np.flatnonzero(step.done)}
        if reasons:  # the loop sends zero and waits for the wheels to stand still
            ended = live.slot[rows[step.done]]
            chairs.command(np.zeros(len(chairs.t)), np.zeros(len(chairs.t)),
                           self._mask(chairs, ended))
            self._settling.append((live.ids[rows[step.done]], ended))
        self._finish(live, reasons, refused)

    def _log(self, live: _Live, chairs: ChairFleet, rows: IntArray, tr: FloatArray,
             q: tuple[FloatArray, FloatArray, FloatArray], step: EngineStep) -> None:
        """What the run log would hold: the finite states' metrics, every true pose."""
        v = step.values
        r, e_x, e_y, e_phi, d_q, des = v.r, v.e_x, v.e_y, v.e_phi, v.d_q, v.des
        r, e_y, e_phi = ew.as_array(r), ew.as_array(e_y), ew.as_array(e_phi)
        halted = [np.where(step.done, 0.0, value) if ew.any_true(step.done) else value
                  for value in (v.nu, v.omega, *step.law_wheels)]  # as logged at the end
        logged = (tr, r, e_x, e_y, e_phi, d_q, halted[0], halted[1], step.k_mov, *q, des.x,
                  des.y, des.phi, halted[2], halted[3], *step.command)
        every = _all_finite(logged)
        finite = np.ones(len(rows), dtype=bool) if every else np.logical_and.reduce(
            [np.isfinite(value) for value in logged])
        at = _all(rows, live)
        keep = at if every else rows[finite]

        def kept(value: FloatArray) -> FloatArray:
            return value if every else value[finite]

        moved = np.hypot(q[0] - live.last_x[at], q[1] - live.last_y[at])
        add = kept(np.where(live.has_state[at], moved, 0.0))
        ay, ap = np.abs(kept(e_y)), np.abs(kept(e_phi))
        live.put(keep, states=live.states[keep] + 1, sum_e_y2=live.sum_e_y2[keep] + ay * ay,
                 max_e_y=np.maximum(live.max_e_y[keep], ay), travelled=live.travelled[keep] + add,
                 max_e_phi=np.maximum(live.max_e_phi[keep], ap), has_state=True,
                 last_t=kept(tr), last_x=kept(q[0]), last_y=kept(q[1]))
        slots = live.slot[at]
        whole = len(slots) == len(chairs)  # every chair, in order
        tx, ty = (chairs.x, chairs.y) if whole else (chairs.x[slots], chairs.y[slots])
        live.put(at, truth_x=tx, truth_y=ty)
        ids = live.ids[rows]
        if self._vertices is not None:  # only positions that may raise a trial's maximum
            legs = step.legs
            assert isinstance(legs, np.ndarray)  # a step of many trials
            bound = self._vertices.bound(legs, r, tx, ty)
            maybe = ~(bound <= self._worst[ids])
            ids, tx, ty = ids[maybe], tx[maybe], ty[maybe]
        self._buffer.append((ids, np.column_stack((tx, ty))))

    def _command(self, live: _Live, chairs: ChairFleet, rows: IntArray, timeout: FloatArray,
                 wr: FloatArray, wl: FloatArray, t: float) -> IntArray:
        """Send each step's wheel-speed command (rad/s), quantised, and wait ``timeout``
        (the trials' ``encoder_timeout``, s) for the next frame; returns the rows whose
        command the frame encoder would refuse."""
        right, left, ok = self.codec.quantise_commands(wr, wl)
        slots = live.slot[rows]
        if len(slots) == len(chairs) and ok.all():  # every chair, in order
            chairs.command(right, left)
        else:
            full_r, full_l = np.zeros(len(chairs.t)), np.zeros(len(chairs.t))
            full_r[slots], full_l[slots] = right, left
            chairs.command(full_r, full_l, self._mask(chairs, slots[ok]))
        deadline = t + timeout
        live.put(_all(rows, live), deadline=deadline, chain=receive_until(t, deadline))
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
                jumps=self._engine.jumps(int(live.ids[row])), states=int(live.states[row]),
                duration=float(live.last_t[row]), sum_e_y2=float(live.sum_e_y2[row]),
                max_e_y=float(live.max_e_y[row]), max_e_phi=float(live.max_e_phi[row]),
                travelled=float(live.travelled[row]),
                last_odometry=(float(live.last_x[row]), float(live.last_y[row])),
                last_truth=(float(live.truth_x[row]), float(live.truth_y[row])))
        live.keep(~rows)

    def _rest(self, chairs: ChairFleet) -> None:
        """The true pose at rest of the trials a step ended: their chairs run on under the
        zero command until ``REST_WAIT`` after the last end (a stopped wheel is braked to
        exactly zero, so the pose is the one the loop sees once the counts stand still)."""
        if not self._settling:
            return
        ids = np.concatenate([i for i, _ in self._settling])
        slots = np.concatenate([k for _, k in self._settling])
        ends = np.rint(chairs.t[slots] * RATE).astype(np.intp)  # each chair's end tick
        wait = round(REST_WAIT * RATE)
        for k in range(int(ends.min()) + 1, int(ends.max()) + wait + 1):  # the node's ticks
            chairs.advance_to(k / RATE, self._mask(chairs, slots[(ends < k) & (k <= ends + wait)]))
        xy = np.column_stack((chairs.x[slots], chairs.y[slots]))
        for trial, (x, y) in zip(ids.tolist(), xy.tolist(), strict=True):
            out = self.outcomes[trial]
            out.sums = replace(out.sums, last_truth=(x, y))
        self._buffer.append((ids, xy))

    def _flush(self) -> None:
        """Measure the buffered true positions' distance from the path; keep each maximum."""
        if not self._buffer:
            return
        ids = np.concatenate([i for i, _ in self._buffer])
        xy = np.concatenate([p for _, p in self._buffer])
        self._buffer = []
        if len(ids):
            np.maximum.at(self._worst, ids, self.reference.distances(xy))


def _all(rows: IntArray, live: _Live) -> IntArray | slice:
    """``rows`` (ascending, distinct) as a slice when they are every live trial."""
    return slice(None) if len(rows) == len(live) else rows


def _all_finite(values: Sequence[ew.FloatOrArray]) -> bool:
    """Whether every element of ``values`` is finite: their sum is finite exactly then
    (a NaN or an infinity survives any sum), unless finite values overflow — then the
    caller's elementwise check decides (False here)."""
    total = values[0] + values[1]
    for value in values[2:]:
        total += value
    return bool(np.isfinite(total).all())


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
    xs: FloatArray
    ys: FloatArray
    """The vertices' X and Y (m), each contiguous, in the grids' order."""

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
        points = reference.points[order]
        return cls(StackedGrids(tuple(grids[i] for i in legs)),
                   np.ascontiguousarray(points[:, 0]), np.ascontiguousarray(points[:, 1]))

    def bound(self, leg: IntArray, r: FloatArray, x: FloatArray, y: FloatArray) -> FloatArray:
        """An upper bound of each position's reference distance, m (inf off the piece)."""
        end = self.grids.end[leg]
        inside = (r >= 0.0) & (r <= end)
        v = self.grids.near(leg, np.clip(r, 0.0, end))  # any vertex bounds
        return np.where(inside, np.hypot(x - self.xs[v], y - self.ys[v]), np.inf)
