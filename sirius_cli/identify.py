"""Identification of the chair's drive: lag, delay and limits from commands and encoders.

The model is the simulated chair's own (:func:`sirius_drivers.chair.motor_response`, one
implementation): each wheel follows its speed command θ̇*, ``delay`` seconds late, through
a first-order lag τ_m with an acceleration limit a_max,

    dθ̇/dt(t) = sat_{a_max}((θ̇*(t − delay) − θ̇(t)) / τ_m),

the command pair scaled down to the speed limit with its ratio kept, and zero ``watchdog``
seconds after the last command. Given when each command was sent and the encoder angles at
each frame, :func:`fit_chair` finds τ_m, delay and a_max by least squares (scipy's trust
region reflective method, robust soft-L1 loss against frame jitter): the residuals are the
mean wheel speeds over 0.1 s windows (Δθ / Δt, rad/s, one window per reading), predicted
minus measured: a model error shows as a transient and does not accumulate as an angle error
would, while count noise and frame jitter are averaged over the window. Each
wheel is fitted on its own and both together (the symmetric model a ``[chair]`` table
holds).

The data come from a python-can capture (``WheelSpeedCmd`` and ``EncoderCounts`` frames:
:func:`excitation_from_frames`), a run log's states (the commands and the odometry, whose
arcs give back the wheel angles exactly: :func:`excitation_from_states`), or a live
identification manoeuvre (:func:`manoeuvre`, driven by :func:`drive_manoeuvre`): small
wheel-speed steps that show the lag, short strong doublets that show the acceleration
limit, each undone by its mirror image so that the chair ends where it began.

Uncertainties are one standard deviation from the Gauss–Newton covariance s²(JᵀJ)⁻¹ of the
fit; an acceleration limit that the data never reach (no ramp phase anywhere) is reported
as a lower bound, and a speed limit that no command exceeded keeps the configured value.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace

import can
import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from sirius_cli.bus import signals_held
from sirius_cli.config import ChairDynamics, RecoveryTuning, RobotGeometry
from sirius_cli.decimate import Unwrapper
from sirius_cli.dynamics import limit_command, motor_response
from sirius_cli.errors import BadInputError, FrameError
from sirius_cli.kinematics import wrap_angle
from sirius_cli.records import ReplayState
from sirius_cli.replay import BusLink, timeout_reason
from sirius_drivers.chair import ChairParams
from sirius_drivers.codec import ChairCodec

FloatArray = NDArray[np.float64]

WATCHDOG = ChairParams().watchdog
"""s: the chair stops this long after the last command (docs/design.md §4)."""
BRAKE = ChairParams().brake_speed
"""rad/s: the chair's brake and dead band, as the simulated chair has it."""
_MIN_SAMPLES = 20
_SCALAR = 4  # readings between two target changes below which the model runs on floats
WINDOW = 0.1
"""s: the residuals are mean wheel speeds over windows this long (overlapping, one per
reading): white count noise and frame jitter shrink with the window, model errors do not
accumulate past it."""


# --------------------------------------------------------------------------- the data


@dataclass(frozen=True)
class Excitation:
    """Commands and measured wheel angles of one drive (the input of a fit).

    Attributes
    ----------
    command_t
        (M,) times the wheel-speed commands were sent, s, ascending.
    command
        (M, 2) the commands (right, left), rad/s.
    sample_t
        (K,) times of the encoder readings, s, strictly ascending.
    angle
        (K, 2) wheel angles (right, left) at those times, rad (any common offset).
    """

    command_t: FloatArray
    command: FloatArray
    sample_t: FloatArray
    angle: FloatArray

    def __post_init__(self) -> None:
        if self.sample_t.size < _MIN_SAMPLES:
            raise BadInputError(f"{self.sample_t.size} encoder readings: identification needs "
                                f"at least {_MIN_SAMPLES}")
        if self.command_t.size == 0 or not np.any(self.command != 0.0):
            raise BadInputError("no non-zero wheel-speed command: nothing moved the chair, "
                                "so there is nothing to identify")

    @property
    def speeds(self) -> FloatArray:
        """(K − 1, 2) measured mean wheel speeds over each encoder interval, rad/s."""
        speeds: FloatArray = np.diff(self.angle, axis=0) / np.diff(self.sample_t)[:, None]
        return speeds


def excitation(command_t: Sequence[float], command: Sequence[tuple[float, float]],
               sample_t: Sequence[float], angle: Sequence[tuple[float, float]]) -> Excitation:
    """An :class:`Excitation` from lists, times made relative to the first reading.

    Commands are sorted by time (a stable sort); readings whose time does not increase are
    dropped (a duplicate or out-of-order frame).
    """
    t_cmd, cmd = np.asarray(command_t, dtype=float), np.asarray(command, dtype=float)
    t_enc, ang = np.asarray(sample_t, dtype=float), np.asarray(angle, dtype=float)
    if t_enc.size == 0:
        raise BadInputError("no encoder readings: identification needs EncoderCounts frames")
    order = np.argsort(t_cmd, kind="stable")
    keep = np.concatenate([[True], t_enc[1:] > np.maximum.accumulate(t_enc)[:-1]])
    t0 = t_enc[0]
    return Excitation(t_cmd[order] - t0, cmd.reshape(-1, 2)[order], t_enc[keep] - t0,
                      ang.reshape(-1, 2)[keep])


def excitation_from_frames(frames: Iterable[can.Message], codec: ChairCodec,
                           geometry: RobotGeometry) -> Excitation:
    """The commands and encoder angles of a capture's frames (others are ignored).

    Encoder counts are unwrapped (int32 on the bus) and turned into wheel angles with the
    geometry's resolution; frames that do not decode are skipped.
    """
    unwrap = Unwrapper()
    c = geometry.counts_per_rad
    t_cmd: list[float] = []
    cmd: list[tuple[float, float]] = []
    t_enc: list[float] = []
    ang: list[tuple[float, float]] = []
    for msg in frames:
        if msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame:
            continue
        with contextlib.suppress(FrameError):
            if msg.arbitration_id == codec.command_id:
                cmd.append(codec.decode_command(msg))
                t_cmd.append(msg.timestamp)
            elif msg.arbitration_id == codec.encoder_id:
                n_r, n_l = unwrap.push(*codec.decode_counts(msg))
                ang.append((n_r / c, n_l / c))
                t_enc.append(msg.timestamp)
    if not t_cmd:
        raise BadInputError("no WheelSpeedCmd frame: identification needs the commands too "
                            "(record with --raw, or capture the whole bus)")
    return excitation(t_cmd, cmd, t_enc, ang)


def excitation_from_states(states: Sequence[ReplayState], geometry: RobotGeometry) -> Excitation:
    """The commands and wheel angles of a run log's states.

    Each state's command (``command_right``, ``command_left``: what was sent, the law's
    speeds led by the inner loop; ``wheel_right``, ``wheel_left`` in logs older than the
    inner loop, where the two were the same) was sent at its time ``t``; the
    wheel angles come back from the odometry: between two states the pose moved along the
    arc :func:`~sirius_cli.kinematics.arc_step` integrates, chord c at heading φ + Δφ/2, so
    ds = c / sinc(Δφ/2) and Δθ_{R,L} = (ds ± d Δφ) / R (the inverse of paper section 3).
    """
    if len(states) < 2:
        raise BadInputError(f"{len(states)} replay states: identification needs more")
    t = np.array([s.t for s in states])
    pose = np.array([(s.x, s.y, s.phi) for s in states])
    dphi = wrap_angle(np.diff(pose[:, 2]))
    heading = pose[:-1, 2] + 0.5 * dphi
    dx, dy = np.diff(pose[:, 0]), np.diff(pose[:, 1])
    half = 0.5 * dphi
    sinc = np.where(np.abs(half) < 1e-6, 1.0 - half * half / 6.0,
                    np.sin(half) / np.where(np.abs(half) < 1e-6, 1.0, half))
    ds = (dx * np.cos(heading) + dy * np.sin(heading)) / sinc
    r, d = geometry.wheel_radius, geometry.half_track
    step = np.column_stack([(ds + d * dphi) / r, (ds - d * dphi) / r])
    angle = np.vstack([np.zeros((1, 2)), np.cumsum(step, axis=0)])
    command = [_sent(s) for s in states]
    return excitation(t.tolist(), command, t.tolist(), angle.tolist())


def _sent(state: ReplayState) -> tuple[float, float]:
    """The wheel-speed command a state sent, rad/s."""
    if math.isnan(state.command_right) or math.isnan(state.command_left):
        return state.wheel_right, state.wheel_left
    return state.command_right, state.command_left


# --------------------------------------------------------------------------- the model


@dataclass(frozen=True)
class Timeline:
    """The targets a chair's controller holds: ``target[i]`` (rad/s, right and left) from
    ``t[i]`` (s) on — the commands, limited to the speed limit, and the watchdog's zeros."""

    t: FloatArray
    target: FloatArray


def timeline(data: Excitation, max_speed: float, watchdog: float = WATCHDOG) -> Timeline:
    """The controller's targets of ``data``'s commands: each command limited to
    ``max_speed`` (rad/s, ratio kept), a zero ``watchdog`` s after a command not followed
    by another in time; repeated targets merged."""
    right, left = limit_command(data.command[:, 0], data.command[:, 1], max_speed)
    held = np.column_stack([right, left])
    t = data.command_t
    silent = np.diff(t, append=math.inf) > watchdog
    times = np.concatenate([t, t[silent] + watchdog])
    targets = np.vstack([held, np.zeros((int(silent.sum()), 2))])
    order = np.argsort(times, kind="stable")
    times, targets = times[order], targets[order]
    changed = np.concatenate([[True], np.any(np.diff(targets, axis=0) != 0.0, axis=1)])
    return Timeline(times[changed], targets[changed])


@dataclass(frozen=True)
class WheelRun:
    """What the model predicts for one wheel: angles at the readings, rad, and the largest
    |target − speed| / τ at a target change, rad/s² (the limit binds where it exceeds a_max)."""

    angle: FloatArray
    demand: float


def wheel_response(change_t: FloatArray, target: FloatArray, sample_t: FloatArray,
                   tau: float, delay: float, accel: float, speed0: float = 0.0) -> WheelRun:
    """The model wheel's angles at ``sample_t`` (relative to the first), from ``speed0``.

    ``change_t`` (ascending) and ``target``: the controller's target changes of one wheel
    (:class:`Timeline`), seen by the motor ``delay`` s later. The motor law is
    :func:`~sirius_drivers.chair.motor_response`, exact between changes, evaluated for all
    readings between two changes at once.
    """
    times = change_t + delay
    start = sample_t[0]
    first = int(np.searchsorted(times, start, side="right"))
    goal = float(target[first - 1]) if first > 0 else 0.0
    edges = np.concatenate([[start], times[first:], [math.inf]])
    goals = np.concatenate([[goal], target[first:]])
    cuts = np.searchsorted(sample_t, edges, side="right")  # piece i: readings in (e_i, e_i+1]
    cuts[0] = 0  # and the first reading, at the start
    out = np.empty(sample_t.size)
    speed, angle, demand = speed0, 0.0, 0.0
    for i in range(goals.size):
        goal, t0 = float(goals[i]), float(edges[i])
        demand = max(demand, abs(goal - speed) / tau)
        inside = sample_t[cuts[i]:cuts[i + 1]]
        end = float(edges[i + 1])
        spans = np.append(inside - t0, end - t0) if math.isfinite(end) else inside - t0
        if spans.size == 0:
            continue
        if spans.size <= _SCALAR:  # floats: faster than numpy for a few readings
            ends = [motor_response(speed, goal, h, tau, accel, BRAKE) for h in spans.tolist()]
            speeds, travel = np.array([e[0] for e in ends]), np.array([e[1] for e in ends])
        else:
            speeds, travel = motor_response(speed, goal, spans, tau, accel, BRAKE)
        out[cuts[i]:cuts[i + 1]] = angle + travel[:inside.size]
        if math.isfinite(end):
            speed, angle = float(speeds[-1]), angle + float(travel[-1])
    return WheelRun(out, demand)


# --------------------------------------------------------------------------- the fit


@dataclass(frozen=True)
class Estimate:
    """One fitted model: values, their 1σ uncertainties, and the fit's quality.

    ``motor_lag`` s, ``delay`` s, ``max_wheel_accel`` rad/s² (a lower bound when
    ``accel_reached`` is False: the limit never bound, any larger value fits as well).
    ``r2``: 1 − Σ residual² / Σ (speed − mean)², of the mean wheel speeds; ``rms``: the
    residuals' root mean square, rad/s.
    """

    wheels: str
    motor_lag: float
    delay: float
    max_wheel_accel: float
    sigma_lag: float
    sigma_delay: float
    sigma_accel: float
    accel_reached: bool
    r2: float
    rms: float
    samples: int


@dataclass(frozen=True)
class TrustBounds:
    """When a fit is good enough to write down (:meth:`Identification.problems`)."""

    min_r2: float = 0.9
    max_relative_lag: float = 0.2
    max_delay_sigma: float = 0.01  # s


@dataclass(frozen=True)
class Identification:
    """The symmetric model (both wheels alike, for ``[chair]``), each wheel's own, and the
    speed limit (``max_speed_exercised`` False: no command reached it; the value is kept)."""

    both: Estimate
    right: Estimate
    left: Estimate
    max_wheel_speed: float
    max_speed_exercised: bool
    largest_command: float
    bounds: TrustBounds = field(default_factory=TrustBounds)

    def dynamics(self) -> ChairDynamics:
        """The ``[chair]`` table: the symmetric model, but each wheel's own lag (or
        acceleration limit, where both wheels reached theirs) where the two wheels' fits
        differ by more than ``DIFFERENT`` times the uncertainty of their difference."""
        b, right, left = self.both, self.right, self.left
        table = ChairDynamics(motor_lag=b.motor_lag, delay=b.delay,
                              max_wheel_accel=b.max_wheel_accel,
                              max_wheel_speed=self.max_wheel_speed)
        if _differ(right.motor_lag, left.motor_lag, right.sigma_lag, left.sigma_lag):
            table = replace(table, motor_lag=right.motor_lag, motor_lag_left=left.motor_lag)
        if right.accel_reached and left.accel_reached and _differ(
                right.max_wheel_accel, left.max_wheel_accel, right.sigma_accel, left.sigma_accel):
            table = replace(table, max_wheel_accel=right.max_wheel_accel,
                            max_wheel_accel_left=left.max_wheel_accel)
        return table

    def problems(self) -> list[str]:
        """Why the fit is not to be trusted ([] when it is): poor agreement, or a lag or
        delay the data do not pin down."""
        out = []
        for est in (self.both, self.right, self.left):
            if not est.r2 >= self.bounds.min_r2:
                out.append(f"{est.wheels}: the model explains {est.r2:.1%} of the wheel-speed "
                           f"variance (need {self.bounds.min_r2:.0%})")
            if not est.sigma_lag <= self.bounds.max_relative_lag * est.motor_lag:
                out.append(f"{est.wheels}: motor lag {est.motor_lag:.3f} ± {est.sigma_lag:.3f} s "
                           f"is not pinned down")
            if not est.sigma_delay <= self.bounds.max_delay_sigma:
                out.append(f"{est.wheels}: delay {est.delay * 1e3:.1f} ± "
                           f"{est.sigma_delay * 1e3:.1f} ms is not pinned down")
        return out


DIFFERENT = 3.0
"""How many standard deviations of their difference two wheels' fitted values must be apart
for the ``[chair]`` table to give each wheel its own (else the symmetric fit, which is the
better determined)."""


def _differ(right: float, left: float, sigma_right: float, sigma_left: float) -> bool:
    """Whether two wheels' estimates differ by more than ``DIFFERENT`` σ of the difference."""
    return abs(right - left) > DIFFERENT * math.hypot(sigma_right, sigma_left)


_LOWER = np.array([math.log(1e-3), 0.0, math.log(1e-2)])
_UPPER = np.array([math.log(10.0), 1.0, math.log(1e4)])
_STARTS = ((0.2, 0.01), (0.2, 0.06))  # (τ s, delay s) starting points; a from the data


def _unpack(x: FloatArray) -> tuple[float, float, float]:
    return math.exp(x[0]), float(x[1]), math.exp(x[2])


class _Problem:
    """The residuals of one fit: the given wheels of ``data`` under one (τ, delay, a)."""

    def __init__(self, data: Excitation, line: Timeline, wheels: Sequence[int],
                 window: int) -> None:
        self.data, self.line, self.wheels, self.window = data, line, tuple(wheels), window
        t = data.sample_t
        self.dt = t[window:] - t[:-window]
        self.measured = np.concatenate([self.mean_speed(data.angle[:, w]) for w in self.wheels])
        first = data.speeds[0]
        self.speed0 = [float(first[w]) for w in self.wheels]

    def mean_speed(self, angle: FloatArray) -> FloatArray:
        """Mean speeds over ``window`` readings (overlapping), rad/s."""
        speeds: FloatArray = (angle[self.window:] - angle[:-self.window]) / self.dt
        return speeds

    def runs(self, x: FloatArray) -> list[WheelRun]:
        tau, delay, accel = _unpack(x)
        return [wheel_response(self.line.t, self.line.target[:, w], self.data.sample_t, tau,
                               delay, accel, s0) for w, s0 in zip(self.wheels, self.speed0,
                                                                  strict=True)]

    def residuals(self, x: FloatArray) -> FloatArray:
        predicted = np.concatenate([self.mean_speed(run.angle) for run in self.runs(x)])
        residuals: FloatArray = predicted - self.measured
        return residuals


def _start_accel(problem: _Problem) -> float:
    """A starting a_max, rad/s²: the largest change of the measured mean speeds over one
    window (robust: the 99th percentile), a little raised."""
    w, t = problem.window, problem.data.sample_t
    speeds = problem.measured.reshape(len(problem.wheels), -1)
    if speeds.shape[1] <= w:
        return 1.0
    span = t[2 * w:] - t[:-2 * w] if w > 0 else np.diff(t)
    change = np.abs(speeds[:, w:] - speeds[:, :-w]) / (0.5 * span[None, :])
    return float(np.clip(1.5 * np.percentile(change, 99), 0.1, 1e3))


def _estimate(problem: _Problem, label: str,
              starts: Sequence[tuple[float, float, float]] | None = None) -> Estimate:
    """Least squares from each start (τ s, delay s, a rad/s²; default: :data:`_STARTS`
    with a from the data); the best, with its covariance."""
    a0 = _start_accel(problem)
    quantum = 1.0 / float(np.median(problem.dt)) * 1e-3  # ~ a milliradian per interval
    best = None
    for tau0, delay0, accel0 in starts or [(tau, delay, a0) for tau, delay in _STARTS]:
        x0 = np.clip([math.log(tau0), delay0, math.log(accel0)], _LOWER + 1e-9, _UPPER - 1e-9)
        result = least_squares(problem.residuals, x0, bounds=(_LOWER, _UPPER),
                               loss="soft_l1", f_scale=max(quantum, 1e-3),
                               x_scale=np.array([0.3, 0.01, 0.3]), ftol=1e-6, xtol=1e-6,
                               max_nfev=60)
        if best is None or result.cost < best.cost:
            best = result
    assert best is not None
    return _summarise(problem, best.x, best.jac, best.fun, label)


def _summarise(problem: _Problem, x: FloatArray, jac: FloatArray, fun: FloatArray,
               label: str) -> Estimate:
    tau, delay, accel = _unpack(x)
    m, n = fun.size, x.size
    s2 = float(fun @ fun) / max(m - n, 1)
    cov = np.linalg.pinv(jac.T @ jac) * s2 * problem.window  # overlapping windows
    sigma = np.sqrt(np.maximum(np.diag(cov), 0.0))
    demand = max(run.demand for run in problem.runs(x))
    reached = demand > accel * 1.0001
    spread = problem.measured - problem.measured.mean()
    total = float(spread @ spread)
    return Estimate(
        wheels=label, motor_lag=tau, delay=delay,
        max_wheel_accel=accel if reached else min(demand, accel),
        sigma_lag=tau * float(sigma[0]), sigma_delay=float(sigma[1]),
        sigma_accel=accel * float(sigma[2]) if reached else math.inf,
        accel_reached=reached,
        r2=1.0 - float(fun @ fun) / total if total > 0.0 else 0.0,
        rms=math.sqrt(float(fun @ fun) / m), samples=m,
    )


def fit_chair(data: Excitation, prior: ChairDynamics | None = None,
              bounds: TrustBounds | None = None) -> Identification:
    """Fit the chair model to ``data``: both wheels alike, and each wheel on its own.

    ``prior``: the configured ``[chair]``; its ``max_wheel_speed`` limits the commands in
    the model and is kept when no command exceeds it.
    """
    prior = prior or ChairDynamics()
    line = timeline(data, prior.max_wheel_speed)
    largest = float(np.max(np.abs(data.command)))
    window = max(1, round(WINDOW / float(np.median(np.diff(data.sample_t)))))
    both = _estimate(_Problem(data, line, (0, 1), window), "both wheels")
    accel = both.max_wheel_accel * (1.0 if both.accel_reached else 2.0)  # above a bound
    start = [(both.motor_lag, both.delay, accel)]  # each wheel from both
    right = _estimate(_Problem(data, line, (0,), window), "right wheel", start)
    left = _estimate(_Problem(data, line, (1,), window), "left wheel", start)
    return Identification(both, right, left, prior.max_wheel_speed,
                          largest > prior.max_wheel_speed, largest, bounds or TrustBounds())


# --------------------------------------------------------------------------- the manoeuvre


@dataclass(frozen=True)
class Manoeuvre:
    """The live identification drive: wheel-speed steps (both wheels alike, so the chair
    moves straight), rad/s, each held for its duration, s; and its safety bounds.

    ``max_travel`` (m) and ``max_turn`` (rad): the supervisor stops the drive when the
    odometry leaves them.
    """

    steps: tuple[tuple[float, float], ...]
    max_travel: float = 0.15
    max_turn: float = math.radians(10.0)

    @property
    def duration(self) -> float:
        """Length of the drive, s."""
        return sum(d for _, d in self.steps)

    def command_at(self, elapsed: float) -> float:
        """The wheel-speed command ``elapsed`` s after the start, rad/s (0 after the end)."""
        for speed, duration in self.steps:
            if elapsed < duration:
                return speed
            elapsed -= duration
        return 0.0

    def reach(self) -> float:
        """The largest distance from the start an ideal, lag-free chair reaches, wheel rad."""
        angle, far = 0.0, 0.0
        for speed, duration in self.steps:
            angle += speed * duration
            far = max(far, abs(angle))
        return far


def manoeuvre(prior: ChairDynamics | None = None) -> Manoeuvre:
    """Small steps (0.15 and 0.45 rad/s for 0.6 s, each undone by its mirror image) for the
    lag; strong 0.1 s doublets (±3 and ±8 rad/s, capped at 80 % of the speed limit) that
    ramp at the acceleration limit; rests between them for the delay's onsets. About 11 s.
    A lag-free chair would go 0.8 rad of wheel (13 cm with 0.165 m wheels) from the start;
    the simulated chairs of the accuracy grid stay within 4.5 cm.
    """
    prior = prior or ChairDynamics()
    big = min(8.0, 0.8 * prior.max_wheel_speed)
    steps: list[tuple[float, float]] = [(0.0, 0.5)]
    for amplitude in (0.15, 0.45):
        steps += [(amplitude, 0.6), (0.0, 0.7), (-amplitude, 0.6), (0.0, 0.7)]
    for strong in (min(3.0, big), big):
        steps += [(strong, 0.1), (-strong, 0.1), (0.0, 0.9),
                  (-strong, 0.1), (strong, 0.1), (0.0, 0.9)]
    steps.append((0.0, 1.0))  # the chair comes to rest under a zero command
    return Manoeuvre(tuple(steps))


@dataclass
class LiveRun:
    """What :func:`drive_manoeuvre` did: the commands it sent and the readings it got."""

    command_t: list[float] = field(default_factory=list)
    command: list[tuple[float, float]] = field(default_factory=list)
    sample_t: list[float] = field(default_factory=list)
    angle: list[tuple[float, float]] = field(default_factory=list)
    completed: bool = False
    reason: str = ""
    zero_sent: bool = False

    def excitation(self) -> Excitation:
        """The drive as fit data."""
        return excitation(self.command_t, self.command, self.sample_t, self.angle)


def drive_manoeuvre(bus: can.BusABC, codec: ChairCodec, plan: Manoeuvre,
                    geometry: RobotGeometry, tuning: RecoveryTuning | None = None,
                    clock: Callable[[], float] = time.monotonic) -> LiveRun:
    """Drive ``plan`` on ``bus``, one command per encoder frame, under replay's guards.

    The same supervision as :func:`sirius_cli.replay.run_replay`: no encoder frame for
    ``tuning.encoder_timeout`` stops the drive, so does a ``ChairStatus`` e-stop, and so does
    odometry beyond the plan's travel or turn bounds; whatever ends it (also Ctrl-C and a
    failing bus) the last command is zero. Times are the frames' timestamps.
    """
    run = LiveRun()
    link = BusLink(bus, codec)
    try:
        _serve_manoeuvre(link, plan, geometry, tuning or RecoveryTuning(), clock, run)
    except KeyboardInterrupt:
        run.reason = "interrupted by a signal"
    except can.CanError as exc:
        run.reason = f"CAN bus failed: {exc}"
    finally:
        with signals_held():
            run.zero_sent = link.stop()
    if run.sample_t:
        run.command_t.append(run.sample_t[-1])
        run.command.append((0.0, 0.0))
    return run


def _serve_manoeuvre(link: BusLink, plan: Manoeuvre, geometry: RobotGeometry,
                     tuning: RecoveryTuning, clock: Callable[[], float], run: LiveRun) -> None:
    timeout = tuning.encoder_timeout
    deadline = clock() + timeout
    unwrap = Unwrapper()
    c = geometry.counts_per_rad
    start: tuple[float, float, float] | None = None
    while True:
        reading = link.receive(max(deadline - clock(), 0.0))
        if reading is None or clock() > deadline:
            run.reason = timeout_reason(timeout)
            return
        if reading.estop:
            run.reason = "the chair reported an e-stop"
            return
        if reading.counts is None:
            continue
        deadline = clock() + timeout
        n_r, n_l = unwrap.push(*reading.counts)
        if start is None:
            start = (reading.t, n_r / c, n_l / c)
        angle = (n_r / c - start[1], n_l / c - start[2])
        run.sample_t.append(reading.t)
        run.angle.append(angle)
        beyond = _outside(angle, plan, geometry)
        if beyond:
            run.reason = beyond
            return
        elapsed = reading.t - start[0]
        if elapsed >= plan.duration:
            run.completed, run.reason = True, "the manoeuvre ended"
            return
        speed = plan.command_at(elapsed)
        link.command(speed, speed)
        run.command_t.append(reading.t)
        run.command.append((speed, speed))


def _outside(angle: tuple[float, float], plan: Manoeuvre, geometry: RobotGeometry) -> str:
    """Why the chair is outside the manoeuvre's bounds ("" when inside), from its wheels."""
    r, d = geometry.wheel_radius, geometry.half_track
    travel = 0.5 * r * (angle[0] + angle[1])
    turn = 0.5 * r * (angle[0] - angle[1]) / d
    if abs(travel) > plan.max_travel:
        return (f"the chair moved {abs(travel) * 100:.1f} cm from the start (bound "
                f"{plan.max_travel * 100:.0f} cm)")
    if abs(turn) > plan.max_turn:
        return (f"the chair turned {math.degrees(abs(turn)):.1f}° (bound "
                f"{math.degrees(plan.max_turn):.0f}°)")
    return ""
