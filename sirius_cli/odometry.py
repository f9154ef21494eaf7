"""Odometry: wheel-encoder counts to the chair's pose (paper section 6, docs/design.md §6).

Between two encoder readings the wheels are taken to turn at constant speed, so P_o moves
along an arc: with Δθ = ΔN / c for each wheel, the arc length is ds = R/2 (Δθ_R + Δθ_L) and
the turn dφ = R/(2d)(Δθ_R − Δθ_L), integrated exactly by
:func:`sirius_cli.kinematics.arc_step`. Counts here are unwrapped (see
:class:`sirius_cli.decimate.Unwrapper` for the int32 wraparound on the bus).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from sirius_cli.config import RobotGeometry
from sirius_cli.elementwise import FloatArray, R, R_co
from sirius_cli.kinematics import arc_step, body_speeds

Pose = tuple[float, float, float]

SPEED_WINDOW = 0.005
"""s: the shortest time over which a wheel speed is measured from the encoder angles (half
the 10 ms frame period). Frames that come in a burst — an adapter's batch, a catch-up after
a stall — are microseconds apart, and a count over such a gap is no speed."""


def windowed_speeds(t: FloatArray, theta: FloatArray, window: float = SPEED_WINDOW
                    ) -> FloatArray:
    """The wheel speed |Δθ| / Δt of each sample interval k → k + 1, rad/s, measured from
    the latest sample at least ``window`` seconds before sample k + 1 (sample k itself
    when the frames are regular; from the first sample, if none is that old).

    ``t``: the sample times, s, non-decreasing as the recorder keeps them; ``theta``: the
    wheel's angles there, rad. NaN where no time has passed at all (a piece whose first
    samples came in one burst: no speed can be told).
    """
    dt = np.diff(t)
    turned = np.abs(np.diff(theta))
    short = np.flatnonzero(dt < window)
    if short.size:  # only there does the window reach back past sample k
        end = t[short + 1]
        start = np.minimum(np.maximum(np.searchsorted(t, end - window, side="right") - 1, 0),
                           short)
        dt[short] = end - t[start]
        turned[short] = np.abs(theta[short + 1] - theta[start])
    speed = np.full(len(dt), np.nan)
    np.divide(turned, dt, out=speed, where=dt > 0.0)
    return speed


class GeometryLike(Protocol[R_co]):
    """Wheel radius (m), half-track (m), counts per wheel radian: floats or one per chair."""

    @property
    def wheel_radius(self) -> R_co: ...
    @property
    def half_track(self) -> R_co: ...
    @property
    def counts_per_rad(self) -> R_co: ...


def odometry_step(
    pose: tuple[R, R, R], d_right: R, d_left: R, geometry: GeometryLike[R]
) -> tuple[R, R, R]:
    """The pose after the wheels turned ``d_right``, ``d_left`` counts (m, m, rad).

    Floats (one chair) or arrays (one value per chair, geometry too).
    """
    c = geometry.counts_per_rad
    ds, dphi = body_speeds(d_right / c, d_left / c, geometry.wheel_radius, geometry.half_track)
    return arc_step(pose[0], pose[1], pose[2], ds, dphi)


@dataclass
class Odometer:
    """Dead reckoning from successive unwrapped encoder counts.

    Parameters
    ----------
    geometry
        Wheel radius, half-track and encoder resolution.
    pose
        The pose at the first reading, m, m, rad.
    n_right, n_left
        The counts of the first reading.
    """

    geometry: RobotGeometry
    pose: Pose
    n_right: int
    n_left: int

    def update(self, n_right: int, n_left: int) -> Pose:
        """Advance to a new reading and return the new pose."""
        self.pose = odometry_step(
            self.pose, n_right - self.n_right, n_left - self.n_left, self.geometry
        )
        self.n_right, self.n_left = n_right, n_left
        return self.pose
