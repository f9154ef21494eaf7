"""The chair's wheel drive as the controller models it: delay, lag, limits (issue 15).

A powered wheelchair does not obey a wheel-speed command at once. Its drive is modelled per
wheel (docs/design.md §12) as a command delay d, then a first-order lag τ with an
acceleration limit A:

    dθ̇/dt(t) = sat_A((u(t − d) − θ̇(t)) / τ).

:func:`motor_response` integrates it exactly; the simulated chair
(:mod:`sirius_drivers.chair`) moves its wheels with it, and the recovery's inner loop
(:func:`lead_command`) inverts it, so the wheels realise the speeds the control law (14)
asks for. Floats or numpy arrays (one value per trial) alike.
"""

from __future__ import annotations

from typing import TypeAlias, overload

import numpy as np

from sirius_cli import elementwise as ew
from sirius_cli.elementwise import FloatArray, FloatOrArray, R

Broadcast: TypeAlias = FloatArray | float
"""An argument of a broadcasting formula, one of which at least is an array."""


@overload  # all floats take this one, though they would fit the next (hence the ignore)
def motor_response(speed: float, target: float, dt: float, tau: float,  # type: ignore[overload-overlap]
                   accel: float, brake: float) -> tuple[float, float]: ...
@overload
def motor_response(speed: Broadcast, target: Broadcast, dt: Broadcast, tau: Broadcast,
                   accel: Broadcast, brake: Broadcast) -> tuple[FloatArray, FloatArray]: ...
@overload
def motor_response(speed: FloatOrArray, target: FloatOrArray, dt: FloatOrArray,
                   tau: FloatOrArray, accel: FloatOrArray,
                   brake: FloatOrArray) -> tuple[FloatOrArray, FloatOrArray]: ...
def motor_response(speed: FloatOrArray, target: FloatOrArray, dt: FloatOrArray,
                   tau: FloatOrArray, accel: FloatOrArray,
                   brake: FloatOrArray) -> tuple[FloatOrArray, FloatOrArray]:
    """Exact wheel speed (rad/s) and angle travelled (rad) after ``dt`` seconds.

    The motor follows dθ̇/dt = sat_accel((target − θ̇)/τ): a constant-acceleration ramp while
    |target − θ̇| > accel·τ, then the exponential approach θ̇ = target − e·exp(−t/τ). A
    target slower than ``brake`` is zero; with a zero target a wheel no faster than
    ``brake`` stops dead (when accel·τ ≥ brake, as for any real motor; else after its
    ramp), and a faster one is braked to zero once it has slowed to ``brake``.

    Parameters
    ----------
    speed, target
        Wheel speed now and commanded wheel speed, rad/s.
    dt
        Duration, s (≥ 0).
    tau
        Motor time constant τ, s (> 0).
    accel
        Acceleration limit, rad/s² (> 0; ``math.inf``: none — for arrays only with dt > 0,
        as inf·0 is NaN there).
    brake
        Brake and dead-band speed, rad/s (≥ 0).

    Returns
    -------
    tuple
        (speed after ``dt``, rad/s; angle travelled, rad).

    Floats, or numpy arrays of any broadcastable shapes (e.g. wheels (N, 2) with one τ per
    chair (N, 1)): both branches of each choice are computed (no division can fail), and
    :func:`~sirius_cli.elementwise.select` keeps the right one.
    """
    target = ew.select(ew.absolute(target) < brake, 0.0, target)
    error = target - speed
    gain = ew.clip(ew.absolute(error) - accel * tau, 0.0, accel * dt)  # rad/s gained on the ramp
    ramp = gain / accel  # s at full acceleration (0: none)
    jump = ew.copysign(gain, error)
    angle = (speed + 0.5 * jump) * ramp
    # then the exponential phase, from speed + jump = target − (error − jump)
    speed, error, dt = speed + jump, error - jump, dt - ramp
    decay = ew.exp(-dt / tau)
    braked = (target == 0.0) & (ew.absolute(speed) * decay <= brake)  # stops within dt
    return (
        ew.select(braked, 0.0, target - error * decay),
        ew.select(braked, angle + tau * (speed - ew.clip(speed, -brake, brake)),
                  angle + target * dt - error * tau * (1.0 - decay)),
    )


def limit_command(right: R, left: R, max_speed: R | float) -> tuple[R, R]:
    """Scale a wheel-speed pair (rad/s) so neither exceeds ``max_speed`` (> 0), keeping its ratio.

    Floats or broadcastable arrays; a pair within the limit is returned exactly.
    """
    scale = max_speed / ew.maximum(ew.maximum(ew.absolute(right), ew.absolute(left)), max_speed)
    return right * scale, left * scale


def lead_command(model: R, target: R, h: R | float, lag: R | float, response: R | float,
                 cap: R | float) -> R:
    """The wheel-speed command (rad/s) that brings the modelled wheel to ``target``.

    The inner loop's lead: the command held for the next ``h`` seconds that moves a
    first-order wheel of lag τ = ``lag`` from its modelled speed ``model`` towards
    ``target`` as a first-order response of time constant ``response`` would,

        u = ŵ + (w* − ŵ) (1 − e^(−h/τ_c)) / (1 − e^(−h/τ)),

    so the wheel follows the law's speeds with lag τ_c instead of τ. Where τ ≤ τ_c (or
    τ = 0, the kinematic chair) no lead is needed and u = w* exactly. The lead |u − w*| is
    capped at ``cap`` (rad/s), so a poor model cannot ask for wild speeds.

    Parameters
    ----------
    model
        ŵ, the model's wheel speed when the command takes effect (after the delay), rad/s.
    target
        w*, the wheel speed the law asks for, rad/s.
    h
        How long the command holds (the control period), s (> 0).
    lag
        τ, the motor lag of the model, s (≥ 0).
    response
        τ_c, the response asked of the wheel, s (> 0).
    cap
        The largest lead |u − w*|, rad/s (≥ 0).
    """
    leads = lag > response
    slow = ew.exp(-h / ew.select(leads, lag, 1.0))
    gain = (1.0 - ew.exp(-h / response)) / (1.0 - ew.select(leads, slow, 0.0))
    lead = ew.clip((target - model) * (gain - 1.0), -cap, cap)
    return ew.select(leads, target + lead, target)


def coast(speed: R, lag: R | float, delay: R | float, decel: R | float) -> R:
    """How far a wheel moving at ``speed`` still travels after a zero command, in the units
    of ``speed`` × s: the model's own braking, :func:`motor_response` with a zero target
    integrated to rest. During the delay d it keeps its speed v; then it sheds speed at the
    limit A = ``decel`` while v > A·τ and decays with the lag τ below that:

        v·d + (v² − (A·τ)²) / (2A) + A·τ²   where v > A·τ,
        v·(d + τ)                           where the limit does not bind.

    ``decel`` is in the units of ``speed`` per s (> 0, finite): a wheel's rad/s², or A·R for
    a motion speed in m/s. A lag of 0 (the kinematic chair) still coasts v·d + v²/(2A).
    Floats or broadcastable arrays.
    """
    v = ew.fabs(speed)
    knee = decel * lag  # the speed below which the limit no longer binds
    shed = ew.maximum(v - knee, 0.0)  # speed shed at the full deceleration
    return v * delay + shed * (v + knee) / (2.0 * decel) + ew.minimum(v, knee) * lag


def coast_speeds(speed: FloatArray, lag: float, delay: float, decel: float,
                 t: FloatArray) -> FloatArray:
    """The speed of a wheel at times ``t`` (s) after a zero command, from ``speed`` (signed):
    the profile whose integral is :func:`coast` — held for the delay d, shed at the limit A
    (``decel``, in the units of ``speed`` per s) down to A·τ, then decaying with the lag τ
    (at once to 0 without lag). ``speed`` and ``t`` broadcast against each other.
    """
    v = np.abs(speed)
    knee = decel * lag
    ramp = np.maximum(v - knee, 0.0) / decel  # s at the limit
    after = t - delay
    held = np.minimum(v, knee)
    tail = held * np.exp(-np.maximum(after - ramp, 0.0) / lag) if lag > 0.0 else 0.0 * held
    shed = np.where(after < ramp, v - decel * np.maximum(after, 0.0), tail)
    out: FloatArray = np.copysign(np.where(after < 0.0, v, shed), speed)
    return out


def coasting_speed(distance: R, lag: R | float, decel: R | float) -> R:
    """The speed whose braking after a zero command that acts at once covers ``distance``:
    the inverse of :func:`coast` without delay, in the units of ``distance`` per s (0 for a
    distance ≤ 0). With A = ``decel`` and τ = ``lag``: distance/τ while the lag alone
    brakes (distance ≤ Aτ²), else √(2A(distance − Aτ²) + (Aτ)²); √(2A·distance) without
    lag. Floats or broadcastable arrays.
    """
    reach = ew.maximum(distance, 0.0)
    knee = decel * lag
    lagged = reach <= knee * lag  # braked by the lag alone from this speed
    # divided only where it is kept (reach ≤ Aτ², so the quotient ≤ Aτ): no overflow
    return ew.select(lagged, reach / ew.select(lagged & (lag > 0.0), lag, 1.0),
                     ew.sqrt(ew.maximum(2.0 * decel * (reach - knee * lag) + knee * knee, 0.0)))
