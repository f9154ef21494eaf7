"""The simulated SIRIUS chair as a pure model: motors, wheels, encoders and the true pose.

The chair has two driven wheels of nominal radius R on a half-track d (from
:class:`~sirius_cli.config.RobotGeometry`). Each wheel's motor follows its speed command
θ̇* through a first-order lag with time constant τ_m and an acceleration limit a_max,
``delay`` seconds late (the chair's drive electronics),

    dθ̇/dt(t) = sat_{a_max}((θ̇*(t − delay) − θ̇(t)) / τ_m),

integrated in closed form (exactly, whatever the step). τ_m and a_max may differ between the
wheels, and so may the true wheel radii (``radius_scale_right``/``_left`` times R): the
ground travel, and so the true pose, use the true radii; the encoders count wheel angle.
The defaults of lag, delay and limits are those of :class:`~sirius_cli.config.ChairDynamics`,
the ``[chair]`` table a configuration gives the controller. A wheel told to stop is braked to
exactly zero once slower than ``brake_speed``, as a chair's parking brake does; without it the
encoder counts would creep for ever. Encoders count ⌊θ c⌋ (c counts per wheel radian) into
free-running registers that the bus layer wraps to int32.

The true pose follows the unicycle model (paper eq. 1) stepped exactly over each constant-
curvature increment with :func:`sirius_cli.kinematics.arc_step`. Optional seeded slippage
scales each wheel's ground travel by (1 + ε), ε an Ornstein–Uhlenbeck process of standard
deviation ``slip`` and correlation time ``slip_tau``: the true pose then drifts from what the
encoders say, as the paper saw on the chair.

Commands are watched: when none arrived for ``watchdog`` seconds (200 ms, docs/design.md §4)
the chair's controller tells the motors to stop — ``delay`` seconds later the motors see it,
as they see every command; an e-stop stops them at once, until it is released. This module
has no I/O and no bus: :mod:`sirius_drivers.simbus` puts frames around it.

Each formula (:func:`motor_response`, :func:`limit_command`, :func:`slip_update`,
:func:`encoder_count`) is written once, for floats — one :class:`Chair`, at the speed of
:mod:`math` — and for numpy arrays — :class:`ChairFleet`, thousands of chairs in lock step
for the batch engine, giving the same states as as many :class:`Chair` objects on their
:class:`~sirius_drivers.simbus.ChairNode` schedule, draw for draw from the same seeds.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from typing import Any, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sirius_cli import elementwise as ew
from sirius_cli.config import ChairDynamics, Range, RobotGeometry, Section, num_field
from sirius_cli.dynamics import limit_command, motor_response
from sirius_cli.elementwise import BoolArray, FloatArray, R, Real
from sirius_cli.errors import BadInputError
from sirius_cli.kinematics import arc_step, body_speeds
from sirius_cli.records import TruthPose
from sirius_drivers.codec import ChairState

Pose = tuple[float, float, float]
IntArray = NDArray[np.int64]
Index = NDArray[np.intp]
Pair = tuple[float, float]


def _dynamics(name: str) -> Any:
    """A :class:`ChairParams` field with the default, range and doc of a ChairDynamics one."""
    spec = next(f for f in fields(ChairDynamics) if f.name == name)
    return num_field(getattr(ChairDynamics(), name), spec.metadata["range"], spec.metadata["doc"])


@dataclass(frozen=True)
class ChairParams(Section):
    """Physical and fault settings of the simulated chair; validated on construction.

    Lag, delay and limits default to :class:`~sirius_cli.config.ChairDynamics` (one place).
    The left wheel's lag and acceleration limit default to the right's: ``motor_tau_left``
    and ``max_wheel_accel_left`` 0 mean "as ``motor_tau`` / ``max_wheel_accel``", so an even
    chair is set with one value and an uneven one by giving the left wheel its own.

    Attributes
    ----------
    motor_tau
        τ_m, the (right, and by default left) motor's first-order time constant, s (0.2 s:
        chair and user are heavy).
    motor_tau_left
        The left motor's τ_m, s; 0: ``motor_tau``.
    delay
        Command-to-motor delay, s: the motors' target at time t is what the chair's
        controller held at t − delay (the last command, or zero after the watchdog).
        Not to be confused with ``delay_rate``/``delay_max``, delays of encoder frames.
    max_wheel_speed
        Largest wheel speed, rad/s; a faster command is scaled down with its curvature kept
        (10 rad/s ≈ 1.65 m/s with the default wheels).
    max_wheel_accel
        Largest (right, and by default left) wheel acceleration, rad/s².
    max_wheel_accel_left
        The left wheel's acceleration limit, rad/s²; 0: ``max_wheel_accel``.
    radius_scale_right, radius_scale_left
        True wheel radius over the nominal ``RobotGeometry.wheel_radius`` (dimensionless):
        a wheel 0.4 % small is 0.996. The encoders count wheel angle; the ground travel, and
        so the true pose, use the true radius.
    brake_speed
        rad/s: a command slower than this counts as stop, and a stopping wheel slower than
        this is braked to zero.
    watchdog
        s without a command after which the motors stop (docs/design.md §4).
    slip
        Standard deviation of the relative wheel–ground speed error ε (dimensionless); 0
        makes the true pose agree with odometry. The lateral drift grows about linearly with
        it: 6e-4 (with ``slip_tau`` 2 s) gives 2–3 cm rms per 10 m driven straight at
        0.4 m/s, what the paper saw on the chair (tested in ``tests/test_chair.py``).
    slip_tau
        Correlation time of ε, s.
    encoder_noise
        Standard deviation of the zero-mean noise added to each reported count, counts.
    drop_rate
        Probability that an encoder frame is lost (used by the bus layer).
    delay_rate
        Probability that an encoder frame is delayed (used by the bus layer).
    delay_max
        Largest delay of a delayed frame, s; delays are uniform in [0, delay_max].
    max_step
        Longest internal integration step, s; the motors are exact for any step, the pose is
        exact for constant curvature within a step.
    """

    SECTION = "chair"
    motor_tau: float = num_field(ChairDynamics().motor_lag, Range(0, 10, "s", lo_open=True),
                            "τ_m, motor lag (a real motor has one)")
    motor_tau_left: float = num_field(0.0, Range(0, 10, "s"), "left motor lag (0: motor_tau)")
    delay: float = _dynamics("delay")
    max_wheel_speed: float = _dynamics("max_wheel_speed")
    max_wheel_accel: float = _dynamics("max_wheel_accel")
    max_wheel_accel_left: float = num_field(0.0, Range(0, 1e4, "rad/s²"),
                                            "left wheel accel limit (0: max_wheel_accel)")
    radius_scale_right: float = num_field(1.0, Range(0.5, 1.5), "true / nominal right wheel radius")
    radius_scale_left: float = num_field(1.0, Range(0.5, 1.5), "true / nominal left wheel radius")
    brake_speed: float = num_field(0.01, Range(0, 1, "rad/s"), "stop threshold of the brake")
    watchdog: float = num_field(0.2, Range(0, 10, "s", lo_open=True), "command timeout")
    slip: float = num_field(0.0, Range(0, 0.5), "std of the relative slip ε")
    slip_tau: float = num_field(2.0, Range(0, 1e3, "s", lo_open=True), "correlation time of ε")
    encoder_noise: float = num_field(0.0, Range(0, 1e6, "counts"), "std of count noise")
    drop_rate: float = num_field(0.0, Range(0, 1, hi_open=True), "probability of a lost frame")
    delay_rate: float = num_field(0.0, Range(0, 1), "probability of a delayed frame")
    delay_max: float = num_field(0.05, Range(0, 10, "s"), "largest frame delay")
    max_step: float = num_field(0.01, Range(0, 1, "s", lo_open=True), "longest integration step")

    @classmethod
    def from_dynamics(cls, dynamics: ChairDynamics, **changes: float) -> ChairParams:
        """The simulated chair of a ``[chair]`` table (each wheel's lag and limit), with
        ``changes``."""
        return cls(**{"motor_tau": dynamics.motor_lag, "delay": dynamics.delay,
                      "motor_tau_left": dynamics.motor_lag_left,
                      "max_wheel_accel": dynamics.max_wheel_accel,
                      "max_wheel_accel_left": dynamics.max_wheel_accel_left,
                      "max_wheel_speed": dynamics.max_wheel_speed, **changes})

    @property
    def taus(self) -> Pair:
        """The motors' time constants (right, left), s."""
        return self.motor_tau, self.motor_tau_left or self.motor_tau

    @property
    def accels(self) -> Pair:
        """The wheels' acceleration limits (right, left), rad/s²."""
        return self.max_wheel_accel, self.max_wheel_accel_left or self.max_wheel_accel

    @property
    def radius_scales(self) -> Pair:
        """True over nominal wheel radius (right, left)."""
        return self.radius_scale_right, self.radius_scale_left


@dataclass(frozen=True, slots=True)
class ChairSnapshot:
    """The chair at one instant: time s, true pose m/rad, wheels rad and rad/s, counts."""

    t: float
    x: float
    y: float
    phi: float
    speed_right: float
    speed_left: float
    theta_right: float
    theta_left: float
    counts_right: int
    counts_left: int
    state: ChairState
    estop: bool


# ----------------------------------------------------------------------- formulas (float or array)


def slip_update(slip: R, kick: R | float, dt: R | float, sigma: R | float,
                tau: R | float) -> R:
    """Exact Ornstein–Uhlenbeck update of the relative slip ε over ``dt`` seconds.

    Parameters
    ----------
    slip
        ε now (dimensionless).
    kick
        A standard normal variate (one per ε).
    dt
        Duration, s.
    sigma, tau
        Stationary standard deviation of ε (dimensionless) and its correlation time, s.

    Floats or broadcastable arrays.
    """
    keep = ew.exp(-dt / tau)
    return slip * keep + sigma * ew.sqrt(1.0 - keep * keep) * kick


@overload
def encoder_count(offset: int, theta: float, counts_per_rad: float) -> int: ...
@overload
def encoder_count(offset: IntArray, theta: FloatArray, counts_per_rad: Real) -> IntArray: ...
def encoder_count(offset: int | IntArray, theta: Real, counts_per_rad: Real) -> int | IntArray:
    """Unwrapped encoder count offset + ⌊θ c⌋ of a wheel at angle θ (rad), c in counts/rad.

    An int for a float θ (``offset`` an int); an int64 array for an array θ.
    """
    scaled = theta * counts_per_rad
    count: int | IntArray  # numpy's stubs leave an int array + an int array untyped
    if isinstance(scaled, np.ndarray):  # an integer elementwise.floor
        count = offset + np.floor(scaled).astype(np.int64)
    else:
        count = offset + math.floor(scaled)
    return count


class Chair:
    """One simulated chair: call :meth:`command` when a command arrives, :meth:`step` to run.

    Parameters
    ----------
    params
        Motor, watchdog and fault settings.
    geometry
        Wheel radius, half-track and encoder resolution.
    pose
        Initial true pose (x m, y m, φ rad).
    counts
        Initial (unwrapped) encoder counts (N_R, N_L).
    seed
        Seed of the slip and encoder-noise generators; the same seed gives the same run.
    """

    def __init__(
        self,
        params: ChairParams | None = None,
        geometry: RobotGeometry | None = None,
        pose: Pose = (0.0, 0.0, 0.0),
        counts: tuple[int, int] = (0, 0),
        seed: int | None = None,
    ) -> None:
        self.params = params or ChairParams()
        self.geometry = geometry or RobotGeometry()
        if not all(math.isfinite(v) for v in pose):
            raise BadInputError(f"initial pose {pose} must be finite")
        self.t = 0.0
        self.x, self.y, self.phi = (float(v) for v in pose)
        self.theta = [0.0, 0.0]
        self.speed = [0.0, 0.0]
        self._offset = (int(counts[0]), int(counts[1]))
        self._counts_per_rad = self.geometry.counts_per_rad
        self._command = (0.0, 0.0)
        self._last_command: float | None = None
        self._watch = -math.inf  # last command + watchdog, s (−∞: no command yet)
        self._wheels = (self.params.taus, self.params.accels, self.params.radius_scales)
        self._goal: Pair = (0.0, 0.0)  # the motors' target now
        self._changes: deque[tuple[float, Pair]] = deque()  # later (time s, target), ascending
        self.estop = False
        self._slip = [0.0, 0.0]
        slip_seq, noise_seq = np.random.SeedSequence(seed).spawn(2)
        self._slip_rng = np.random.default_rng(slip_seq)
        self._noise_rng = np.random.default_rng(noise_seq)

    def command(self, right: float, left: float) -> None:
        """Take a wheel-speed command (rad/s) now; it holds until the next or the watchdog."""
        if not (math.isfinite(right) and math.isfinite(left)):
            raise BadInputError(f"wheel-speed command ({right}, {left}) must be finite")
        self._command = limit_command(right, left, self.params.max_wheel_speed)
        self._last_command = self.t
        self._watch = self.t + self.params.watchdog
        self._plan()

    def set_estop(self, engaged: bool) -> None:
        """Press (True) or release (False) the e-stop; while pressed the motors stop.

        Pressing it stops the motors at once (no command delay: it cuts the drive). Releasing
        it forgets the last command, so the chair waits for a fresh one instead of lurching
        off with a stale command.
        """
        if engaged == self.estop:
            return
        if not engaged:
            self._command = (0.0, 0.0)
        self.estop = engaged
        if engaged:
            self._changes.clear()
            self._goal = (0.0, 0.0)
        self._plan()

    def _plan(self) -> None:
        """Schedule the motors' targets after a command or an e-stop change now.

        The controller holds the command until the watchdog deadline, then zero (zero
        throughout in e-stop); the motors see each ``delay`` s later. Changes scheduled
        from now + delay on are superseded.
        """
        start = self.t + self.params.delay
        while self._changes and self._changes[-1][0] >= start:
            self._changes.pop()
        if self.estop:
            self._changes.append((start, (0.0, 0.0)))
        else:
            self._changes.append((start, self._command))
            self._changes.append((self._watch + self.params.delay, (0.0, 0.0)))
        self._apply_due()

    def _apply_due(self) -> None:
        """Make the scheduled targets whose time has come the motors' target."""
        while self._changes and self._changes[0][0] <= self.t:
            self._goal = self._changes.popleft()[1]

    @property
    def state(self) -> ChairState:
        """IDLE before any command, DRIVING under command, WATCHDOG after a timeout, ESTOP."""
        if self.estop:
            return ChairState.ESTOP
        if self._last_command is None:
            return ChairState.IDLE
        if self.t >= self._watch:
            return ChairState.WATCHDOG
        return ChairState.DRIVING

    def target(self) -> Pair:
        """The wheel speeds (rad/s) the motors are told to reach at this instant.

        With a ``delay`` it is the controller's target of ``delay`` seconds ago.
        """
        return self._goal

    def step(self, dt: float, command: tuple[float, float] | None = None) -> ChairSnapshot:
        """Take ``command`` (if any) now, then run ``dt`` seconds; the state at the end."""
        if command is not None:
            self.command(*command)
        self.advance_to(self.t + dt)
        return self.snapshot()

    def advance_to(self, t: float) -> None:
        """Run up to time ``t`` (s), splitting steps where the motors' target changes (the
        watchdog deadline and each command, ``delay`` s late)."""
        max_step = self.params.max_step
        while self.t < t:
            end = min(t, self.t + max_step)
            if self._changes and self.t < self._changes[0][0] < end:
                end = self._changes[0][0]
            self._advance(end)
            self._apply_due()

    def _advance(self, end: float) -> None:
        """One step to time ``end`` at constant targets (exact motors, arc-step pose)."""
        p = self.params
        h = end - self.t
        goal_r, goal_l = self._goal
        (tau_r, tau_l), (accel_r, accel_l), (scale_r, scale_l) = self._wheels
        speed_r, travel_r = motor_response(self.speed[0], goal_r, h, tau_r, accel_r,
                                           p.brake_speed)
        speed_l, travel_l = motor_response(self.speed[1], goal_l, h, tau_l, accel_l,
                                           p.brake_speed)
        self.speed[0], self.speed[1] = speed_r, speed_l
        self.theta[0] += travel_r
        self.theta[1] += travel_l
        ground_r = travel_r * scale_r * (1.0 + self._slip[0])
        ground_l = travel_l * scale_l * (1.0 + self._slip[1])
        ds, dphi = body_speeds(ground_r, ground_l, self.geometry.wheel_radius,
                               self.geometry.half_track)
        self.x, self.y, self.phi = arc_step(self.x, self.y, self.phi, ds, dphi)
        self.t = end
        if p.slip > 0.0:
            kicks = self._slip_rng.standard_normal(2).tolist()
            self._slip = [slip_update(self._slip[i], kicks[i], h, p.slip, p.slip_tau)
                          for i in (0, 1)]

    def counts(self) -> tuple[int, int]:
        """True unwrapped encoder counts (N_R, N_L) = offset + ⌊θ c⌋, without noise."""
        c = self._counts_per_rad
        return (encoder_count(self._offset[0], self.theta[0], c),
                encoder_count(self._offset[1], self.theta[1], c))

    def read_encoders(self) -> tuple[int, int]:
        """The counts an encoder frame reports: :meth:`counts` plus seeded noise, unwrapped."""
        n_r, n_l = self.counts()
        sigma = self.params.encoder_noise
        if sigma > 0.0:
            noise = np.rint(self._noise_rng.normal(0.0, sigma, 2))
            n_r, n_l = n_r + int(noise[0]), n_l + int(noise[1])
        return n_r, n_l

    def truth(self) -> TruthPose:
        """The true pose now; φ is continuous (not wrapped), rad."""
        return TruthPose(t=self.t, x=self.x, y=self.y, phi=self.phi)

    def snapshot(self) -> ChairSnapshot:
        """Everything about the chair now, as a frozen record."""
        n_r, n_l = self.counts()
        return ChairSnapshot(
            t=self.t, x=self.x, y=self.y, phi=self.phi,
            speed_right=self.speed[0], speed_left=self.speed[1],
            theta_right=self.theta[0], theta_left=self.theta[1],
            counts_right=n_r, counts_left=n_l, state=self.state, estop=self.estop,
        )


# ----------------------------------------------------------------------- many chairs


class _Draws:
    """Variates drawn ahead from one generator per chair, handed out in each one's own order.

    A numpy ``Generator`` gives the same numbers whether asked for k and then m variates or
    for k + m at once, so drawing a block ahead per chair and handing it out in order is the
    same stream as the scalar chair's draw-as-you-go.

    Parameters
    ----------
    rngs
        One generator per row (the chairs that draw).
    draw
        ``draw(rng, out)``: fill ``out`` with the next variates of ``rng``.
    block
        Variates held per row.
    """

    def __init__(
        self,
        rngs: Sequence[np.random.Generator],
        draw: Callable[[np.random.Generator, FloatArray], object],
        block: int,
    ) -> None:
        self._rngs = list(rngs)
        self._draw = draw
        self._buffer = np.empty((len(self._rngs), block))
        self._flat = self._buffer.reshape(-1)
        self._base = np.arange(len(self._rngs), dtype=np.intp) * block
        self._next = np.full(len(self._rngs), block, dtype=np.intp)  # first unused, per row
        self._even: int | None = None  # every row's first unused, while they are all alike
        self._refill(np.arange(len(self._rngs)))

    def take(self, rows: Index | slice, k: int) -> FloatArray:
        """The next ``k`` variates of each of ``rows`` (distinct; a slice: all), (k, rows):
        variate-major, as the fleet's wheel rows. Read it before the next take."""
        if isinstance(rows, slice):
            return self._take_all(k)
        self._even = None
        start = self._next[rows]
        short = start > self._buffer.shape[1] - k
        if short.any():
            self._refill(rows[short])
            start = self._next[rows]
        taken: FloatArray = self._flat.take(np.arange(k)[:, None] + (self._base[rows] + start))
        self._next[rows] = start + k
        return taken

    def _take_all(self, k: int) -> FloatArray:
        """:meth:`take` of every row: while all rows are at the same variate, a view of
        their next ``k`` columns (no gather)."""
        first = self._even
        if first is None:
            first = int(self._next[0])
            if not (self._next == first).all():  # rows apart: gather each row's own
                start = self._next
                short = start > self._buffer.shape[1] - k
                if short.any():
                    self._refill(np.flatnonzero(short))
                taken: FloatArray = self._flat.take(np.arange(k)[:, None]
                                                    + (self._base + self._next))
                self._next += k
                return taken
        if first > self._buffer.shape[1] - k:
            self._refill(np.arange(len(self._rngs)))
            first = 0
        self._next.fill(first + k)
        self._even = first + k
        view: FloatArray = self._buffer[:, first:first + k].T
        return view

    def _refill(self, rows: Index) -> None:
        """Move each row's unused variates to its front and draw the rest of its block."""
        block = self._buffer.shape[1]
        for row in rows.tolist():
            line, used = self._buffer[row], int(self._next[row])
            line[:block - used] = line[used:]
            self._draw(self._rngs[row], line[block - used:])
        self._next[rows] = 0
        self._even = None


def _normals(rng: np.random.Generator, out: FloatArray) -> object:
    return rng.standard_normal(out=out)


def _uniforms(rng: np.random.Generator, out: FloatArray) -> object:
    return rng.random(out=out)


@dataclass(frozen=True)
class _Stream:
    """One random stream of the fleet: which chairs draw, their rows, their variates."""

    chairs: Index
    rows: Index
    draws: _Draws

    @classmethod
    def build(
        cls,
        users: BoolArray,
        rngs: Callable[[int], np.random.Generator],
        draw: Callable[[np.random.Generator, FloatArray], object],
        block: int,
    ) -> _Stream:
        """The stream of the chairs ``users``, chair i drawing from ``rngs(i)``."""
        chairs = np.flatnonzero(users)
        rows = np.full(users.size, -1, dtype=np.intp)
        rows[chairs] = np.arange(chairs.size)
        return cls(chairs, rows, _Draws([rngs(int(i)) for i in chairs], draw, block))

    def take(self, chairs: Index | slice, k: int) -> FloatArray:
        """The next ``k`` variates of each of ``chairs`` (distinct users), (k, len(chairs)).

        A slice stands for all chairs, when all are users.
        """
        return self.draws.take(slice(None) if isinstance(chairs, slice) else self.rows[chairs], k)


def _row(values: Sequence[float]) -> FloatArray:
    """Per-chair values as a row (N,), to broadcast against (2, N) wheel rows."""
    return np.array(values, dtype=float)


def _wheels(values: Sequence[Pair]) -> FloatArray:
    """Per-chair (right, left) pairs as wheel rows (2, N), each row contiguous."""
    return np.ascontiguousarray(np.array(values, dtype=float).reshape(-1, 2).T)


def _motor_step(speed: FloatArray, target: FloatArray, stopping: BoolArray | None,
                dt: FloatArray, tau: FloatArray, accel: FloatArray, knee: FloatArray,
                brake: FloatArray, work: FloatArray) -> tuple[FloatArray, FloatArray]:
    """:func:`~sirius_cli.dynamics.motor_response` of the fleet's wheel rows, bit for bit
    (tested), with the per-chair constants kept and no array allocated.

    ``target`` already has the commands slower than the brake speed as zero, ``stopping``
    is where it is zero (None: nowhere, so no wheel brakes), ``knee`` is accel·τ. Wheel rows
    (2, n); ``dt`` and ``brake`` rows (n,); ``work`` (7, 2, n) scratch, which the returned
    (speed, angle travelled) live in (read them before the next call).
    """
    error, gain, angle, moved, decay, travel, rest = work
    np.subtract(target, speed, out=error)
    np.abs(error, out=gain)
    gain -= knee
    np.maximum(gain, 0.0, out=gain)
    np.minimum(gain, np.multiply(accel, dt, out=rest), out=gain)  # rad/s gained on the ramp
    ramp = np.divide(gain, accel, out=rest)  # s at full acceleration
    jump = np.copysign(gain, error, out=gain)
    np.multiply(0.5, jump, out=angle)
    angle += speed
    angle *= ramp
    np.add(speed, jump, out=moved)  # the exponential phase, from target − (error − jump)
    error -= jump
    np.subtract(dt, ramp, out=rest)  # the rest of dt
    np.negative(rest, out=decay)
    decay /= tau
    np.exp(decay, out=decay)
    after = np.multiply(error, decay, out=gain)
    np.subtract(target, after, out=after)
    np.multiply(target, rest, out=travel)
    travel += angle
    lagged = np.multiply(error, tau, out=error)
    lagged *= np.subtract(1.0, decay, out=rest)
    travel -= lagged
    if stopping is None:
        return after, travel
    braked = np.abs(moved) * decay <= brake
    braked &= stopping
    if not braked.any():
        return after, travel
    held = np.minimum(np.maximum(moved, -brake), brake)
    stopped = angle + tau * (moved - held)
    return np.where(braked, 0.0, after), np.where(braked, stopped, travel)


class ChairFleet:
    """N simulated chairs in lock step: N :class:`Chair` objects, stepped with numpy.

    Chair i gives the states of a :class:`Chair` built from its params, geometry, pose,
    counts and seed, run by a :class:`~sirius_drivers.simbus.ChairNode` of the same seed —
    the same substeps and the same slip, encoder-noise and lost-frame draws (to rounding of
    exp/sin: 1e-12) — when the fleet is driven in the node's order: at each encoder tick
    :meth:`advance_to` it, :meth:`frame_lost`, :meth:`read_encoders` of the frames not lost,
    then :meth:`command`. The watchdog and the command delay are modelled (each chair keeps
    its queue of pending target changes, and its substeps split at them as
    :meth:`Chair.advance_to` does), as are per-wheel lags, acceleration limits and radii;
    the e-stop is not, nor are delayed frames, so a chair with ``delay_rate > 0`` is refused
    (run it on the scalar path).

    The wheels are rows (2, N) — right, left — with the chairs the contiguous axis, so that
    a step of every chair reads and writes whole rows (views, not gathered copies).

    Parameters
    ----------
    params, geometry
        One per chair.
    poses
        Initial true poses, (N, 3): x m, y m, φ rad.
    seeds
        One per chair: seeds its slip, encoder-noise and frame-fault streams as
        :class:`Chair` and :class:`~sirius_drivers.simbus.ChairNode` do.
    counts
        Initial unwrapped encoder counts (N_R, N_L), for all chairs or per chair (N, 2).
    block
        Variates drawn ahead per chair and random stream (memory: 8·block bytes per chair
        and stream used; a chair without slip, noise or drops has no such stream).

    Attributes
    ----------
    t
        (N,) each chair's time, s.
    x, y, phi
        (N,) true pose, m, m, rad (φ continuous).
    speed, theta
        (2, N) wheel speeds, rad/s, and angles, rad (rows: right, left).
    slip
        (2, N) the wheels' relative slip ε.

    The arrays are the fleet's state: read them, do not write them.
    """

    def __init__(
        self,
        params: Sequence[ChairParams],
        geometry: Sequence[RobotGeometry],
        poses: ArrayLike,
        seeds: Sequence[int | None],
        counts: ArrayLike = (0, 0),
        block: int = 512,
    ) -> None:
        n = len(params)
        start = np.array(poses, dtype=float)
        _check_fleet(params, geometry, start, seeds, block)
        self.size = n
        self.t = np.zeros(n)
        self.x, self.y, self.phi = (start[:, i].copy() for i in range(3))
        self.speed = np.zeros((2, n))
        self.theta = np.zeros((2, n))
        self.slip = np.zeros((2, n))
        given = np.broadcast_to(np.asarray(counts, dtype=np.int64), (n, 2))
        self._offset = np.ascontiguousarray(given.T)
        self._deadline = np.full(n, -math.inf)  # last command + watchdog; −∞: none yet
        self._goal = np.zeros((2, n))  # the motors' targets now
        self._target = np.zeros((2, n))  # the same, zero where slower than the brake speed
        self._stopping: BoolArray | None = np.ones((2, n), dtype=bool)  # where that is zero
        self._when = np.full((4, n), math.inf)  # pending target changes, s, ascending; ∞: none
        self._what = np.zeros((4, 2, n))  # their targets, rad/s
        self._used = 1  # rows of _when that may be finite (at least one: _when[0] is read)
        self._work = np.empty((7, 2, n))  # scratch of the motors' step
        self._every = np.arange(n)
        self._set_params(params, geometry)
        self._set_streams(seeds, block)

    def _set_params(self, params: Sequence[ChairParams], geometry: Sequence[RobotGeometry]) -> None:
        self._tau = _wheels([p.taus for p in params])
        self._accel = _wheels([p.accels for p in params])
        self._knee = self._accel * self._tau  # rad/s: the error beyond which a wheel ramps
        self._scale = _wheels([p.radius_scales for p in params])
        self._delay = _row([p.delay for p in params])
        self._brake = _row([p.brake_speed for p in params])
        self._max_speed = _row([p.max_wheel_speed for p in params])
        self._watchdog = _row([p.watchdog for p in params])
        self._max_step = _row([p.max_step for p in params])
        self._sigma = _row([p.slip for p in params])
        self._slip_tau = _row([p.slip_tau for p in params])
        self._noise = _row([p.encoder_noise for p in params])
        self._drop = _row([p.drop_rate for p in params])
        self._radius = _row([g.wheel_radius for g in geometry])
        self._half_track = _row([g.half_track for g in geometry])
        self._counts_per_rad = _row([g.counts_per_rad for g in geometry])

    def _set_streams(self, seeds: Sequence[int | None], block: int) -> None:
        """Slip, noise and fault generators as :class:`Chair` and the node seed them."""
        sequences: dict[int, list[np.random.SeedSequence]] = {}  # only for chairs that draw

        def rng(kind: int) -> Callable[[int], np.random.Generator]:
            def made(i: int) -> np.random.Generator:
                if i not in sequences:
                    sequences[i] = np.random.SeedSequence(seeds[i]).spawn(3)
                return np.random.default_rng(sequences[i][kind])
            return made

        self._slip_stream = _Stream.build(self._sigma > 0.0, rng(0), _normals, block)
        self._noise_stream = _Stream.build(self._noise > 0.0, rng(1), _normals, block)
        self._fault_stream = _Stream.build(self._drop > 0.0, rng(2), _uniforms, block)

    def __len__(self) -> int:
        return self.size

    def _mask(self, mask: ArrayLike | None) -> BoolArray:
        if mask is None:
            return np.ones(self.size, dtype=bool)
        chosen = np.asarray(mask, dtype=bool)
        if chosen.shape != (self.size,):
            raise ValueError(f"ChairFleet: mask of shape {chosen.shape}, wanted ({self.size},)")
        return chosen

    def command(self, right: ArrayLike, left: ArrayLike, mask: ArrayLike | None = None) -> None:
        """:meth:`Chair.command` for the chairs in ``mask`` (N,; default all), at each one's
        time.

        ``right``, ``left``: (N,) wheel-speed commands, rad/s (only masked ones are read);
        a non-finite one raises BadInputError and changes nothing.
        """
        chosen = slice(None) if mask is None else self._whole(np.flatnonzero(self._mask(mask)))
        shape = (self.size,)
        wheel_r = np.broadcast_to(np.asarray(right, dtype=float), shape)[chosen]
        wheel_l = np.broadcast_to(np.asarray(left, dtype=float), shape)[chosen]
        bad = ~(np.isfinite(wheel_r) & np.isfinite(wheel_l))
        if bad.any():
            i = int(np.argmax(bad))
            chair = self._every[chosen][i]
            raise BadInputError(f"wheel-speed command ({wheel_r[i]}, {wheel_l[i]}) of chair "
                                f"{chair} must be finite")
        limited = limit_command(wheel_r, wheel_l, self._max_speed[chosen])
        self._deadline[chosen] = self.t[chosen] + self._watchdog[chosen]
        delay = self._delay[chosen]
        self._plan(chosen, self.t[chosen] + delay, np.stack(limited),
                   self._deadline[chosen] + delay)

    def _plan(self, rows: Index | slice, start: FloatArray, goal: FloatArray,
              stop: FloatArray) -> None:
        """:meth:`Chair._plan` of a command to ``rows``: target ``goal`` (2, rows) from
        ``start``, zero from ``stop`` (s); pending changes from ``start`` on are dropped."""
        keep = np.count_nonzero(self._when[:self._used, rows] < start, axis=0)  # ascending
        if not keep.size:
            return
        least, most = int(keep.min()), int(keep.max())
        while most + 2 > self._when.shape[0]:
            self._grow()
        if isinstance(rows, slice) and most == least:  # whole rows, not cells
            self._when[most], self._when[most + 1] = start, stop
            self._when[most + 2:self._used] = math.inf
            self._what[most], self._what[most + 1] = goal, 0.0
        else:
            self._plan_cells(self._every[rows], keep, start, goal, stop)
        self._used = max(self._used, most + 2)
        self._apply_due()

    def _plan_cells(self, chairs: Index, keep: Index, start: FloatArray, goal: FloatArray,
                    stop: FloatArray) -> None:
        """:meth:`_plan` of chairs that keep different numbers of changes, cell by cell."""
        n = self.size
        when, what = self._when.reshape(-1), self._what.reshape(-1)
        for k in range(int(keep.min()) + 2, self._used):  # after the new changes
            when[k * n + chairs[keep + 2 <= k]] = math.inf
        when[keep * n + chairs], when[(keep + 1) * n + chairs] = start, stop
        first, second = keep * (2 * n) + chairs, (keep + 1) * (2 * n) + chairs
        what[first], what[first + n] = goal
        what[second], what[second + n] = 0.0, 0.0

    def _grow(self) -> None:
        """Double the room for pending target changes."""
        room = self._when.shape[0]
        self._when = np.concatenate([self._when, np.full((room, self.size), math.inf)])
        self._what = np.concatenate([self._what, np.zeros((room, 2, self.size))])

    def _apply_due(self) -> None:
        """:meth:`Chair._apply_due` of every chair: due changes become the targets.

        Between calls no chair has a due change (each call makes them targets), so only
        the chairs that moved or were commanded since can have one. Rows of the queue from
        ``_used`` on are ∞ for every chair and are not shifted.
        """
        due = self._when[0] <= self.t
        if not due.any():
            return
        while True:
            used = self._used
            if due.all():  # every chair's next change: shift whole rows
                self._goal[:] = self._what[0]
                self._when[:used - 1] = self._when[1:used]
                self._what[:used - 1] = self._what[1:used]
                self._when[used - 1] = math.inf
                self._used = used - 1
            else:
                np.copyto(self._goal, self._what[0], where=due)
                for k in range(used - 1):
                    np.copyto(self._when[k], self._when[k + 1], where=due)
                    np.copyto(self._what[k], self._what[k + 1], where=due)
                np.copyto(self._when[used - 1], math.inf, where=due)
            due &= self._when[0] <= self.t
            if not due.any():
                break
        slow = np.abs(self._goal) < self._brake  # as motor_response zeroes such targets
        self._target = np.where(slow, 0.0, self._goal)
        stopping = self._target == 0.0
        self._stopping = stopping if stopping.any() else None

    def advance_to(self, t: float, active: ArrayLike | None = None) -> None:
        """Run each chair of ``active`` (default: all) up to time ``t`` (s).

        Each takes exactly the substeps :meth:`Chair.advance_to` would: up to its own
        ``max_step`` long, split where its motors' target changes (its watchdog deadline
        and commands, ``delay`` s late); the loop runs while any is short.
        """
        running = self._mask(active)
        while True:
            going = np.flatnonzero(running & (self.t < t))
            if going.size == 0:
                return
            self._advance(self._whole(going), t)

    def _advance(self, sel: slice | Index, t: float) -> None:
        """One substep of the chairs ``sel`` towards ``t`` (s): :meth:`Chair._advance`."""
        now = self.t[sel]
        change = self._when[0, sel]
        end = np.minimum(t, now + self._max_step[sel])
        end = np.where((now < change) & (change < end), change, end)
        h = end - now
        stopping = None if self._stopping is None else self._stopping[:, sel]
        work = self._work if isinstance(sel, slice) else np.empty((7, 2, sel.size))
        speed, travel = _motor_step(self.speed[:, sel], self._target[:, sel], stopping, h,
                                    self._tau[:, sel], self._accel[:, sel],
                                    self._knee[:, sel], self._brake[sel], work)
        self.speed[:, sel] = speed
        self.theta[:, sel] += travel
        ground = np.multiply(travel, self._scale[:, sel], out=travel)
        if self._slip_stream.chairs.size:  # (1 + 0) changes no ground travel
            ground *= 1.0 + self.slip[:, sel]
        ds, dphi = body_speeds(ground[0], ground[1], self._radius[sel], self._half_track[sel])
        self.x[sel], self.y[sel], self.phi[sel] = arc_step(self.x[sel], self.y[sel],
                                                           self.phi[sel], ds, dphi)
        self.t[sel] = end
        self._apply_due()
        self._update_slip(sel, h)

    def _update_slip(self, sel: slice | Index, h: FloatArray) -> None:
        """:func:`slip_update` of the chairs ``sel`` that slip, after a step of ``h`` (s)."""
        if isinstance(sel, slice):  # h of every chair
            slipping = self._slip_stream.chairs
            h = h[self._whole(slipping)]
        else:  # h of the chairs sel
            keep = self._sigma[sel] > 0.0
            slipping, h = sel[keep], h[keep]
        if slipping.size == 0:
            return
        chairs = self._whole(slipping)
        kicks = self._slip_stream.take(chairs, 2)
        self.slip[:, chairs] = slip_update(self.slip[:, chairs], kicks, h,
                                           self._sigma[chairs], self._slip_tau[chairs])

    def _whole(self, chairs: Index) -> Index | slice:
        """``chairs`` (distinct), as a slice when they are all the fleet: views, not copies."""
        return slice(None) if chairs.size == self.size else chairs

    def counts(self) -> IntArray:
        """True unwrapped encoder counts (2, N) = offset + ⌊θ c⌋, without noise."""
        counts: IntArray = encoder_count(self._offset, self.theta, self._counts_per_rad)
        return counts

    def read_encoders(self, mask: ArrayLike | None = None) -> IntArray:
        """(2, N) counts (rows: right, left): :meth:`Chair.read_encoders` for the chairs in
        ``mask`` (default all).

        Noise is drawn only for those with ``encoder_noise > 0``; other columns are the
        noiseless :meth:`counts`.
        """
        counts = self.counts()
        chosen = self._mask(mask)
        if not self._noise_stream.chairs.size:
            return counts
        noisy = np.flatnonzero(chosen & (self._noise > 0.0))
        if noisy.size:
            chairs = self._whole(noisy)
            normal = 0.0 + self._noise[chairs] * self._noise_stream.take(chairs, 2)
            counts[:, chairs] += np.rint(normal).astype(np.int64)  # Generator.normal(0, σ)
        return counts

    def frame_lost(self, mask: ArrayLike | None = None) -> BoolArray:
        """(N,) whether the encoder frame of each chair in ``mask`` (default all) is lost now.

        The decision of :class:`~sirius_drivers.simbus.ChairNode` for one encoder tick: one
        uniform variate of the chair's fault stream, only where ``drop_rate > 0``.
        """
        lost = np.zeros(self.size, dtype=bool)
        chosen = self._mask(mask)
        if not self._fault_stream.chairs.size:
            return lost
        faulty = np.flatnonzero(chosen & (self._drop > 0.0))
        if faulty.size:
            chairs = self._whole(faulty)
            lost[chairs] = self._fault_stream.take(chairs, 1)[0] < self._drop[chairs]
        return lost

    def states(self) -> NDArray[np.int8]:
        """(N,) :class:`~sirius_drivers.codec.ChairState` values: IDLE, DRIVING, WATCHDOG."""
        states = np.where(self.t < self._deadline, ChairState.DRIVING, ChairState.WATCHDOG)
        states[np.isneginf(self._deadline)] = ChairState.IDLE
        return states.astype(np.int8)

    def poses(self) -> FloatArray:
        """(N, 3) true poses: x m, y m, φ rad (continuous)."""
        return np.stack([self.x, self.y, self.phi], axis=1)

    def truth(self, i: int) -> TruthPose:
        """Chair ``i``'s true pose now, as :meth:`Chair.truth`."""
        return TruthPose(t=float(self.t[i]), x=float(self.x[i]), y=float(self.y[i]),
                         phi=float(self.phi[i]))

    def snapshot(self, i: int) -> ChairSnapshot:
        """Everything about chair ``i`` now, as :meth:`Chair.snapshot` (never in e-stop)."""
        n_r, n_l = (int(n) for n in self.counts()[:, i])
        return ChairSnapshot(
            t=float(self.t[i]), x=float(self.x[i]), y=float(self.y[i]),
            phi=float(self.phi[i]), speed_right=float(self.speed[0, i]),
            speed_left=float(self.speed[1, i]), theta_right=float(self.theta[0, i]),
            theta_left=float(self.theta[1, i]), counts_right=n_r, counts_left=n_l,
            state=ChairState(int(self.states()[i])), estop=False,
        )


def _check_fleet(
    params: Sequence[ChairParams],
    geometry: Sequence[RobotGeometry],
    poses: FloatArray,
    seeds: Sequence[int | None],
    block: int,
) -> None:
    """ValueError on mismatched sizes or a chair the fleet cannot run; BadInputError on poses."""
    n = len(params)
    if len(geometry) != n or len(seeds) != n or poses.shape != (n, 3):
        raise ValueError(f"ChairFleet: {n} params, {len(geometry)} geometries, {len(seeds)} "
                         f"seeds and poses of shape {poses.shape}: wanted N, N, N and (N, 3)")
    if block < 2:
        raise ValueError(f"ChairFleet: block = {block} must be at least 2")
    for i, p in enumerate(params):
        if p.delay_rate > 0.0:
            raise ValueError(f"ChairFleet: chair {i} has delay_rate = {p.delay_rate} > 0 "
                             "(delayed frames): run it on the scalar path")
    if not np.isfinite(poses).all():
        i = int(np.argmin(np.isfinite(poses).all(axis=1)))
        raise BadInputError(f"initial pose {tuple(poses[i])} of chair {i} must be finite")
