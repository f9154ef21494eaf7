"""The motion exigency planned along the path: K_mov within the chair's wheel limits.

The law (14) keeps the command on the ellipse (5), ν² + b_φ²ω² = K_mov², so K_mov is the
speed of the motion in the metric of the exigency; on the path the wheels then turn at

    θ̇_{R,L} = K_mov c_{R,L}(r),    c_{R,L} = (ν_des ± d ω_des) / (R √(ν_des² + b_φ² ω_des²)),

rad/s per m/s of motion. A chair's wheels have a speed limit W and an acceleration limit A
(its ``[chair]`` table); asking for more than they have leaves the wheels behind the law and
the chair off the path. Along the travel coordinate s (motion distance, m) with x = K_mov²,
each wheel's acceleration is

    d θ̇/dt = c K̇_mov + K_mov² dc/ds = c x'/2 + c' x,

so bounds on |θ̇| and |dθ̇/dt| are bounds on x and on x' that are linear in x — the problem
of time-optimal path parameterisation with box limits on two accelerations, solved exactly
enough by one forward and one backward pass over a dense grid (as speed planners do): the
forward pass limits how fast the motion may grow from the leg's start, the backward pass
how fast it must fall before the leg's end; both ends are at ``k_mov_min``. The plan only
ever lowers K_mov; the ramps of :mod:`sirius_cli.recovery` still apply on top of it.

Next to the fixed point a leg leaves, the plan also holds K_mov at or below ``jump_speed``
over the chair's braking creep (:func:`braking_creep`): that stretch is the neighbourhood
in which ``check`` accepts a braking curl for the small errors the recovery leaves a fixed
point with (``docs/fixed_points.md``), so the recovery crosses it slowly by construction,
not only while the ramp-up happens to be slow.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sirius_cli.config import SiriusConfig
from sirius_cli.dynamics import coast, coast_speeds

FloatArray = NDArray[np.float64]

TINY = 1e-9
"""rad/m: a wheel rate below this is a wheel that does not turn (no acceleration bound)."""
UNBOUNDED = 1e9
"""m/s²: the rate of change of K_mov where no wheel turns (only the caps limit it)."""


@dataclass(frozen=True)
class PlanLimits:
    """What the plan keeps the motion within.

    ``k_mov``: the nominal whole motion and ``k_mov_min`` the motion at a leg's ends, m/s;
    ``wheel_speed`` (rad/s) and ``wheel_accel`` (rad/s²): the shares of the chair's limits
    the plan may use (the rest is left to the feedback); ``wheel_radius``, ``half_track``
    (m) and ``b_phi`` (m) give the wheel rates; ``end_hold`` (m): the last stretch of a leg
    that is driven at ``k_mov_min`` — how far the chair brakes after a zero command at that
    speed (:func:`motion_coast`, without the delay: the plan is of the r of the pose a delay
    ahead, where the command acts), so that it comes to rest on the point;
    ``start_hold`` (m): the first stretch of a leg, where the motion is held at or below
    ``hold_speed`` (m/s) — the braking creep at the fixed point it leaves
    (:func:`braking_creep`).
    """

    k_mov: float
    k_mov_min: float
    wheel_speed: float
    wheel_accel: float
    wheel_radius: float
    half_track: float
    b_phi: float
    end_hold: float = 0.0
    start_hold: float = 0.0
    hold_speed: float = math.inf

    @classmethod
    def of(cls, config: SiriusConfig) -> PlanLimits:
        """The limits of a configuration (its gains, recovery shares and ``[chair]``)."""
        rec, chair, geo = config.recovery, config.chair.weaker(), config.geometry
        k_min = min(rec.k_mov_min, config.gains.k_mov)
        return cls(config.gains.k_mov, k_min, rec.speed_share * chair.max_wheel_speed,
                   rec.accel_share * chair.max_wheel_accel, geo.wheel_radius, geo.half_track,
                   config.gains.b_phi, motion_coast(k_min, config, 0.0), braking_creep(config),
                   min(rec.jump_speed, config.gains.k_mov))


def motion_coast(speed: float, config: SiriusConfig, delay: float) -> float:
    """How far a chair moving at ``speed`` (m/s of motion) still moves after a zero command
    that acts ``delay`` s later, m: :func:`~sirius_cli.dynamics.coast` with the lag and
    acceleration limit of the ``[chair]`` table's weaker wheel
    (:meth:`~sirius_cli.config.ChairDynamics.weaker`), the limit as the linear deceleration
    A·R."""
    chair = config.chair.weaker()
    return float(coast(speed, chair.motor_lag, delay,
                       chair.max_wheel_accel * config.geometry.wheel_radius))


def braking_creep(config: SiriusConfig) -> float:
    """How far a chair creeping at ``jump_speed`` still moves after a zero command, m of
    motion distance: the longer of :func:`motion_coast` at v_j (capped at K_mov) — v_j (τ_m
    + d) where the acceleration limit does not bind, longer on a chair too weak to brake
    from v_j within its lag — and :func:`curl_creep`, the same braking with v_j shared
    between the wheels in the worst way.

    A stop ends in this creep: below ``jump_speed`` the user's command is already zero and
    the chair's path is shaped by its motors alone — on a chair whose two motors differ,
    a curl (``docs/fixed_points.md``). It is the length over which the plan holds the
    motion below ``jump_speed`` when a leg leaves a fixed point, and the size of the
    neighbourhood ``check`` waives there (:func:`sirius_cli.bound.slow_stretch`).
    """
    speed = min(config.recovery.jump_speed, config.gains.k_mov)
    return max(motion_coast(speed, config, config.chair.delay), curl_creep(speed, config))


CURL_DIRECTIONS = 60
"""How many shares of a motion between the two wheels :func:`curl_creep` tries (half a
turn: the other half brakes the same, mirrored)."""
CURL_STEPS = 400
"""Time steps of its integration of each braking."""


def curl_creep(speed: float, config: SiriusConfig) -> float:
    """The longest motion distance (m) a chair covers after a zero command from a motion of
    ``speed`` (m/s, √(ν² + b_φ²ω²)), over every way the two wheels may share it — straight,
    a pivot on one wheel, a turn on the spot —, each wheel braking with its own lag and
    acceleration limit after the delay (:func:`~sirius_cli.dynamics.coast_speeds`).

    Straight, a motion of v_j is a rim speed of v_j; on a pivot it is one wheel's rim
    speed of 1.5 v_j (with the default geometry), and a wheel that sheds its speed at its
    acceleration limit brakes over the square of its speed: a chair braking at 2–3 rad/s²
    curls 27 mm where it brakes straight over 20 (``docs/fixed_points.md``).
    """
    geometry, chair, b_phi = config.geometry, config.chair, config.gains.b_phi
    d, wheel = geometry.half_track, geometry.wheel_radius
    angle = np.linspace(0.0, math.pi, CURL_DIRECTIONS, endpoint=False)[:, None]
    right, left = np.cos(angle), np.sin(angle)  # rim speeds, m/s, per unit of direction
    scale = speed / np.hypot(0.5 * (right + left), b_phi * (right - left) / (2.0 * d))
    right, left = right * scale, left * scale
    (lag_r, lag_l), (acc_r, acc_l) = chair.lags, chair.accels
    fastest = float(np.max(np.abs(np.concatenate((right, left)))))
    horizon = chair.delay + fastest / (wheel * min(acc_r, acc_l)) + 12.0 * max(lag_r, lag_l)
    t = np.linspace(0.0, horizon, CURL_STEPS)[None, :]
    r = coast_speeds(right, lag_r, chair.delay, acc_r * wheel, t)
    l_ = coast_speeds(left, lag_l, chair.delay, acc_l * wheel, t)
    motion = np.hypot(0.5 * (r + l_), b_phi * (r - l_) / (2.0 * d))
    return float(np.max(np.trapezoid(motion, t[0], axis=1)))


def wheel_rates(nu: FloatArray, omega: FloatArray, limits: PlanLimits,
                ) -> tuple[FloatArray, FloatArray]:
    """(c_R, c_L): each wheel's speed per unit motion, rad/m (module docstring).

    Where u_des vanishes (a fixed point) the direction of motion is that of the nearest
    point that moves.
    """
    motion = np.hypot(nu, limits.b_phi * omega)
    moving = motion > TINY * max(float(motion.max(initial=0.0)), 1.0)
    rates = []
    for sign in (1.0, -1.0):
        c = (nu + sign * limits.half_track * omega) / (limits.wheel_radius
                                                        * np.where(moving, motion, 1.0))
        if moving.any() and not moving.all():
            index = np.arange(len(c))
            c = np.interp(index, index[moving], c[moving])
        rates.append(np.where(moving | ~moving.any(), c, 0.0))
    return rates[0], rates[1]


def plan_speeds(s: FloatArray, rates: tuple[FloatArray, FloatArray],
                limits: PlanLimits) -> FloatArray:
    """K_mov on the grid of travel distances ``s`` (m, increasing), m/s.

    ``rates``: (c_R, c_L) on that grid (:func:`wheel_rates`). Both ends, and the last
    ``limits.end_hold`` metres, are at ``limits.k_mov_min``; the first ``limits.start_hold``
    metres at most at ``limits.hold_speed``; in between the motion is the
    largest that keeps both wheels within
    ``wheel_speed`` and ``wheel_accel`` (module docstring), at most ``limits.k_mov``.
    """
    c = np.stack(rates)
    dc = np.stack([np.gradient(row, s) if len(s) > 1 else np.zeros_like(row) for row in c])
    cap = _caps(c, dc, limits)
    ends = limits.k_mov_min ** 2
    cap[s >= s[-1] - limits.end_hold] = np.minimum(cap[s >= s[-1] - limits.end_hold], ends)
    held = np.concatenate(([True], s[:-1] <= s[0] + limits.start_hold))  # and the point
    # after it, so the motion interpolated between grid points is held up to start_hold too
    cap[held] = np.minimum(cap[held], limits.hold_speed ** 2)
    x = cap.tolist()
    x[0] = min(x[0], ends)
    x[-1] = min(x[-1], ends)
    steps, a = np.diff(s).tolist(), limits.wheel_accel
    cl, dcl = c.T.tolist(), dc.T.tolist()
    for i, ds in enumerate(steps):  # forward: how fast the motion may grow
        x[i + 1] = min(x[i + 1], x[i] + 2.0 * ds * _rise(x[i], cl[i], dcl[i], a))
    for i in range(len(steps) - 1, -1, -1):  # backward: how fast it must fall
        x[i] = min(x[i], x[i + 1] + 2.0 * steps[i] * _fall(x[i + 1], cl[i + 1], dcl[i + 1], a))
    planned: FloatArray = np.sqrt(np.maximum(np.array(x), 0.0))
    return planned


def _caps(c: FloatArray, dc: FloatArray, limits: PlanLimits) -> FloatArray:
    """x = K_mov² at most: the nominal motion, the wheel speed limit, and the motion whose
    curvature rate alone (c' x) takes the whole acceleration."""
    speed = limits.wheel_speed / np.maximum(np.abs(c).max(axis=0), TINY)
    rate = limits.wheel_accel / np.maximum(np.abs(dc).max(axis=0), TINY)
    cap: FloatArray = np.minimum(np.minimum(speed * speed, rate), limits.k_mov ** 2)
    return cap


def _rise(x: float, c: list[float], dc: list[float], a: float) -> float:
    """The largest K̇_mov (m/s²) at x that keeps every wheel's |c K̇ + c' x| ≤ a (≥ 0)."""
    best = math.inf
    for cw, dw in zip(c, dc, strict=True):
        if abs(cw) > TINY:
            best = min(best, (a - math.copysign(1.0, cw) * x * dw) / abs(cw))
    return max(best, 0.0) if math.isfinite(best) else UNBOUNDED


def _fall(x: float, c: list[float], dc: list[float], a: float) -> float:
    """The largest deceleration −K̇_mov (m/s²) at x within every wheel's limit (≥ 0)."""
    best = math.inf
    for cw, dw in zip(c, dc, strict=True):
        if abs(cw) > TINY:
            best = min(best, (a + math.copysign(1.0, cw) * x * dw) / abs(cw))
    return max(best, 0.0) if math.isfinite(best) else UNBOUNDED
