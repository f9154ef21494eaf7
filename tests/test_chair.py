"""The pure chair model: exact motors, watchdog, e-stop, encoders, true pose, slip."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from sirius_cli.config import RobotGeometry
from sirius_cli.errors import BadInputError, ConfigError
from sirius_cli.kinematics import wheel_speeds
from sirius_drivers.chair import Chair, ChairParams, limit_command, motor_response
from sirius_drivers.codec import ChairState, wrap_int32
from sirius_drivers.script import commanded_end, parse_script, script_commands

GEOM = RobotGeometry()
R, D = GEOM.wheel_radius, GEOM.half_track
TAU = ChairParams().motor_tau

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
    chair = Chair()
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
    chair = Chair()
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
    chair = Chair(ChairParams(watchdog=0.5))
    commanded = cruise(chair)
    chair.command(commanded, commanded)
    last = chair.t
    chair.advance_to(last + 0.45)
    assert chair.speed[0] == pytest.approx(commanded, rel=1e-3)
    chair.advance_to(last + 0.5 + 6 * TAU)
    assert chair.speed == [0.0, 0.0]


def test_estop_stops_and_release_waits_for_a_new_command() -> None:
    chair = Chair()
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
    chair = Chair()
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
    chair = Chair(ChairParams(max_wheel_speed=5.0))
    for _ in range(300):
        chair.step(0.01, (50.0, 25.0))
    assert_allclose(chair.speed, [5.0, 2.5], rtol=1e-6)


def test_curved_drive_moves_on_the_circle_of_radius_nu_over_omega() -> None:
    """Once the motors have settled, the pose moves on a circle of radius ν/ω at rate ω."""
    chair = Chair()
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
    chair = Chair()
    run_series(chair, "[[segment]]\nlinear = 0.3\nangular = 0.3\nduration = 3.0\n")
    th_r, th_l = chair.theta
    assert_allclose(chair.phi, R / (2 * D) * (th_r - th_l), atol=1e-12)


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


def test_bad_inputs_raise_sirius_errors() -> None:
    with pytest.raises(BadInputError, match="finite"):
        Chair().command(math.nan, 0.0)
    with pytest.raises(BadInputError, match="pose"):
        Chair(pose=(0.0, math.inf, 0.0))
