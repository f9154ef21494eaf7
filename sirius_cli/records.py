"""The records sirius files carry (docs/design.md §10), as plain frozen dataclasses.

These are data only; :mod:`sirius_cli.logs` turns them into MCAP messages and back. Field
names are the JSON field names of the file-format contract; units are SI and radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

SIM_END_POSE = "sim_end_pose"
"""Metadata key (``sirius.recording``) of a recording of the simulated chair: the chair's true
pose at its end, [x m, y m, φ rad], which the recording's odometry only estimates (wheel
radii differ, wheels slip). A simulated replay starts the chair there."""

REST_COUNTS = "rest_counts"
"""Metadata key (``sirius.recording``): the unwrapped encoder counts [N_R, N_L] of the last
reading before the recording closed — where the chair stood, after the creep that a stop
label folds in (up to ``still_counts`` per wheel, and any reading after it that the Δ_max rule
did not keep). The replay's odometry starts from the pose those counts give, not from the
last sample's (:func:`sirius_cli.trial.rest_pose`): on a chair whose motors differ that creep
turns it by up to a few mrad, which a 15 m recovery would carry to a centimetre at the start."""


@dataclass(frozen=True, slots=True)
class EncoderSample:
    """One kept encoder pair of a recording (schema ``sirius.EncoderSample``).

    Attributes
    ----------
    t
        Time since the start of the recording, s.
    n_right, n_left
        Unwrapped encoder counts of the right and left wheel.
    stop
        True on the one sample that labels a stop (both wheels still for the stop time).
    """

    t: float
    n_right: int
    n_left: int
    stop: bool = False


@dataclass(frozen=True, slots=True)
class ReplayState:
    """One control step of a replay (schema ``sirius.ReplayState``).

    Errors are in the path frame (paper eq. 2); ``d_q`` is eq. (6); ``nu``/``omega`` the
    control law's inputs (m/s, rad/s: eq. (14) on the ellipse (5)); ``wheel_right``/
    ``wheel_left`` the wheel speeds the law asks for, (ν ± d ω)/R (rad/s); ``command_right``/
    ``command_left`` the wheel-speed command actually sent — the law's speeds led by the
    inner loop so that the lagging chair realises them (rad/s; NaN in logs written before
    the inner loop existed); ``x, y, phi`` the odometry pose and ``*_des`` the projected
    path pose.
    """

    t: float
    piece: int
    r: float
    e_x: float
    e_y: float
    e_phi: float
    d_q: float
    nu: float
    omega: float
    k_mov: float
    x: float
    y: float
    phi: float
    x_des: float
    y_des: float
    phi_des: float
    wheel_right: float
    wheel_left: float
    command_right: float = math.nan
    command_left: float = math.nan


EVENT_KINDS = ("start", "ramp", "jump", "abort", "end")


@dataclass(frozen=True, slots=True)
class Event:
    """A replay event (schema ``sirius.Event``): ``kind`` is one of :data:`EVENT_KINDS`."""

    t: float
    kind: str
    detail: str = ""


@dataclass(frozen=True, slots=True)
class TruthPose:
    """The simulated chair's true pose (channel ``/sim/truth``), m and rad."""

    t: float
    x: float
    y: float
    phi: float
