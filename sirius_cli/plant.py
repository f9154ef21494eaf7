"""A simulated unicycle (paper eq. 1) in closed loop with a controller: for tests and batch.

The chair's pose is integrated with the paper's second-order Runge–Kutta step
(:func:`sirius_cli.kinematics.rk2_step`). Two ways to close the loop:

- *sampled* (default): each command is held for one control period (zero-order hold), as a
  100 Hz controller on the chair does. The hold adds a lag of about dt/2: on a path whose
  curvature changes, d_q settles at a floor ∝ dt (≈ 1e-4 m at dt = 10 ms for
  ω̇_des ≈ 0.1 rad/s²) and V may rise by O(dt²) within a step.
- *closed-loop RK2* (``closed_loop_rk2=True``): the controller is evaluated again at the
  midpoint pose and that command drives the whole step — the midpoint rule applied to the
  closed-loop state equations, as the paper integrates its simulations (section 6). This
  follows the continuous-time law of Theorem 2 to O(dt²), where V̇ = c ≤ 0 holds.

Optionally the wheels follow their commanded speeds through a first-order
lag of time constant T (the motors' inertia, paper section 6)::

    θ̇(t) = θ̇_cmd + (θ̇(t_k) − θ̇_cmd) e^{−(t − t_k)/T},

integrated exactly over the step; the pose step uses the step-mean wheel speeds. The
controller sees the true pose (no odometry noise; odometry lives in its own module).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from sirius_cli.config import Gains, RobotGeometry
from sirius_cli.control import (
    Controller,
    ControllerState,
    Pose,
    SolverSettings,
    Status,
    StepResult,
    distance,
    project,
    step_wheels,
)
from sirius_cli.dynamics import motor_response
from sirius_cli.kinematics import body_speeds, rk2_step
from sirius_cli.path import Piece

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class PlantSettings:
    """The simulated chair: geometry and optional motor lag.

    Attributes
    ----------
    geometry
        Wheel radius and half-track (m) that map (ν, ω) to wheel speeds and back.
    motor_lag
        First-order time constant T of the wheel speeds, s; 0 for ideal wheels.
    """

    geometry: RobotGeometry = field(default_factory=RobotGeometry)
    motor_lag: float = 0.0


class SimResult(NamedTuple):
    """A closed-loop run: one row per control step at times ``t`` (arrays of equal length).

    ``x, y, phi``: the pose at the step (m, rad); ``r, r_dot, e_x, e_y, e_phi, d_q, nu,
    omega, D, status, law``: the controller's :class:`~sirius_cli.control.StepResult`;
    ``wheel_right, wheel_left``: the commanded wheel speeds, rad/s. ``final`` is the status
    that ended the run (OK when it ran to ``t_end``).
    """

    t: FloatArray
    x: FloatArray
    y: FloatArray
    phi: FloatArray
    r: FloatArray
    r_dot: FloatArray
    e_x: FloatArray
    e_y: FloatArray
    e_phi: FloatArray
    d_q: FloatArray
    nu: FloatArray
    omega: FloatArray
    D: FloatArray
    status: IntArray
    law: IntArray
    wheel_right: FloatArray
    wheel_left: FloatArray
    final: Status


def lag_step(current: float, command: float, dt: float, lag: float) -> tuple[float, float]:
    """(end value, step mean) of a first-order lag driven by a constant ``command`` for dt.

    The simulated chair's own motor law (:func:`sirius_drivers.chair.motor_response`) with
    no acceleration limit and no brake, so tests and replay share one motor model.
    """
    if lag <= 0.0:
        return command, command
    speed, angle = motor_response(current, command, dt, lag, math.inf, 0.0)
    return speed, angle / dt


def plant_step(
    q: Pose,
    wheels: tuple[float, float],
    command: tuple[float, float],
    dt: float,
    plant: PlantSettings,
) -> tuple[Pose, tuple[float, float]]:
    """Advance pose and wheel speeds by dt under the commanded wheel speeds (rad/s)."""
    geo = plant.geometry
    right, mean_right = lag_step(wheels[0], command[0], dt, plant.motor_lag)
    left, mean_left = lag_step(wheels[1], command[1], dt, plant.motor_lag)
    nu, omega = body_speeds(mean_right, mean_left, geo.wheel_radius, geo.half_track)
    return rk2_step(q[0], q[1], q[2], nu, omega, dt), (right, left)


_FIELDS = ("r", "r_dot", "e_x", "e_y", "e_phi", "d_q", "nu", "omega", "D")


def _pack(times: list[float], poses: list[Pose], steps: list[StepResult[float]],
          wheels: list[tuple[float, float]], final: Status) -> SimResult:
    pose = np.array(poses, dtype=np.float64).reshape(-1, 3)
    cols = {name: np.array([getattr(s, name) for s in steps], dtype=np.float64)
            for name in _FIELDS}
    cmd = np.array(wheels, dtype=np.float64).reshape(-1, 2)
    return SimResult(
        np.array(times), pose[:, 0], pose[:, 1], pose[:, 2], **cols,
        status=np.array([int(s.status) for s in steps], dtype=np.int64),
        law=np.array([int(s.law) for s in steps], dtype=np.int64),
        wheel_right=cmd[:, 0], wheel_left=cmd[:, 1], final=final,
    )


def simulate(
    controller: Controller,
    piece: Piece,
    q0: Pose,
    dt: float,
    t_end: float,
    sigma: int = 1,
    k_mov: float = 0.5,
    plant: PlantSettings | None = None,
    r0: float | None = None,
    closed_loop_rk2: bool = False,
) -> SimResult:
    """Run ``controller`` on ``piece`` from pose ``q0`` for ``t_end`` seconds, step ``dt``.

    The first step is at t = 0 (with dt = 0 since :meth:`Controller.start`); the run stops
    early, keeping the failing step, when a step's status is not OK.

    Parameters
    ----------
    controller
        Any :class:`~sirius_cli.control.Controller` (path follower or a peer).
    piece
        The path piece; ``sigma`` = ±1 the direction of travel along r.
    q0
        Start pose (X, Y, φ), m, m, rad.
    dt, t_end
        Control period and duration, s.
    k_mov
        Whole motion K_mov, m/s (constant over the run).
    plant
        Geometry and motor lag; defaults to ideal wheels on the default geometry.
    r0
        Start parameter for the controller's start (``None``: its own global search).
    closed_loop_rk2
        Evaluate the controller at the RK2 midpoint too (the paper's integration); else
        hold each command for the step (module docstring).
    """
    sim = plant if plant is not None else PlantSettings()
    geo = sim.geometry
    state: ControllerState = controller.start(piece, q0, sigma, k_mov, r0)
    q, wheels = q0, (0.0, 0.0)
    times: list[float] = []
    poses: list[Pose] = []
    steps: list[StepResult[float]] = []
    commands: list[tuple[float, float]] = []
    final = Status.OK
    n = round(t_end / dt)
    for k in range(n + 1):
        res = controller.step(piece, q, state, dt if k else 0.0, sigma, k_mov)
        cmd = step_wheels(res, geo)
        times.append(k * dt)
        poses.append(q)
        steps.append(res)
        commands.append(cmd)
        if not res.ok:
            final = Status(int(res.status))
            break
        state = ControllerState.after(res)
        if closed_loop_rk2:
            mid = _midpoint_command(controller, piece, (q, wheels), res, dt, sigma, k_mov, sim)
            if not mid.ok:
                final = Status(int(mid.status))
                break
            cmd = step_wheels(mid, geo)
        q, wheels = plant_step(q, wheels, cmd, dt, sim)
    return _pack(times, poses, steps, commands, final)


def _midpoint_command(
    controller: Controller,
    piece: Piece,
    now: tuple[Pose, tuple[float, float]],
    res: StepResult[float],
    dt: float,
    sigma: int,
    k_mov: float,
    plant: PlantSettings,
) -> StepResult[float]:
    """The controller's step at the midpoint the plant reaches in dt/2 under ``res``."""
    q, wheels = now
    half, _ = plant_step(q, wheels, step_wheels(res, plant.geometry), 0.5 * dt, plant)
    return controller.step(piece, half, ControllerState.after(res), 0.5 * dt, sigma, k_mov)


class PathErrors(NamedTuple):
    """Errors of a trajectory against a piece by the projection (7): one row per pose."""

    r: FloatArray
    e_x: FloatArray
    e_y: FloatArray
    e_phi: FloatArray
    d_q: FloatArray
    status: IntArray


def path_errors_along(
    piece: Piece,
    x: FloatArray,
    y: FloatArray,
    phi: FloatArray,
    r_start: float,
    gains: Gains,
    settings: SolverSettings | None = None,
) -> PathErrors:
    """The projection errors of every pose of a trajectory (to compare any controller).

    Each pose is projected by Newton from the previous pose's r (the first from
    ``r_start``), so a trajectory that moves continuously is tracked continuously.
    """
    cfg = settings if settings is not None else SolverSettings()
    rows: list[tuple[float, float, float, float, float, int]] = []
    r = r_start
    for q in zip(x.tolist(), y.tolist(), phi.tolist(), strict=True):
        proj = project(piece, q, r, gains.k_phi, cfg)
        if proj.status is Status.OK:
            r = proj.r
        d_q = distance(proj.e_x, proj.e_y, proj.e_phi, gains.k_phi)
        rows.append((proj.r, proj.e_x, proj.e_y, proj.e_phi, d_q, int(proj.status)))
    table = np.array(rows, dtype=np.float64).reshape(-1, 6)
    return PathErrors(table[:, 0], table[:, 1], table[:, 2], table[:, 3], table[:, 4],
                      table[:, 5].astype(np.int64))
