"""Identification of the chair's drive: the model is the simulated chair's, the fit finds
its lag, delay and acceleration limit, and the live manoeuvre keeps replay's guards."""

from __future__ import annotations

import dataclasses
import math

import can
import numpy as np
import pytest
from numpy.testing import assert_allclose

from sirius_cli.config import RobotGeometry
from sirius_cli.errors import BadInputError
from sirius_cli.identify import (
    Excitation,
    Identification,
    Manoeuvre,
    drive_manoeuvre,
    excitation,
    excitation_from_states,
    fit_chair,
    manoeuvre,
    timeline,
    wheel_response,
)
from sirius_cli.odometry import odometry_step
from sirius_cli.records import ReplayState
from sirius_drivers.chair import Chair, ChairParams
from sirius_drivers.codec import ChairCodec
from sirius_drivers.simbus import SimChairBus

GEOM = RobotGeometry()
CODEC = ChairCodec()


def live(params: ChairParams, plan: Manoeuvre | None = None, seed: int = 3) -> Identification:
    """The manoeuvre on an in-process simulated chair, fitted."""
    with SimChairBus(params=params, seed=seed) as bus:
        run = drive_manoeuvre(bus, bus.node.codec, plan or manoeuvre(), GEOM,
                              clock=lambda: bus.now)
    assert run.completed and run.zero_sent, run.reason
    return fit_chair(run.excitation())


def test_the_model_is_the_simulated_chair() -> None:
    """wheel_response with the chair's parameters gives the chair's wheel angles, exactly:
    commands at 100 Hz with a silence (the watchdog stops the chair), 25 ms delay."""
    params = ChairParams(motor_tau=0.3, delay=0.025, max_wheel_accel=4.0)
    chair = Chair(params)
    rng = np.random.default_rng(1)
    commands = np.repeat(rng.uniform(-3.0, 3.0, (30, 2)), 10, axis=0)
    t_cmd, cmd, t_enc, ang = [], [], [], []
    for k in range(500):
        chair.advance_to(k / 100.0)
        t_enc.append(chair.t)
        ang.append(tuple(chair.theta))
        if k < 150 or 250 <= k < 300:  # silent in between: the watchdog trips
            chair.command(*commands[k % 300])
            t_cmd.append(chair.t)
            cmd.append(tuple(commands[k % 300]))
    data = excitation(t_cmd, cmd, t_enc, ang)
    line = timeline(data, params.max_wheel_speed)
    for w in (0, 1):
        run = wheel_response(line.t, line.target[:, w], data.sample_t, 0.3, 0.025, 4.0)
        assert_allclose(run.angle, data.angle[:, w], rtol=0, atol=1e-9)
    assert np.ptp(data.angle) > 1.0


@pytest.mark.parametrize(("delay", "lag", "accel"),
                         [(0.025, 0.1, 15.0), (0.06, 0.4, 1.5), (0.0, 0.2, 3.0)])
def test_live_identification_meets_the_targets(delay: float, lag: float, accel: float) -> None:
    ident = live(ChairParams(motor_tau=lag, delay=delay, max_wheel_accel=accel))
    for est in (ident.both, ident.right, ident.left):
        assert est.motor_lag == pytest.approx(lag, rel=0.1)
        assert est.max_wheel_accel == pytest.approx(accel, rel=0.1) and est.accel_reached
        assert abs(est.delay - delay) < 0.005
        assert est.r2 > 0.99
    assert ident.problems() == []
    table = ident.dynamics()  # an even chair: the symmetric model, better determined
    assert table.lags == (ident.both.motor_lag,) * 2 and table.motor_lag_left == 0.0
    assert table.accels == (ident.both.max_wheel_accel,) * 2


def test_each_wheel_gets_its_own_and_faults_are_tolerated() -> None:
    """An uneven chair with lost, delayed frames and count noise (issue 19's chair)."""
    params = ChairParams(motor_tau=0.15, motor_tau_left=0.3, max_wheel_accel=4.0,
                         delay=0.02, radius_scale_left=0.996, drop_rate=0.05,
                         delay_rate=0.05, encoder_noise=2.0)
    ident = live(params)
    assert ident.right.motor_lag == pytest.approx(0.15, rel=0.1)
    assert ident.left.motor_lag == pytest.approx(0.3, rel=0.1)
    for est in (ident.right, ident.left):
        assert est.max_wheel_accel == pytest.approx(4.0, rel=0.1)
        assert abs(est.delay - 0.02) < 0.005
    assert 0.15 < ident.both.motor_lag < 0.3  # the symmetric model lies between
    table = ident.dynamics()  # the lags differ: each wheel its own; the limits alike
    assert table.lags == (ident.right.motor_lag, ident.left.motor_lag)
    assert table.accels == (ident.both.max_wheel_accel,) * 2


def test_an_unreached_accel_limit_is_a_lower_bound() -> None:
    gentle = Manoeuvre(((0.0, 0.3), (0.3, 0.8), (0.0, 0.8), (-0.3, 0.8), (0.0, 1.0)))
    ident = live(ChairParams(motor_tau=0.2, max_wheel_accel=15.0), gentle)
    both = ident.both
    assert not both.accel_reached and math.isinf(both.sigma_accel)
    assert both.max_wheel_accel <= 15.0
    assert both.max_wheel_accel == pytest.approx(0.3 / 0.2, rel=0.05)  # |u − θ̇| / τ at most
    assert both.motor_lag == pytest.approx(0.2, rel=0.05)


def test_a_poor_fit_names_its_problems() -> None:
    """Encoder angles that no command explains: the fit is refused."""
    rng = np.random.default_rng(4)
    t = np.arange(300) / 100.0
    angle = np.cumsum(rng.normal(0.0, 0.01, (300, 2)), axis=0)
    data = excitation(t.tolist(), [(1.0, 1.0)] * 300, t.tolist(), angle.tolist())
    problems = fit_chair(data).problems()
    assert any("of the wheel-speed variance" in p for p in problems)


def test_run_log_states_give_back_the_wheel_angles() -> None:
    """The odometry's arcs inverted: the wheel angles that made the poses, to rounding."""
    rng = np.random.default_rng(2)
    steps = rng.integers(-300, 400, (200, 2)).cumsum(axis=0) // 20
    pose, states = (1.0, -2.0, 0.3), []
    for k in range(200):
        if k:
            pose = odometry_step(pose, float(steps[k, 0] - steps[k - 1, 0]),
                                 float(steps[k, 1] - steps[k - 1, 1]), GEOM)
        states.append(ReplayState(k / 100.0, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                                  *pose, 0.0, 0.0, 0.0, 1.0, -1.0, 1.5, -1.5))
    data = excitation_from_states(states, GEOM)
    assert_allclose(data.angle, (steps - steps[0]) / GEOM.counts_per_rad, atol=1e-9)
    assert_allclose(data.command, [(1.5, -1.5)] * 200)  # what was sent, not the law's
    old = [dataclasses.replace(s, command_right=math.nan, command_left=math.nan)
           for s in states]  # a log from before the inner loop: the law's speeds were sent
    assert_allclose(excitation_from_states(old, GEOM).command, [(1.0, -1.0)] * 200)


def test_data_without_commands_or_readings_is_bad_input() -> None:
    with pytest.raises(BadInputError, match="no non-zero wheel-speed command"):
        excitation([0.0], [(0.0, 0.0)], list(np.arange(50) / 100), [(0.0, 0.0)] * 50)
    with pytest.raises(BadInputError, match="at least 20"):
        Excitation(np.zeros(1), np.ones((1, 2)), np.arange(5.0), np.zeros((5, 2)))


def test_the_manoeuvre_stays_within_its_bounds() -> None:
    plan = manoeuvre()
    assert plan.reach() * GEOM.wheel_radius < plan.max_travel  # even a lag-free chair
    assert plan.command_at(plan.duration + 1.0) == 0.0
    with SimChairBus(params=ChairParams(motor_tau=0.4, delay=0.06), seed=1) as bus:
        run = drive_manoeuvre(bus, bus.node.codec, plan, GEOM, clock=lambda: bus.now)
        assert np.abs(run.angle).max() * GEOM.wheel_radius < 0.05  # a real chair: < 5 cm
        bus.node.advance_to(bus.now + 2.0)
        assert math.hypot(bus.chair.x, bus.chair.y) < 0.03  # back near where it began
        assert abs(bus.chair.phi) < 1e-9 and bus.chair.speed == [0.0, 0.0]


def test_the_travel_bound_stops_the_manoeuvre_with_a_zero() -> None:
    runaway = Manoeuvre(((2.0, 5.0),), max_travel=0.1)
    with SimChairBus(seed=1, delay=0.0, max_wheel_accel=15.0) as bus:  # a prompt chair
        run = drive_manoeuvre(bus, bus.node.codec, runaway, GEOM, clock=lambda: bus.now)
        assert not run.completed and "moved 10." in run.reason and run.zero_sent
        assert bus.chair.target() == (0.0, 0.0)
        assert 0.1 < bus.chair.x < 0.12


def test_no_encoder_frames_stops_the_manoeuvre_and_sends_zero() -> None:
    channel = "identify-timeout"
    with can.Bus(interface="virtual", channel=channel) as bus, \
            can.Bus(interface="virtual", channel=channel) as chair_side:
        run = drive_manoeuvre(bus, CODEC, manoeuvre(), GEOM)
        assert run.reason == "no encoder frame for 200 ms" and not run.completed
        last = chair_side.recv(1.0)
        assert last is not None and CODEC.decode_command(last) == (0.0, 0.0)
        assert chair_side.recv(0.0) is None  # the zero was the only (and last) command


def test_an_estop_stops_the_manoeuvre() -> None:
    with SimChairBus(seed=1) as bus:
        bus.set_estop(True)
        run = drive_manoeuvre(bus, bus.node.codec, manoeuvre(), GEOM, clock=lambda: bus.now)
        assert run.reason == "the chair reported an e-stop" and run.zero_sent
