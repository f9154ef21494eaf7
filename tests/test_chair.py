"""The pure chair model: exact motors, watchdog, e-stop, encoders, true pose, slip; and the
fleet of chairs in lock step, which must equal as many scalar chairs draw for draw."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

from sirius_cli.config import ChairDynamics, RobotGeometry, load_config
from sirius_cli.dynamics import coast, coast_speeds, coasting_speed
from sirius_cli.errors import BadInputError, ConfigError
from sirius_cli.kinematics import wheel_speeds
from sirius_cli.records import TruthPose
from sirius_drivers.chair import (
    Chair,
    ChairFleet,
    ChairParams,
    _motor_step,
    encoder_count,
    limit_command,
    motor_response,
    slip_update,
)
from sirius_drivers.codec import ChairCodec, ChairState, wrap_int32
from sirius_drivers.script import commanded_end, parse_script, script_commands
from sirius_drivers.simbus import ChairNode

GEOM = RobotGeometry()
R, D = GEOM.wheel_radius, GEOM.half_track
TAU = ChairParams().motor_tau
PROMPT = {"delay": 0.0, "max_wheel_accel": 15.0}
"""A chair that obeys at once and accelerates hard (these tests' timings assume it; the
default chair is an ordinary one, with a delay and a 3 rad/s² limit)."""

speeds = st.floats(-12.0, 12.0)
steps = st.floats(1e-4, 1.0)


def run_series(chair: Chair, text: str, settle: float = 1.5) -> None:
    """Feed a script's commands to the chair at 100 Hz, then let it come to rest."""
    series = script_commands(parse_script(text), GEOM, rate=100.0)
    for right, left in zip(series.wheel_right, series.wheel_left, strict=True):
        chair.step(0.01, (float(right), float(left)))
    for _ in range(round(settle / 0.01)):
        chair.step(0.01, (0.0, 0.0))


def reference(speed: float, target: float, dt: float, tau: float,
              accel: float) -> tuple[float, float]:
    """Brute-force RK4 integration of the motor law, the reference for the closed form."""
    def rate(w: float) -> float:
        return min(max((target - w) / tau, -accel), accel)

    n = 4000
    h = dt / n
    angle = 0.0
    for _ in range(n):
        k1 = rate(speed)
        k2 = rate(speed + 0.5 * h * k1)
        k3 = rate(speed + 0.5 * h * k2)
        k4 = rate(speed + h * k3)
        angle += h * (speed + h * (k1 + k2 + k3) / 6.0)  # ∫θ̇ by the same RK4 stages
        speed += h * (k1 + 2 * k2 + 2 * k3 + k4) / 6.0
    return speed, angle


# ----------------------------------------------------------------------- motor law


def test_step_response_is_first_order_lag() -> None:
    """Below the acceleration limit: θ̇(t) = u (1 − e^{−t/τ}), θ(t) = u (t − τ(1 − e^{−t/τ}))."""
    u, t = 2.0, 0.3
    speed, angle = motor_response(0.0, u, t, TAU, 1e4, 0.0)
    assert_allclose(speed, u * (1 - math.exp(-t / TAU)), rtol=1e-12)
    assert_allclose(angle, u * (t - TAU * (1 - math.exp(-t / TAU))), rtol=1e-12)


def test_acceleration_limit_ramps_first() -> None:
    """A large step ramps at a_max until the error is a_max·τ, then goes exponential."""
    speed, angle = motor_response(0.0, 10.0, 0.1, TAU, 15.0, 0.0)
    assert_allclose((speed, angle), (1.5, 0.5 * 15.0 * 0.01), rtol=1e-12)
    ref = reference(0.0, 10.0, 0.8, TAU, 15.0)
    assert_allclose(motor_response(0.0, 10.0, 0.8, TAU, 15.0, 0.0), ref, rtol=1e-6)


@settings(max_examples=40, deadline=None)
@given(speed=speeds, target=speeds, dt=st.floats(1e-3, 1.0), accel=st.floats(1.0, 50.0))
def test_closed_form_matches_integration(speed: float, target: float, dt: float,
                                         accel: float) -> None:
    ref = reference(speed, target, dt, TAU, accel)
    assert_allclose(motor_response(speed, target, dt, TAU, accel, 0.0), ref,
                    rtol=1e-6, atol=1e-8)


@settings(max_examples=200, deadline=None)
@given(speed=speeds | st.sampled_from([0.01, -0.2, 0.2]), target=speeds | st.just(0.0),
       a=steps, b=steps, brake=st.sampled_from([0.0, 0.01, 0.2]))
def test_two_steps_equal_one(speed: float, target: float, a: float, b: float,
                             brake: float) -> None:
    """Exactness: the response over a + b equals the response over a, then over b."""
    mid, angle1 = motor_response(speed, target, a, TAU, 15.0, brake)
    end, angle2 = motor_response(mid, target, b, TAU, 15.0, brake)
    whole, angle = motor_response(speed, target, a + b, TAU, 15.0, brake)
    assert_allclose(end, whole, rtol=1e-9, atol=1e-9)
    assert_allclose(angle1 + angle2, angle, rtol=1e-9, atol=1e-9)


def test_brake_stops_a_wheel_dead() -> None:
    speed, _ = motor_response(2.0, 0.0, 5.0, TAU, 15.0, 0.01)
    assert speed == 0.0
    assert motor_response(0.005, 0.0, 0.01, TAU, 15.0, 0.01) == (0.0, 0.0)
    assert motor_response(0.0, 0.004, 1.0, TAU, 15.0, 0.01) == (0.0, 0.0)  # deadband


def test_limit_command_keeps_curvature() -> None:
    assert limit_command(20.0, 10.0, 10.0) == (10.0, 5.0)
    assert limit_command(-3.0, 2.0, 10.0) == (-3.0, 2.0)


# ----------------------------------------------------------------------- acceptance


def test_two_metres_straight_ends_within_a_centimetre() -> None:
    chair = Chair(ChairParams(**PROMPT))
    script = "[[segment]]\nlinear = 0.4\ndistance = 2.0\n"
    end = commanded_end(script_commands(parse_script(script), GEOM, rate=100.0))
    run_series(chair, script)
    assert_allclose(end, (2.0, 0.0, 0.0), atol=1e-12)
    assert math.hypot(chair.x - end[0], chair.y - end[1]) < 0.01
    assert abs(chair.phi) < 1e-12
    snap = chair.snapshot()
    assert snap.speed_right == snap.speed_left == 0.0
    c = GEOM.counts_per_rad
    wheels = ((snap.counts_right, snap.theta_right), (snap.counts_left, snap.theta_left))
    for counts, theta in wheels:
        assert counts == math.floor(theta * c)
        assert abs(counts - chair.x / R * c) <= 1.0  # counts agree with the distance driven


def test_zero_radius_turn_of_two_pi_returns_to_start() -> None:
    chair = Chair(pose=(1.0, -2.0, 0.3))
    run_series(chair, "[[segment]]\nturn = 6.283185307179586\nangular = 0.6\n")
    assert math.hypot(chair.x - 1.0, chair.y + 2.0) < 1e-3
    assert abs(chair.phi - (0.3 + 2 * math.pi)) < 5e-3
    snap = chair.snapshot()
    c = GEOM.counts_per_rad
    assert snap.theta_right == pytest.approx(-snap.theta_left, abs=1e-12)
    assert snap.counts_right == math.floor(snap.theta_right * c)
    assert snap.counts_left == math.floor(snap.theta_left * c)
    assert abs(snap.theta_right * R / D - 2 * math.pi) < 5e-3  # heading from the wheels


def cruise(chair: Chair, seconds: float = 2.0) -> float:
    right, left = wheel_speeds(0.4, 0.0, R, D)
    for _ in range(round(seconds / 0.01)):
        chair.step(0.01, (right, left))
    return right


def test_watchdog_stops_wheels_within_200ms_plus_motor_lag() -> None:
    chair = Chair(ChairParams(**PROMPT))
    commanded = cruise(chair)
    assert chair.speed[0] == pytest.approx(commanded, rel=1e-3)
    chair.command(commanded, commanded)  # the last command, then silence
    last = chair.t
    chair.advance_to(last + 0.195)
    assert chair.state is ChairState.DRIVING
    assert chair.speed[0] == pytest.approx(commanded, rel=1e-3)  # still driving
    chair.advance_to(last + 0.2 + TAU)
    assert chair.state is ChairState.WATCHDOG
    # stopped at the watchdog: one motor time constant later, e^-1 of the speed is left
    assert chair.speed[0] == pytest.approx(commanded * math.exp(-1.0), rel=0.05)
    chair.advance_to(last + 0.2 + 6 * TAU)
    assert chair.speed == [0.0, 0.0]


def test_watchdog_timeout_is_the_parameter() -> None:
    chair = Chair(ChairParams(**PROMPT, watchdog=0.5))
    commanded = cruise(chair)
    chair.command(commanded, commanded)
    last = chair.t
    chair.advance_to(last + 0.45)
    assert chair.speed[0] == pytest.approx(commanded, rel=1e-3)
    chair.advance_to(last + 0.5 + 6 * TAU)
    assert chair.speed == [0.0, 0.0]


def test_estop_stops_and_release_waits_for_a_new_command() -> None:
    chair = Chair(ChairParams(**PROMPT))
    right = cruise(chair, 1.0)
    chair.set_estop(True)
    for _ in range(150):
        chair.step(0.01, (right, right))
    assert chair.state is ChairState.ESTOP and chair.speed == [0.0, 0.0]
    chair.set_estop(False)
    chair.step(0.1)
    assert chair.speed == [0.0, 0.0]
    chair.step(0.1, (right, right))
    assert chair.speed[0] > 0.0 and chair.state is ChairState.DRIVING


def test_states() -> None:
    chair = Chair(ChairParams(**PROMPT))
    assert chair.state is ChairState.IDLE
    chair.step(0.01, (0.0, 0.0))
    assert chair.state is ChairState.DRIVING


def test_encoder_counts_wrap_as_int32() -> None:
    start = 2**31 - 1000
    chair = Chair(counts=(start, -start))
    cruise(chair, 1.0)
    n_right, n_left = chair.counts()
    travelled = math.floor(chair.theta[0] * GEOM.counts_per_rad)
    assert travelled > 1000  # far enough to cross 2^31 on the right wheel
    assert (n_right, n_left) == (start + travelled, -start + travelled)
    wrapped = wrap_int32(n_right)
    assert wrapped < 0
    assert (wrapped - start) % 2**32 == travelled


def test_speed_limit_applies_to_commands() -> None:
    chair = Chair(ChairParams(**PROMPT, max_wheel_speed=5.0))
    for _ in range(300):
        chair.step(0.01, (50.0, 25.0))
    assert_allclose(chair.speed, [5.0, 2.5], rtol=1e-6)


def test_curved_drive_moves_on_the_circle_of_radius_nu_over_omega() -> None:
    """Once the motors have settled, the pose moves on a circle of radius ν/ω at rate ω."""
    chair = Chair(ChairParams(**PROMPT))
    nu, omega = 0.3, 0.4
    right, left = wheel_speeds(nu, omega, R, D)
    for _ in range(400):  # 4 s = 20 τ: settled
        chair.step(0.01, (right, left))
    x1, y1, phi1 = chair.x, chair.y, chair.phi
    for _ in range(100):
        chair.step(0.01, (right, left))
    radius = nu / omega
    cx, cy = x1 - radius * math.sin(phi1), y1 + radius * math.cos(phi1)
    assert math.hypot(chair.x - cx, chair.y - cy) == pytest.approx(radius, rel=1e-9)
    assert chair.phi - phi1 == pytest.approx(omega * 1.0, rel=1e-6)


# ----------------------------------------------------------------------- slip and noise


def drift_10m(slip: float, seed: int) -> float:
    chair = Chair(ChairParams(slip=slip), seed=seed)
    cruise(chair, 25.0)
    return chair.y


def test_no_slip_true_pose_is_odometry() -> None:
    chair = Chair(ChairParams(**PROMPT))
    run_series(chair, "[[segment]]\nlinear = 0.3\nangular = 0.3\nduration = 3.0\n")
    th_r, th_l = chair.theta
    assert_allclose(chair.phi, R / (2 * D) * (th_r - th_l), atol=1e-12)


@pytest.mark.slow
def test_slip_drifts_like_the_paper_and_is_seeded() -> None:
    lateral = np.array([drift_10m(6e-4, seed) for seed in range(12)])
    rms = float(np.sqrt(np.mean(lateral**2)))
    assert 0.01 < rms < 0.045  # the paper: 2–3 cm of lateral error per 10 m
    assert drift_10m(6e-4, 3) == drift_10m(6e-4, 3)
    assert drift_10m(6e-4, 3) != drift_10m(6e-4, 4)


def test_encoder_noise_is_zero_mean_and_leaves_true_counts() -> None:
    chair = Chair(ChairParams(encoder_noise=3.0), seed=1)
    noisy = np.array([chair.read_encoders() for _ in range(2000)], dtype=float)
    assert chair.counts() == (0, 0)
    assert abs(noisy.mean()) < 0.3 and 2.5 < noisy.std() < 3.5
    again = Chair(ChairParams(encoder_noise=3.0), seed=1)
    assert_allclose(noisy[:50], [again.read_encoders() for _ in range(50)])


# ----------------------------------------------------------------------- validation


def test_params_are_validated_with_key_and_range() -> None:
    with pytest.raises(ConfigError, match=r"chair\.motor_tau = -1\.0 is out of range"):
        ChairParams(motor_tau=-1.0)
    with pytest.raises(ConfigError, match="drop_rate"):
        ChairParams(drop_rate=1.0)


def test_params_take_their_defaults_from_the_chair_dynamics(tmp_path: Path) -> None:
    """One place for the chair's lag, delay and limits: the ``[chair]`` config table."""
    dynamics, params = ChairDynamics(), ChairParams()
    assert (params.motor_tau, params.delay, params.max_wheel_accel, params.max_wheel_speed) == (
        dynamics.motor_lag, dynamics.delay, dynamics.max_wheel_accel, dynamics.max_wheel_speed)
    assert params.taus == (params.motor_tau,) * 2
    assert params.accels == (dynamics.max_wheel_accel,) * 2
    assert params.radius_scales == (1.0, 1.0)
    uneven = ChairParams(motor_tau=0.15, motor_tau_left=0.3, max_wheel_accel_left=4.0)
    assert uneven.taus == (0.15, 0.3) and uneven.accels == (dynamics.max_wheel_accel, 4.0)
    path = tmp_path / "chair.toml"
    path.write_text("[chair]\nmotor_lag = 0.25\ndelay = 0.03\nmax_wheel_accel = 3.0\n")
    configured = load_config(path).chair
    assert configured == ChairDynamics(motor_lag=0.25, delay=0.03, max_wheel_accel=3.0)
    assert ChairParams.from_dynamics(configured, slip=1e-3) == ChairParams(
        motor_tau=0.25, delay=0.03, max_wheel_accel=3.0, slip=1e-3)
    path.write_text("[chair]\ndelay = 2.0\n")
    with pytest.raises(ConfigError, match=r"chair\.toml: chair\.delay = 2\.0 is out of range"):
        load_config(path)
    with pytest.raises(ConfigError, match=r"chair\.radius_scale_left = 0\.1 is out of range"):
        ChairParams(radius_scale_left=0.1)


def test_command_delay_holds_every_target_back() -> None:
    """The motors see each command, and the watchdog's stop, ``delay`` s late; the response
    is then the undelayed one shifted in time (the motor law is exact for any step)."""
    delay = 0.025  # not a multiple of the 10 ms step
    late = Chair(ChairParams(delay=delay, max_wheel_accel=15.0))
    prompt = Chair(ChairParams(**PROMPT))
    late.command(3.0, 2.0)
    prompt.command(3.0, 2.0)
    late.advance_to(delay)
    assert late.speed == [0.0, 0.0] and late.state is ChairState.DRIVING
    late.advance_to(delay + 0.15)
    prompt.advance_to(0.15)
    assert_allclose(late.speed, prompt.speed, rtol=1e-12)
    assert_allclose(late.theta, prompt.theta, rtol=1e-12)
    # silence: the controller stops at 0.2 s (WATCHDOG), the motors 25 ms later
    late.advance_to(0.2 + delay)
    assert late.state is ChairState.WATCHDOG and late.target() == (0.0, 0.0)
    speed = late.speed[0]
    prompt.advance_to(0.2)
    assert_allclose(speed, prompt.speed[0], rtol=1e-12)  # still pulling until 0.225 s
    late.advance_to(0.2 + delay + 0.1)
    prompt.advance_to(0.3)
    assert_allclose(late.speed, prompt.speed, rtol=1e-12)
    # a newer command supersedes the pending stop; the e-stop acts at once
    late.command(1.0, 1.0)
    late.advance_to(late.t + 0.1)
    late.command(1.0, 1.0)
    late.advance_to(late.t + 0.15)  # past the first command's watchdog and its delay
    assert late.target() == (1.0, 1.0)
    late.set_estop(True)
    assert late.target() == (0.0, 0.0)


def test_uneven_wheels_have_their_own_lag_limit_and_radius() -> None:
    params = ChairParams(motor_tau=0.15, motor_tau_left=0.3, max_wheel_accel=15.0,
                         max_wheel_accel_left=4.0, radius_scale_left=0.996, delay=0.0)
    chair = Chair(params)
    chair.step(0.15, (2.0, 2.0))  # within the watchdog
    assert_allclose(chair.speed[0], motor_response(0.0, 2.0, 0.15, 0.15, 15.0, 0.01)[0],
                    rtol=1e-12)
    assert_allclose(chair.speed[1], motor_response(0.0, 2.0, 0.15, 0.3, 4.0, 0.01)[0],
                    rtol=1e-12)
    straight = Chair(ChairParams(**PROMPT, radius_scale_left=0.996))
    for _ in range(500):  # 5 s at equal wheel speeds: equal counts, yet a left curve
        straight.step(0.01, (2.0, 2.0))
    theta = straight.theta[0]
    assert straight.theta[1] == pytest.approx(theta, rel=1e-12)
    assert_allclose(straight.phi, theta * R * (1.0 - 0.996) / (2 * D), rtol=1e-9)
    assert straight.phi > 0.0


def test_bad_inputs_raise_sirius_errors() -> None:
    with pytest.raises(BadInputError, match="finite"):
        Chair(ChairParams(**PROMPT)).command(math.nan, 0.0)
    with pytest.raises(BadInputError, match="pose"):
        Chair(pose=(0.0, math.inf, 0.0))


# ----------------------------------------------------------------------- generic formulas



def no_float_errors() -> np.errstate:
    """Raise on division by zero, overflow and NaN: both branches of a formula run."""
    return np.errstate(divide="raise", over="raise", invalid="raise")


motor_rows = st.tuples(
    speeds | st.sampled_from([0.0, 0.01, -0.2, 0.2]),  # speed, rad/s
    speeds | st.sampled_from([0.0, 0.004, -0.004]),  # target, rad/s
    st.floats(0.0, 1.0),  # dt, s
    st.floats(0.01, 2.0),  # tau, s
    st.floats(0.05, 100.0) | st.just(math.inf),  # accel, rad/s²
    st.sampled_from([0.0, 0.01, 0.2]),  # brake, rad/s
)


@settings(max_examples=150, deadline=None)
@given(rows=st.lists(motor_rows, min_size=1, max_size=12))
def test_motor_response_on_arrays_is_motor_response_of_each_element(
    rows: list[tuple[float, ...]],
) -> None:
    """Arrays of any length give, element for element, what the float formula gives."""
    columns = [np.array(col) for col in zip(*rows, strict=True)]
    columns[2][np.isinf(columns[4])] += 1e-3  # no limit (inf) wants dt > 0 on arrays
    rows = [tuple(float(col[i]) for col in columns) for i in range(len(rows))]
    with no_float_errors():  # both branches computed: none may divide by zero
        speed, angle = motor_response(*columns)
    expected = np.array([motor_response(*row) for row in rows])
    assert speed.shape == angle.shape == (len(rows),)
    assert_allclose(speed, expected[:, 0], rtol=1e-13, atol=1e-13)
    assert_allclose(angle, expected[:, 1], rtol=1e-13, atol=1e-13)


@settings(max_examples=60, deadline=None)
@given(rows=st.lists(motor_rows.filter(lambda row: row[4] < math.inf), min_size=1, max_size=8))
def test_motor_response_broadcasts_wheels_against_per_chair_params(
    rows: list[tuple[float, ...]],
) -> None:
    """Wheels (N, 2) against one τ, a_max, brake and dt per chair (N, 1), as the fleet runs."""
    columns = [np.array(col) for col in zip(*rows, strict=True)]
    wheels = np.stack([columns[0], -0.5 * columns[0]], axis=1)
    targets = np.stack([columns[1], columns[1][::-1]], axis=1)
    params = [col[:, None] for col in columns[2:]]
    with no_float_errors():
        speed, angle = motor_response(wheels, targets, *params)
    for i, row in enumerate(rows):
        for w in (0, 1):
            one = motor_response(float(wheels[i, w]), float(targets[i, w]), *row[2:])
            assert_allclose((speed[i, w], angle[i, w]), one, rtol=1e-13, atol=1e-13)


@settings(max_examples=150, deadline=None)
@given(pairs=st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(0.5, 20.0)),
                      min_size=1, max_size=12))
def test_limit_command_on_arrays_is_limit_command_of_each_element(
    pairs: list[tuple[float, float, float]],
) -> None:
    right, left, top = (np.array(col) for col in zip(*pairs, strict=True))
    with no_float_errors():
        limited = np.stack(limit_command(right, left, top), axis=1)
    assert_array_equal(limited, [limit_command(*pair) for pair in pairs])  # exact arithmetic
    assert np.all(np.abs(limited) <= top[:, None] * (1.0 + 1e-15))  # to rounding


def test_slip_update_and_encoder_count_take_floats_and_arrays() -> None:
    eps, kick = np.array([[1e-3, -2e-3], [0.0, 5e-4]]), np.array([[0.3, -1.2], [2.0, 0.1]])
    h, sigma, tau = np.array([[0.01], [0.003]]), np.array([[6e-4], [0.01]]), 2.0
    updated = slip_update(eps, kick, h, sigma, tau)
    for i, w in np.ndindex(eps.shape):
        one = slip_update(float(eps[i, w]), float(kick[i, w]), float(h[i, 0]),
                          float(sigma[i, 0]), tau)
        assert_allclose(updated[i, w], one, rtol=1e-15)
    theta = np.array([[1.0, -1.0], [1e3, -1e-9]])
    c = GEOM.counts_per_rad
    counts = encoder_count(np.array([[0, 5], [2**31 - 1, -(2**40)]]), theta, c)
    assert counts.dtype == np.int64
    assert counts.tolist() == [[math.floor(c), 5 + math.floor(-c)],
                               [2**31 - 1 + math.floor(1e3 * c), -(2**40) - 1]]
    assert encoder_count(7, -1e-9, c) == 6 and isinstance(encoder_count(7, 0.5, c), int)


# ----------------------------------------------------------------------- the fleet

CODEC = ChairCodec()
TICK_RATE = 100.0  # Hz: the node's encoder ticks


def fleet_params(i: int) -> ChairParams:
    """Chair i of a varied fleet: each fault and each odd step length on some chairs."""
    return ChairParams(
        motor_tau=(0.2, 0.1, 0.35)[i % 3],
        max_wheel_accel=(15.0, 4.0, 60.0)[(i // 3) % 3],
        max_wheel_speed=(10.0, 6.0)[(i // 2) % 2],
        brake_speed=(0.01, 0.0, 0.05)[(i // 4) % 3],
        slip=(0.0, 6e-4, 0.01)[i % 3],
        encoder_noise=(0.0, 2.0)[(i // 2) % 2],
        drop_rate=(0.0, 0.3)[(i // 3) % 2],
        max_step=(0.01, 0.003, 0.02, 0.007)[i % 4],
        watchdog=(0.2, 0.05)[(i // 6) % 2],
        delay=(0.0, 0.025, 0.03, 0.06, 0.0137)[i % 5],  # not all multiples of the tick
        motor_tau_left=(0.0, 0.3)[(i // 2) % 2],
        max_wheel_accel_left=(0.0, 2.5, 0.0)[(i // 4) % 3],
        radius_scale_right=(1.0, 1.003)[(i // 3) % 2],
        radius_scale_left=(1.0, 0.996)[i % 2],
    )


@dataclass
class FleetRun:
    """What a fleet of chairs did at each tick k (after advancing to k / rate, before commands)."""

    t: np.ndarray  # (K, N)
    pose: np.ndarray  # (K, N, 3)
    speed: np.ndarray  # (K, N, 2)
    theta: np.ndarray  # (K, N, 2)
    counts: np.ndarray  # (K, N, 2), 0 where lost
    lost: np.ndarray  # (K, N)
    state: np.ndarray  # (K, N)


@dataclass
class FleetCase:
    """Chairs, their start and the commands of each tick (a command only where ``given``)."""

    params: list[ChairParams]
    geometry: list[RobotGeometry]
    poses: np.ndarray
    counts: np.ndarray
    seeds: list[int]
    right: np.ndarray  # (K, N) rad/s
    left: np.ndarray
    given: np.ndarray  # (K, N) bool


def make_case(n: int = 12, seconds: float = 15.0) -> FleetCase:
    rng = np.random.default_rng(20)
    ticks = round(seconds * TICK_RATE) + 1
    geometry = [RobotGeometry(), RobotGeometry(wheel_radius=0.2, half_track=0.3,
                                               counts_per_rev=4096)]
    right = rng.uniform(-12.0, 12.0, (ticks, n))  # some above max_wheel_speed
    left = np.clip(right + rng.normal(0.0, 2.0, (ticks, n)), -12.0, 12.0)
    for arr in (right, left):  # hold commands for a while, as a path follower does
        arr[:] = arr[(np.arange(ticks) // 40 * 40)[:, None], np.arange(n)]
    stop = rng.random((ticks, n)) < 0.1
    right[stop] = left[stop] = 0.0
    crawl = rng.random((ticks, n)) < 0.05  # inside the brake's dead band on some chairs
    right[crawl], left[crawl] = 0.004, -0.03
    given = rng.random((ticks, n)) < 0.8
    given[(np.arange(ticks) // 120) % 5 == 4] = False  # silences: the watchdog trips
    return FleetCase(
        params=[fleet_params(i) for i in range(n)],
        geometry=[geometry[(i // 5) % 2] for i in range(n)],
        poses=np.column_stack([rng.uniform(-5, 5, n), rng.uniform(-5, 5, n),
                               rng.uniform(-4, 4, n)]),
        counts=rng.integers(-(2**31), 2**31, (n, 2)),
        seeds=[1000 + 7 * i for i in range(n)],
        right=right, left=left, given=given,
    )


def empty_run(ticks: int, n: int) -> FleetRun:
    return FleetRun(np.zeros((ticks, n)), np.zeros((ticks, n, 3)), np.zeros((ticks, n, 2)),
                    np.zeros((ticks, n, 2)), np.zeros((ticks, n, 2), dtype=np.int64),
                    np.zeros((ticks, n), dtype=bool), np.zeros((ticks, n), dtype=np.int64))


def run_scalar(case: FleetCase) -> FleetRun:
    """Each chair on its own ChairNode (the scalar path), commanded after each tick's frame."""
    ticks, n = case.given.shape
    out = empty_run(ticks, n)
    for i in range(n):
        chair = Chair(case.params[i], case.geometry[i], tuple(case.poses[i]),
                      (int(case.counts[i, 0]), int(case.counts[i, 1])), case.seeds[i])
        node = ChairNode(chair, CODEC, rate=TICK_RATE, status_rate=10.0, seed=case.seeds[i])
        for k in range(ticks):
            frames = [r.counts for r in node.advance_reports(k / TICK_RATE) if r.counts]
            out.lost[k, i] = not frames
            out.counts[k, i] = frames[0] if frames else (0, 0)
            out.t[k, i], out.state[k, i] = chair.t, chair.state
            out.pose[k, i] = chair.x, chair.y, chair.phi
            out.speed[k, i], out.theta[k, i] = chair.speed, chair.theta
            if case.given[k, i]:
                chair.command(float(case.right[k, i]), float(case.left[k, i]))
    return out


def run_fleet(case: FleetCase, block: int = 512) -> FleetRun:
    """The same chairs as one ChairFleet, in the node's order: advance, drop, read, command."""
    ticks, n = case.given.shape
    out = empty_run(ticks, n)
    fleet = ChairFleet(case.params, case.geometry, case.poses, case.seeds, case.counts,
                       block=block)
    for k in range(ticks):
        fleet.advance_to(k / TICK_RATE)
        out.lost[k] = fleet.frame_lost(np.ones(n, dtype=bool))
        counts = fleet.read_encoders(~out.lost[k])  # wheel rows (2, N)
        out.counts[k] = np.where(out.lost[k][:, None], 0, counts.T)
        out.t[k], out.state[k] = fleet.t, fleet.states()
        out.pose[k] = fleet.poses()
        out.speed[k], out.theta[k] = fleet.speed.T, fleet.theta.T
        fleet.command(case.right[k], case.left[k], case.given[k])
    return out


@pytest.fixture(scope="module")
def case() -> FleetCase:
    return make_case()


@pytest.fixture(scope="module")
def scalar_run(case: FleetCase) -> FleetRun:
    return run_scalar(case)


def assert_same_run(fleet: FleetRun, scalar: FleetRun) -> None:
    assert_array_equal(fleet.t, scalar.t)  # the same substeps end at the same times
    assert_array_equal(fleet.lost, scalar.lost)
    assert_array_equal(fleet.counts, scalar.counts)
    assert_array_equal(fleet.state, scalar.state)
    assert_allclose(fleet.pose, scalar.pose, rtol=0, atol=1e-12)
    assert_allclose(fleet.speed, scalar.speed, rtol=0, atol=1e-12)
    assert_allclose(fleet.theta, scalar.theta, rtol=0, atol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("block", [512, 5])  # 5: refills often, with variates left over
def test_fleet_equals_scalar_chairs_on_their_nodes(
    case: FleetCase, scalar_run: FleetRun, block: int
) -> None:
    assert_same_run(run_fleet(case, block), scalar_run)
    lost, states = scalar_run.lost, scalar_run.state
    assert 0.2 < lost[:, [p.drop_rate > 0 for p in case.params]].mean() < 0.4
    assert not lost[:, [p.drop_rate == 0 for p in case.params]].any()
    assert {int(s) for s in np.unique(states)} == {ChairState.IDLE, ChairState.DRIVING,
                                                  ChairState.WATCHDOG}
    assert np.ptp(scalar_run.pose[:, :, 0]) > 1.0  # the chairs really drove
    assert (scalar_run.speed[400:] == 0.0).all(axis=2).any()  # and braked to rest in a silence


class CountingChair(Chair):
    """A chair that counts its substeps."""

    substeps = 0

    def _advance(self, end: float) -> None:
        self.substeps += 1
        super()._advance(end)


@pytest.mark.parametrize("delay", [0.0, 0.025, 0.06])
def test_fleet_draws_stay_aligned_through_extra_substeps(delay: float) -> None:
    """Slip draws one pair per substep: the ulp-short substeps a 10 ms step leaves at some
    100 Hz ticks, the watchdog splits and the delayed commands' splits must take theirs, or
    the poses part at once."""
    params = [ChairParams(slip=0.01, slip_tau=0.5, max_step=0.01, watchdog=0.055, delay=delay),
              ChairParams(slip=0.01, slip_tau=0.5, max_step=0.003, watchdog=0.055,
                          delay=delay)]
    chairs = [CountingChair(p, seed=5 + i) for i, p in enumerate(params)]
    shifted = Chair(params[0], seed=5)
    shifted._slip_rng.standard_normal(2)  # one pair out of step
    fleet = ChairFleet(params, [GEOM, GEOM], np.zeros((2, 3)), [5, 6], block=7)
    ticks = 300
    for k in range(ticks):
        t = k / TICK_RATE
        for chair in [*chairs, shifted]:
            chair.advance_to(t)
            if k % 20 < 12:  # then 80 ms of silence: the watchdog trips 55 ms on
                chair.command(4.0, 3.0)
        fleet.advance_to(t)
        fleet.command(np.full(2, 4.0), np.full(2, 3.0), np.full(2, k % 20 < 12))
    silences = ticks // 20
    assert chairs[0].substeps > ticks - 1 + silences + 20  # + watchdog splits + ulp-short
    assert chairs[1].substeps >= 4 * (ticks - 1)  # four pairs of slip draws a tick
    for i, chair in enumerate(chairs):
        assert_allclose(fleet.poses()[i], (chair.x, chair.y, chair.phi), rtol=0, atol=1e-12)
        assert_allclose(fleet.slip[:, i], chair._slip, rtol=0, atol=1e-15)
    assert abs(shifted.y - chairs[0].y) > 1e-6  # what a one-pair misalignment would do


FLEET_SPEEDS = st.one_of(st.sampled_from([0.0, -0.0, 0.005, -0.02, 1e-300, -2.5]),
                         st.floats(-12.0, 12.0, allow_subnormal=True))


@settings(max_examples=100, deadline=None)
@given(speeds=st.lists(FLEET_SPEEDS, min_size=8, max_size=8),
       goals=st.lists(FLEET_SPEEDS, min_size=8, max_size=8),
       taus=st.lists(st.sampled_from([0.05, 0.2, 0.35]), min_size=8, max_size=8),
       accels=st.lists(st.sampled_from([1.5, 3.0, 15.0, 1e4]), min_size=8, max_size=8),
       dts=st.lists(st.sampled_from([1e-18, 1e-6, 0.003, 0.01, 0.2]), min_size=4, max_size=4),
       brakes=st.lists(st.sampled_from([0.0, 0.01, 0.3]), min_size=4, max_size=4))
def test_the_fleets_motor_step_is_motor_response_bit_for_bit(
        speeds: list[float], goals: list[float], taus: list[float], accels: list[float],
        dts: list[float], brakes: list[float]) -> None:
    """ChairFleet's motors (wheel rows, constants kept, no allocation) step as
    :func:`motor_response` — bit for bit, the sign of a zero too — braked wheels included."""
    speed, goal = np.array(speeds).reshape(2, 4), np.array(goals).reshape(2, 4)
    tau, accel = np.array(taus).reshape(2, 4), np.array(accels).reshape(2, 4)
    dt, brake = np.array(dts), np.array(brakes)
    want = motor_response(speed, goal, dt, tau, accel, brake)
    target = np.where(np.abs(goal) < brake, 0.0, goal)
    stopping = target == 0.0
    got = _motor_step(speed, target, stopping if stopping.any() else None, dt, tau, accel,
                      accel * tau, brake, np.empty((7, 2, 4)))
    for g, w in zip(got, want, strict=True):
        assert np.asarray(g).tobytes() == np.asarray(w).tobytes()


def test_fleet_reads_noise_only_for_masked_chairs() -> None:
    params = [ChairParams(encoder_noise=3.0)] * 3
    fleet = ChairFleet(params, [GEOM] * 3, np.zeros((3, 3)), [1, 2, 3])
    chairs = [Chair(p, seed=s) for p, s in zip(params, [1, 2, 3], strict=True)]
    masks = np.random.default_rng(0).random((50, 3)) < 0.5
    for mask in masks:
        got = fleet.read_encoders(mask)
        for i, chair in enumerate(chairs):
            assert tuple(got[:, i]) == (chair.read_encoders() if mask[i] else chair.counts())


def test_fleet_snapshot_truth_and_states() -> None:
    fleet = ChairFleet([ChairParams()] * 2, [GEOM] * 2, [(1.0, 2.0, 0.5), (0.0, 0.0, 0.0)],
                       [None, 3], counts=(10, -10))
    chair = Chair(pose=(1.0, 2.0, 0.5), counts=(10, -10))
    assert fleet.states().tolist() == [ChairState.IDLE] * 2
    fleet.command([2.0, 1.0], [1.5, 1.0], [True, False])
    chair.command(2.0, 1.5)
    fleet.advance_to(0.15)
    chair.advance_to(0.15)
    assert fleet.states().tolist() == [ChairState.DRIVING, ChairState.IDLE]
    snap, want = fleet.snapshot(0), chair.snapshot()
    assert_allclose([getattr(snap, f) for f in ("t", "x", "y", "phi", "speed_right",
                                                "theta_left")],
                    [getattr(want, f) for f in ("t", "x", "y", "phi", "speed_right",
                                                "theta_left")], rtol=0, atol=1e-12)
    assert (snap.counts_right, snap.counts_left, snap.state) == (
        want.counts_right, want.counts_left, want.state)
    assert fleet.truth(1) == TruthPose(t=0.15, x=0.0, y=0.0, phi=0.0)
    fleet.advance_to(0.3, active=[False, True])
    assert fleet.t.tolist() == [0.15, 0.3]
    fleet.advance_to(0.3)
    assert fleet.states().tolist() == [ChairState.WATCHDOG, ChairState.IDLE]


def test_fleet_refuses_what_it_cannot_run() -> None:
    with pytest.raises(ValueError, match=r"chair 1 has delay_rate = 0\.1"):
        ChairFleet([ChairParams(), ChairParams(delay_rate=0.1)], [GEOM] * 2,
                   np.zeros((2, 3)), [1, 2])
    with pytest.raises(ValueError, match="wanted N, N, N and"):
        ChairFleet([ChairParams()] * 2, [GEOM], np.zeros((2, 3)), [1, 2])
    with pytest.raises(BadInputError, match=r"pose .* of chair 1 must be finite"):
        ChairFleet([ChairParams()] * 2, [GEOM] * 2, [(0, 0, 0), (0, math.nan, 0)], [1, 2])
    fleet = ChairFleet([ChairParams()] * 2, [GEOM] * 2, np.zeros((2, 3)), [1, 2])
    with pytest.raises(BadInputError, match="of chair 1 must be finite"):
        fleet.command([1.0, math.inf], [1.0, 1.0], [True, True])
    fleet.command([1.0, math.inf], [1.0, 1.0], [True, False])  # unmasked: not read
    with pytest.raises(ValueError, match="mask of shape"):
        fleet.frame_lost(np.ones(3, dtype=bool))


@settings(max_examples=60, deadline=None)
@given(st.floats(-3.0, 3.0), st.floats(0.02, 0.5), st.floats(0.0, 0.1), st.floats(0.3, 30.0))
def test_the_coast_is_the_models_own(speed: float, tau: float, delay: float,
                                     accel: float) -> None:
    """coast is motor_response run from ``speed`` to rest with a zero command (after the
    delay at full speed): the ramp at the limit, then the lag's decay; on arrays, each
    element's."""
    _, angle = motor_response(speed, 0.0, 60.0, tau, accel, 0.0)
    assert_allclose(coast(speed, tau, delay, accel), abs(speed) * delay + abs(angle),
                    rtol=1e-9, atol=1e-15)
    speeds = np.array([speed, 0.5 * speed, 0.0])
    assert_allclose(coast(speeds, tau, delay, accel),
                    [coast(float(v), tau, delay, accel) for v in speeds], rtol=1e-12)


@settings(max_examples=80, deadline=None)
@given(st.floats(0.0, 3.0), st.floats(0.0, 0.5), st.floats(0.3, 30.0))
def test_the_coasting_speed_is_the_speed_whose_braking_covers_the_distance(
        speed: float, tau: float, accel: float) -> None:
    """coasting_speed inverts coast without delay, on either side of the knee A·τ, with and
    without lag; a distance ≤ 0 needs no speed."""
    reach = coast(speed, tau, 0.0, accel)
    assert_allclose(coasting_speed(reach, tau, accel), speed, rtol=1e-9, atol=1e-12)
    assert_allclose(coasting_speed(np.array([reach, -1.0]), tau, accel), [speed, 0.0],
                    rtol=1e-9, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(st.floats(-3.0, 3.0), st.just(0.0) | st.floats(0.01, 0.5), st.floats(0.0, 0.1),
       st.floats(0.3, 30.0))
def test_the_coast_is_the_integral_of_its_speeds(speed: float, tau: float, delay: float,
                                                 accel: float) -> None:
    """coast_speeds is the profile coast integrates (held, ramped at the limit, decaying),
    with the sign of the speed; and it is motor_response's speed where they meet."""
    horizon = delay + abs(speed) / accel + 30.0 * tau + 1e-3
    t = np.linspace(0.0, horizon, 200_001)
    profile = coast_speeds(np.array(speed), tau, delay, accel, t)
    assert_allclose(np.trapezoid(np.abs(profile), t), coast(speed, tau, delay, accel),
                    rtol=1e-5, atol=1e-9)
    assert np.all(profile * speed >= 0.0)
    if tau == 0.0:
        return  # motor_response models a lag; without one the ramp alone is checked above
    later = delay + 0.25 * horizon
    moved, _ = motor_response(speed, 0.0, later - delay, tau, accel, 0.0)
    assert_allclose(coast_speeds(np.array(speed), tau, delay, accel, np.array(later)), moved,
                    rtol=1e-9, atol=1e-12)


def test_a_chair_without_lag_still_coasts_its_braking_ramp() -> None:
    """The kinematic table (lag 0) still brakes at its limit: v·d + v²/(2A), not v·d."""
    assert_allclose(coast(2.0, 0.0, 0.03, 4.0), 2.0 * 0.03 + 4.0 / 8.0)
    assert_allclose(coast(0.3, 0.2, 0.03, 3.0), 0.3 * 0.23)  # A·τ = 0.6 > v: the lag alone
