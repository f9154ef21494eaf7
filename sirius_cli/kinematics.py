"""Unicycle kinematics (paper eq. 1) and the wheel/body speed map: one implementation each.

The chair's state is q = (X, Y, φ) of the midpoint P_o between the driven wheels; its inputs
u = (ν, ω) are the linear speed of P_o (m/s) and the angular speed (rad/s). With wheel radius
R and half-track d (both m), wheel angular speeds θ̇_R, θ̇_L (rad/s) give (paper section 3)

    ν = R/2 (θ̇_R + θ̇_L),   ω = R/(2d) (θ̇_R − θ̇_L).
"""

from __future__ import annotations

import math

from sirius_cli import elementwise as ew
from sirius_cli.elementwise import R

_SMALL_TURN = 1e-6  # rad: below this |Δφ| the arc formula switches to its series
_TWO_PI = 2.0 * math.pi



def body_speeds(wheel_right: R, wheel_left: R, wheel_radius: R | float,
                half_track: R | float) -> tuple[R, R]:
    """(ν, ω) in m/s and rad/s from wheel angular speeds in rad/s (the paper's matrix D).

    The map is linear, so it turns wheel *angles* (rad) into the arc travelled by P_o (m)
    and the heading turned (rad) just as well; floats, or numpy arrays (one chair's
    geometry, or one per trial) alike.
    """
    nu = 0.5 * wheel_radius * (wheel_right + wheel_left)
    omega = 0.5 * wheel_radius * (wheel_right - wheel_left) / half_track
    return nu, omega


def wheel_speeds(nu: R, omega: R, wheel_radius: R | float,
                 half_track: R | float) -> tuple[R, R]:
    """Wheel angular speeds (θ̇_R, θ̇_L) in rad/s: θ̇ = (ν ± d ω) / R (floats or arrays)."""
    return (nu + half_track * omega) / wheel_radius, (nu - half_track * omega) / wheel_radius


def arc_step(x: R, y: R, phi: R, ds: R, dphi: R) -> tuple[R, R, R]:
    """Exact pose after travelling ``ds`` (m) while turning ``dphi`` (rad) at constant curvature.

    This is eq. (1) integrated in closed form for constant (ν, ω) over one step: the chord
    of the arc has length ds·sinc(Δφ/2) and direction φ + Δφ/2. It is exact for straight
    lines (Δφ = 0), circles and zero-radius turns (ds = 0). Floats or arrays (one per chair).
    """
    half = 0.5 * dphi
    small = ew.fabs(half) < _SMALL_TURN
    sinc = ew.select(small, 1.0 - half * half / 6.0, ew.sin(half) / ew.select(small, 1.0, half))
    chord = ds * sinc
    heading = phi + half
    return x + chord * ew.cos(heading), y + chord * ew.sin(heading), phi + dphi


def rk2_step(
    x: float, y: float, phi: float, nu: float, omega: float, dt: float
) -> tuple[float, float, float]:
    """One second-order Runge–Kutta (midpoint) step of eq. (1), as the paper integrates it."""
    mid = phi + 0.5 * dt * omega
    return x + dt * nu * math.cos(mid), y + dt * nu * math.sin(mid), phi + dt * omega


def wrap_angle(angle: R) -> R:
    """``angle`` wrapped to (−π, π], rad; floats or arrays.

    An angle already in (−π, π] is returned as it is (exactly); otherwise the floored
    remainder m = angle mod 2π ∈ [0, 2π), less 2π where m > π.
    """
    wrapped = angle % _TWO_PI
    inside = (angle > -math.pi) & (angle <= math.pi)
    outside: R = wrapped - _TWO_PI * (wrapped > math.pi)  # numpy: an array of unknown dtype
    return ew.select(inside, angle, outside)


def offset_pose(
    pose: tuple[float, float, float], error: tuple[float, float, float]
) -> tuple[float, float, float]:
    """The pose q whose path-frame errors e = R(φ)(q − pose) are ``error`` (paper §2).

    ``error`` is (e_x, e_y, e_φ) in m, m, rad: e_x along the heading of ``pose``, e_y to its
    left; the inverse of the error rotation used by the controller.
    """
    x, y, phi = pose
    e_x, e_y, e_phi = error
    c, s = math.cos(phi), math.sin(phi)
    return x + c * e_x - s * e_y, y + s * e_x + c * e_y, phi + e_phi
