"""The simulated unicycle: RK2 integration, motor lag, the closed loop and its bookkeeping."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from numpy.testing import assert_allclose

from sirius_cli.config import Gains, RobotGeometry
from sirius_cli.control import ControllerState, Law, PathFollower, Status, StepResult
from sirius_cli.kinematics import arc_step, rk2_step, wheel_speeds
from sirius_cli.path import Piece
from sirius_cli.plant import (
    PlantSettings,
    lag_step,
    path_errors_along,
    plant_step,
    simulate,
)
from tests.conftest import circle_piece, line_piece, piece_from

GEO = RobotGeometry()
PAPER = Gains(k_mov=0.5, tau_xy=0.5, tau_phi=0.5)








LINE = line_piece()


@dataclass(frozen=True)
class Constant:
    """A controller that always commands the same (ν, ω): a fixture for the plant alone."""

    nu: float
    omega: float

    def start(self, piece: Piece, q: tuple[float, float, float], sigma: int, k_mov: float,
              r_guess: float | None = None) -> ControllerState:
        return ControllerState(0.0)

    def step(self, piece: Piece, q: tuple[float, float, float], prev: ControllerState,
             dt: float, sigma: int, k_mov: float) -> StepResult:
        return StepResult(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, self.nu, self.omega, math.nan,
                          Status.OK, Law.TRACK, piece.point(0.0))


def test_lag_step_is_the_exact_first_order_response() -> None:
    assert lag_step(1.0, 3.0, 0.01, 0.0) == (3.0, 3.0)
    end, mean = lag_step(0.0, 2.0, 0.1, 0.2)
    assert end == pytest.approx(2.0 * (1 - math.exp(-0.5)))
    # mean over the step: (1/dt) ∫ 2(1 − e^{−t/T}) dt = 2 − 2T(1 − e^{−dt/T})/dt
    assert mean == pytest.approx(2.0 - 2.0 * 0.2 * (1 - math.exp(-0.5)) / 0.1)


def test_plant_step_without_lag_is_the_rk2_step() -> None:
    cmd = wheel_speeds(0.4, 0.7, GEO.wheel_radius, GEO.half_track)
    q, wheels = plant_step((1.0, 2.0, 0.3), (0.0, 0.0), cmd, 0.01, PlantSettings())
    assert_allclose(q, rk2_step(1.0, 2.0, 0.3, 0.4, 0.7, 0.01), atol=1e-15)
    assert_allclose(wheels, cmd)


def test_constant_command_draws_the_exact_arc() -> None:
    res = simulate(Constant(0.4, 0.7), LINE, (1.0, 2.0, 0.3), 0.01, 2.0)
    assert len(res.t) == 201 and res.t[-1] == pytest.approx(2.0)
    # row k is the pose at t = k dt, the one step k's command was computed from
    exact = arc_step(1.0, 2.0, 0.3, 0.4 * 2.0, 0.7 * 2.0)
    # the midpoint step's chord is short by ν dt (ω dt)²/24 per step
    shortfall = 0.4 * 0.7**2 * 0.01**2 * 2.0 / 24
    assert_allclose((res.x[-1], res.y[-1], res.phi[-1]), exact, rtol=0, atol=1.05 * shortfall)
    assert math.dist((res.x[-1], res.y[-1]), exact[:2]) > 0.9 * shortfall
    right, left = wheel_speeds(0.4, 0.7, GEO.wheel_radius, GEO.half_track)
    assert_allclose(res.wheel_right, right)
    assert_allclose(res.wheel_left, left)


def test_motor_lag_delays_the_start_exactly() -> None:
    lag = 0.2
    res = simulate(Constant(0.5, 0.0), LINE, (0.0, 0.0, 0.0), 0.01, 1.0,
                   plant=PlantSettings(motor_lag=lag))
    t = res.t
    travelled = 0.5 * (t - lag * (1 - np.exp(-t / lag)))  # ∫ 0.5 (1 − e^{−t/T}) dt
    assert_allclose(res.x, travelled, atol=1e-12)
    assert_allclose(res.y, 0.0, atol=1e-15)


def test_a_failing_step_ends_the_run_and_is_kept() -> None:
    circle = circle_piece(0.5)
    des = circle.point(30.0)
    # e_φ = 0, e_y beyond K_φ²K + 1/K = 0.625 m: D < 0, the projection is not unique
    q0 = (des.x - math.sin(des.phi) * 0.7, des.y + math.cos(des.phi) * 0.7, des.phi)
    res = simulate(PathFollower(PAPER), circle, q0, 0.01, 5.0, r0=30.0)
    assert res.final is Status.UNIQUENESS_LOST
    assert len(res.t) == 1 and res.status[0] == Status.UNIQUENESS_LOST
    assert res.nu[0] == 0.0 and res.wheel_right[0] == 0.0


def test_path_errors_along_reproduce_the_followers_own() -> None:
    res = simulate(PathFollower(PAPER), LINE, (0.0, -0.3, 0.5), 0.01, 3.0, r0=0.0)
    errs = path_errors_along(LINE, res.x, res.y, res.phi, 0.0, PAPER)
    assert np.all(errs.status == Status.OK)
    assert_allclose(errs.r, res.r, atol=1e-8)
    assert_allclose(errs.e_y, res.e_y, atol=1e-12)
    assert_allclose(errs.d_q, res.d_q, atol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("lag", [0.05, 0.2])
def test_the_follower_converges_through_a_motor_lag(lag: float) -> None:
    ideal = simulate(PathFollower(PAPER), LINE, (0.0, -0.3, 0.5), 0.01, 10.0)
    lagged = simulate(PathFollower(PAPER), LINE, (0.0, -0.3, 0.5), 0.01, 10.0,
                      plant=PlantSettings(motor_lag=lag))
    assert lagged.final is Status.OK and abs(lagged.e_y[-1]) < 1e-3
    assert np.max(lagged.y) > np.max(ideal.y)  # the lag costs some overshoot
    assert np.max(np.diff(lagged.d_q)) > 1e-7  # ... and V is no longer monotonic


@pytest.mark.slow
def test_closed_loop_rk2_is_second_order_and_the_hold_first() -> None:
    t = np.arange(0.0, 30.0 + 1e-9, 0.1)
    speed, turn = 0.4 + 0.1 * np.sin(0.7 * t), 0.8 + 0.6 * np.sin(0.9 * t + 1.0)
    step = 0.1  # wheel angles of a smooth drive, integrated by the trapezoid rule
    wheels = [np.concatenate(([0.0], np.cumsum(0.5 * step * (w[1:] + w[:-1]))))
              for w in ((speed + s * GEO.half_track * turn * speed) / GEO.wheel_radius
                        for s in (1.0, -1.0))]
    piece = piece_from(t, wheels[0], wheels[1])
    des = piece.point(100.0)
    q0 = (des.x - math.sin(des.phi) * 0.1, des.y + math.cos(des.phi) * 0.1, des.phi + 0.3)

    def end(dt: float, paper: bool) -> np.ndarray:
        res = simulate(PathFollower(PAPER), piece, q0, dt, 2.0, r0=100.0, closed_loop_rk2=paper)
        return np.array([res.x[-1], res.y[-1]])

    truth = end(0.0005, True)
    for paper, order in ((True, 2.0), (False, 1.0)):
        coarse, fine = (float(np.hypot(*(end(dt, paper) - truth))) for dt in (0.02, 0.01))
        assert coarse / fine == pytest.approx(2.0**order, rel=0.15)
