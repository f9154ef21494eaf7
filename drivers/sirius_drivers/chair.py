"""The simulated SIRIUS chair as a pure model: motors, wheels, encoders and the true pose.

The chair has two driven wheels of radius R on a half-track d (from
:class:`~sirius_cli.config.RobotGeometry`). Each wheel's motor follows its speed command
θ̇* through a first-order lag with time constant τ_m and an acceleration limit a_max,

    dθ̇/dt = sat_{a_max}((θ̇* − θ̇) / τ_m),

integrated in closed form (exactly, whatever the step). A wheel told to stop is braked to
exactly zero once slower than ``brake_speed``, as a chair's parking brake does; without it the
encoder counts would creep for ever. Encoders count ⌊θ c⌋ (c counts per wheel radian) into
free-running registers that the bus layer wraps to int32.

The true pose follows the unicycle model (paper eq. 1) stepped exactly over each constant-
curvature increment with :func:`sirius_cli.kinematics.arc_step`. Optional seeded slippage
scales each wheel's ground travel by (1 + ε), ε an Ornstein–Uhlenbeck process of standard
deviation ``slip`` and correlation time ``slip_tau``: the true pose then drifts from what the
encoders say, as the paper saw on the chair.

Commands are watched: when none arrived for ``watchdog`` seconds (200 ms, DESIGN §4) the
motors are told to stop; an e-stop does the same until it is released. This module has no
I/O and no bus: :mod:`sirius_drivers.simbus` puts frames around it, and a batch engine can
step many chairs directly with :meth:`Chair.step`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sirius_cli.config import Range, RobotGeometry, _num, _Section
from sirius_cli.errors import BadInputError
from sirius_cli.kinematics import arc_step, body_speeds
from sirius_cli.records import TruthPose
from sirius_drivers.codec import ChairState

Pose = tuple[float, float, float]


@dataclass(frozen=True)
class ChairParams(_Section):
    """Physical and fault settings of the simulated chair; validated on construction.

    Attributes
    ----------
    motor_tau
        τ_m, the motors' first-order time constant, s (0.2 s: chair and user are heavy).
    max_wheel_speed
        Largest wheel speed, rad/s; a faster command is scaled down with its curvature kept
        (10 rad/s ≈ 1.65 m/s with the default wheels).
    max_wheel_accel
        Largest wheel acceleration, rad/s².
    brake_speed
        rad/s: a command slower than this counts as stop, and a stopping wheel slower than
        this is braked to zero.
    watchdog
        s without a command after which the motors stop (DESIGN §4).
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
    motor_tau: float = _num(0.2, Range(0, 10, "s", lo_open=True), "τ_m, motor lag")
    max_wheel_speed: float = _num(10.0, Range(0, 200, "rad/s", lo_open=True), "wheel speed limit")
    max_wheel_accel: float = _num(15.0, Range(0, 1e4, "rad/s²", lo_open=True), "wheel accel limit")
    brake_speed: float = _num(0.01, Range(0, 1, "rad/s"), "stop threshold of the brake")
    watchdog: float = _num(0.2, Range(0, 10, "s", lo_open=True), "command timeout")
    slip: float = _num(0.0, Range(0, 0.5), "std of the relative slip ε")
    slip_tau: float = _num(2.0, Range(0, 1e3, "s", lo_open=True), "correlation time of ε")
    encoder_noise: float = _num(0.0, Range(0, 1e6, "counts"), "std of count noise")
    drop_rate: float = _num(0.0, Range(0, 1, hi_open=True), "probability of a lost frame")
    delay_rate: float = _num(0.0, Range(0, 1), "probability of a delayed frame")
    delay_max: float = _num(0.05, Range(0, 10, "s"), "largest frame delay")
    max_step: float = _num(0.01, Range(0, 1, "s", lo_open=True), "longest integration step")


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


def motor_response(
    speed: float, target: float, dt: float, tau: float, accel: float, brake: float
) -> tuple[float, float]:
    """Exact wheel speed (rad/s) and angle travelled (rad) after ``dt`` seconds.

    The motor follows dθ̇/dt = sat_accel((target − θ̇)/τ): a constant-acceleration ramp while
    |target − θ̇| > accel·τ, then the exponential approach θ̇ = target − e·exp(−t/τ). With a
    zero target a wheel no faster than ``brake`` stops dead.
    """
    if abs(target) < brake:
        target = 0.0
    if target == 0.0 and abs(speed) <= brake:
        return 0.0, 0.0
    angle = 0.0
    error = target - speed
    knee = accel * tau
    if abs(error) > knee:
        sign = math.copysign(1.0, error)
        ramp = (abs(error) - knee) / accel
        if dt <= ramp:
            return speed + sign * accel * dt, speed * dt + 0.5 * sign * accel * dt * dt
        angle = speed * ramp + 0.5 * sign * accel * ramp * ramp
        speed, error, dt = target - sign * knee, sign * knee, dt - ramp
    return _exponential(speed, target, error, dt, tau, brake, angle)


def _exponential(
    speed: float, target: float, error: float, dt: float, tau: float, brake: float, angle: float
) -> tuple[float, float]:
    """The exponential phase of :func:`motor_response`, with the brake on a zero target."""
    if target == 0.0 and brake > 0.0 and abs(speed) > brake:
        t_brake = tau * math.log(abs(speed) / brake)
        if t_brake <= dt:
            return 0.0, angle + speed * tau * (1.0 - brake / abs(speed))
    decay = math.exp(-dt / tau)
    return target - error * decay, angle + target * dt - error * tau * (1.0 - decay)


def limit_command(right: float, left: float, max_speed: float) -> tuple[float, float]:
    """Scale a wheel-speed pair (rad/s) so neither exceeds ``max_speed``, keeping its ratio."""
    largest = max(abs(right), abs(left))
    if largest <= max_speed:
        return right, left
    scale = max_speed / largest
    return right * scale, left * scale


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
        self._command = (0.0, 0.0)
        self._last_command: float | None = None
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

    def set_estop(self, engaged: bool) -> None:
        """Press (True) or release (False) the e-stop; while pressed the motors stop.

        Releasing it forgets the last command, so the chair waits for a fresh one instead of
        lurching off with a stale command.
        """
        if self.estop and not engaged:
            self._command = (0.0, 0.0)
        self.estop = engaged

    @property
    def state(self) -> ChairState:
        """IDLE before any command, DRIVING under command, WATCHDOG after a timeout, ESTOP."""
        if self.estop:
            return ChairState.ESTOP
        if self._last_command is None:
            return ChairState.IDLE
        if self.t >= self._last_command + self.params.watchdog:
            return ChairState.WATCHDOG
        return ChairState.DRIVING

    def target(self) -> tuple[float, float]:
        """The wheel speeds (rad/s) the motors are told to reach at this instant."""
        if self.state is ChairState.DRIVING:
            return self._command
        return 0.0, 0.0

    def step(self, dt: float, command: tuple[float, float] | None = None) -> ChairSnapshot:
        """Take ``command`` (if any) now, then run ``dt`` seconds; the state at the end."""
        if command is not None:
            self.command(*command)
        self.advance_to(self.t + dt)
        return self.snapshot()

    def advance_to(self, t: float) -> None:
        """Run up to time ``t`` (s), splitting steps at the watchdog deadline."""
        while self.t < t:
            end = min(t, self.t + self.params.max_step)
            deadline = self._deadline()
            if self.t < deadline < end:
                end = deadline
            self._advance(end)

    def _deadline(self) -> float:
        if self._last_command is None:
            return math.inf
        return self._last_command + self.params.watchdog

    def _advance(self, end: float) -> None:
        """One step to time ``end`` at constant targets (exact motors, arc-step pose)."""
        p = self.params
        h = end - self.t
        travel = [0.0, 0.0]
        for i, goal in enumerate(self.target()):
            self.speed[i], travel[i] = motor_response(
                self.speed[i], goal, h, p.motor_tau, p.max_wheel_accel, p.brake_speed
            )
            self.theta[i] += travel[i]
        ground_r = travel[0] * (1.0 + self._slip[0])
        ground_l = travel[1] * (1.0 + self._slip[1])
        ds, dphi = body_speeds(ground_r, ground_l, self.geometry.wheel_radius,
                               self.geometry.half_track)
        self.x, self.y, self.phi = arc_step(self.x, self.y, self.phi, ds, dphi)
        self.t = end
        if p.slip > 0.0:
            self._update_slip(h)

    def _update_slip(self, h: float) -> None:
        """Exact Ornstein–Uhlenbeck update of the two wheels' slip ε over ``h`` seconds."""
        keep = math.exp(-h / self.params.slip_tau)
        spread = self.params.slip * math.sqrt(1.0 - keep * keep)
        kicks = self._slip_rng.standard_normal(2)
        self._slip = [self._slip[0] * keep + spread * kicks[0],
                      self._slip[1] * keep + spread * kicks[1]]

    def counts(self) -> tuple[int, int]:
        """True unwrapped encoder counts (N_R, N_L) = offset + ⌊θ c⌋, without noise."""
        c = self.geometry.counts_per_rad
        return (self._offset[0] + math.floor(self.theta[0] * c),
                self._offset[1] + math.floor(self.theta[1] * c))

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
