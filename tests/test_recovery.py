"""The recovery state machine on exact kinematics: ramps, jumps, the end and its guards."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from sirius_cli.config import (
    ChairDynamics,
    Gains,
    Limits,
    RecoveryTuning,
    RobotGeometry,
    SiriusConfig,
)
from sirius_cli.control import PathFollower, StepResult
from sirius_cli.engine import Recovery
from sirius_cli.errors import ConfigError
from sirius_cli.kinematics import body_speeds, offset_pose, rk2_step
from sirius_cli.path import PathModel, build_path
from sirius_cli.peers import PurePursuit, PursuitParams
from sirius_cli.recovery import (
    StepOutput,
    Verdict,
    breached,
    end_tolerance,
    k_mov_at,
    limit_breach,
    motion_distance,
    progress_mark,
    ramp_down,
    ramp_up,
    verdict,
)
from tests.conftest import segment_samples

CONFIG = SiriusConfig(chair=ChairDynamics(motor_lag=0.0, delay=0.0))
"""The kinematic chair: these tests drive the recovery on the exact unicycle, commands
applied at once, so the chair model has no lag and no delay (the inner loop is the identity)."""
TUNING = RecoveryTuning()


def drive(
    recovery: Recovery, start: tuple[float, float, float], dt: float = 0.01, t_max: float = 120
) -> tuple[list[StepOutput], tuple[float, float, float]]:
    """Run the recovery on the exact unicycle (RK2), commands applied without lag."""
    geo = recovery.config.geometry
    q, t, outputs = start, 0.0, []
    while t < t_max:
        out = recovery.step(t, q)
        outputs.append(out)
        if out.done:
            break
        nu, omega = body_speeds(out.wheel_right, out.wheel_left, geo.wheel_radius, geo.half_track)
        q = rk2_step(*q, nu, omega, dt)
        t += dt
    return outputs, q


def events(outputs: list[StepOutput]) -> list[str]:
    return [e.kind for out in outputs for e in out.events]


def test_ramp_down_is_a_constant_deceleration() -> None:
    k_nom, k_min = 0.4, TUNING.k_mov_min
    assert ramp_down(10.0, k_nom, TUNING) == k_nom
    assert ramp_down(0.0, k_nom, TUNING) == pytest.approx(k_min)
    half = ramp_down(TUNING.ramp_distance / 2, k_nom, TUNING)
    assert half**2 == pytest.approx((k_nom**2 + k_min**2) / 2)
    assert ramp_down(-1.0, k_nom, TUNING) == pytest.approx(k_min)


def test_ramp_up_is_linear_in_time() -> None:
    k_min = TUNING.k_mov_min
    assert ramp_up(0.0, 0.4, TUNING) == pytest.approx(k_min)
    assert ramp_up(TUNING.ramp_up_time / 2, 0.4, TUNING) == pytest.approx((0.4 + k_min) / 2)
    assert ramp_up(100.0, 0.4, TUNING) == 0.4


def test_motion_distance_of_a_line_and_of_a_turn(three_pieces: PathModel) -> None:
    line, turn, _ = three_pieces.pieces
    _, metres = motion_distance(line, CONFIG.gains.b_phi)
    assert_allclose(metres[-1], 2.0, rtol=1e-3)
    _, metres = motion_distance(turn, CONFIG.gains.b_phi)
    assert_allclose(metres[-1], CONFIG.gains.b_phi * math.pi / 2, rtol=1e-3)


def test_recovers_three_pieces_in_reverse(three_pieces: PathModel) -> None:
    recovery = Recovery(three_pieces, PathFollower(CONFIG.gains), CONFIG)
    outputs, q = drive(recovery, three_pieces.end_pose)
    kinds = events(outputs)
    assert kinds[0] == "start" and kinds[-1] == "end"
    assert kinds.count("jump") == 2 and recovery.jumps == 2
    assert kinds.count("ramp") == 3
    states = [o.state for o in outputs if o.state is not None]
    assert states[0].piece == 2 and states[-1].piece == 0
    assert max(abs(s.e_y) for s in states) < 0.01
    assert math.hypot(q[0], q[1]) < 0.05
    # reverse: the chair drives backwards on the straight pieces
    assert min(s.nu for s in states if s.piece == 0) < -0.3
    # the in-place turn is undone: a right turn on the spot
    turning = [s for s in states if s.piece == 1 and abs(s.omega) > 0.1]
    assert turning and all(s.omega < 0 for s in turning)
    assert all(abs(s.nu) < 0.05 for s in turning)
    assert outputs[-1].done and outputs[-1].wheel_right == outputs[-1].wheel_left == 0.0


def test_k_mov_ramps_down_before_each_fixed_point(three_pieces: PathModel) -> None:
    recovery = Recovery(three_pieces, PathFollower(CONFIG.gains), CONFIG)
    outputs, _ = drive(recovery, three_pieces.end_pose)
    jump_steps = [k for k, o in enumerate(outputs) if any(e.kind == "jump" for e in o.events)]
    for k in jump_steps:
        state = outputs[k].state
        assert state is not None
        # K_mov of a step is set from the r of the step before: allow one step of travel
        at_jump = ramp_down(2 * TUNING.jump_distance, CONFIG.gains.k_mov, TUNING)
        assert state.k_mov <= at_jump + 1e-9
        assert at_jump < 0.3 * CONFIG.gains.k_mov
    states = [o.state for o in outputs if o.state is not None]
    assert max(s.k_mov for s in states) == pytest.approx(CONFIG.gains.k_mov)
    assert all(math.hypot(s.nu, CONFIG.gains.b_phi * s.omega) <= s.k_mov + 1e-9 for s in states)


def test_initial_error_converges_and_completes(three_pieces: PathModel) -> None:
    start = offset_pose(three_pieces.end_pose, (0.0, 0.05, 0.1))
    recovery = Recovery(three_pieces, PathFollower(CONFIG.gains), CONFIG)
    outputs, q = drive(recovery, start)
    assert events(outputs)[-1] == "end"
    states = [o.state for o in outputs if o.state is not None]
    assert abs(states[0].e_y) == pytest.approx(0.05, abs=0.01)
    first_piece = [s for s in states if s.piece == states[0].piece]
    assert abs(first_piece[-1].e_y) < 0.01  # within 1 m of travel
    assert abs(states[-1].e_y) < 0.006
    assert math.hypot(q[0], q[1]) < 0.05


def test_error_limit_aborts(three_pieces: PathModel) -> None:
    end = three_pieces.end_pose
    recovery = Recovery(three_pieces, PathFollower(CONFIG.gains), CONFIG)
    out = recovery.step(0.0, offset_pose(end, (0.0, 0.15, 0.0)))
    assert out.done and out.abort is not None
    assert "e_y" in out.abort and "limit" in out.abort
    assert (out.wheel_right, out.wheel_left) == (0.0, 0.0)
    assert recovery.step(0.01, end).done  # stays ended


def test_distance_ball_aborts(three_pieces: PathModel) -> None:
    wide = dataclasses.replace(CONFIG, limits=Limits(e_x_max=5, e_y_max=5, e_phi_max=3))
    start = offset_pose(three_pieces.end_pose, (0.0, 0.52, 0.0))  # d_q = 0.52 m ≥ 2K_φ
    recovery = Recovery(three_pieces, PathFollower(wide.gains), wide)
    out = recovery.step(0.0, start)
    assert out.abort is not None and "2K_φ" in out.abort


def test_lost_uniqueness_aborts() -> None:
    # At the centre side of a circle, beyond it by (1 + K_φ²K²)/K, D of eq. (8) vanishes.
    geometry = RobotGeometry()
    radius = 0.5
    c = geometry.counts_per_rad
    n = 200
    samples = segment_samples(geometry, [("line", 0.01, 2)])[:1]
    for k in range(1, n + 1):
        turn = math.pi * k / n
        samples.append(samples[0].__class__(
            0.05 * k,
            round((radius + geometry.half_track) * turn / geometry.wheel_radius * c),
            round((radius - geometry.half_track) * turn / geometry.wheel_radius * c),
        ))
    path = build_path(samples, geometry)
    wide = dataclasses.replace(
        CONFIG, limits=Limits(e_x_max=5, e_y_max=5, e_phi_max=3), gains=Gains(k_phi=0.6)
    )
    k = 1 / radius  # the centre lies e_y = 1/K to the left of every point of the circle
    start = offset_pose(path.end_pose, (0.0, (1 + wide.gains.k_phi**2 * k**2) / k, 0.0))
    recovery = Recovery(path, PathFollower(wide.gains), wide)
    out = recovery.step(0.0, start)
    assert out.abort is not None and "uniqueness" in out.abort


def test_limit_breach_names_the_error() -> None:
    assert StepResult._fields[:6] == ("r", "r_dot", "e_x", "e_y", "e_phi", "d_q")
    fields = dict.fromkeys(StepResult._fields, 0.0)
    ok = StepResult(**fields)  # type: ignore[arg-type]
    assert limit_breach(ok, CONFIG) is None
    assert "e_phi" in (limit_breach(ok._replace(e_phi=-0.3), CONFIG) or "")
    assert "e_x" in (limit_breach(ok._replace(e_x=0.2), CONFIG) or "")


@pytest.mark.slow
def test_a_peer_reaching_the_end_of_the_path_completes() -> None:
    # pure pursuit reports Status.END at its goal: that is arrival, not a failure
    geometry = RobotGeometry()
    path = build_path(segment_samples(geometry, [("line", 2.0, 200)]), geometry)
    recovery = Recovery(path, PurePursuit(PursuitParams()), CONFIG)
    outputs, q = drive(recovery, path.end_pose)
    assert events(outputs)[-1] == "end"
    assert outputs[-1].abort is None
    assert math.hypot(q[0], q[1]) < 0.1


@pytest.mark.slow
def test_peers_are_judged_by_the_projection_not_their_own_reference(
    three_pieces: PathModel,
) -> None:
    # on the turn on the spot pure pursuit's nearest-XY point has an arbitrary heading; the
    # supervisor measures the peer by the minimal-distance projection (7), where e_φ ≈ 0
    recovery = Recovery(three_pieces, PurePursuit(PursuitParams()), CONFIG)
    outputs, _ = drive(recovery, three_pieces.end_pose)
    spin = [o.state for o in outputs if o.state is not None and o.state.piece == 1]
    assert spin, "pure pursuit never reached the turn"
    assert max(abs(s.e_phi) for s in spin) < 0.05
    assert "jump" in events(outputs)


def test_non_finite_errors_trip_the_guard() -> None:
    fields = dict.fromkeys(StepResult._fields, 0.0)
    ok = StepResult(**fields)  # type: ignore[arg-type]
    for name in ("e_x", "e_y", "e_phi", "d_q", "nu", "omega"):
        reason = limit_breach(ok._replace(**{name: math.nan}), CONFIG)
        assert reason is not None and "non-finite" in reason, name


def test_the_logged_end_state_shows_the_zero_sent(three_pieces: PathModel) -> None:
    recovery = Recovery(three_pieces, PathFollower(CONFIG.gains), CONFIG)
    outputs, _ = drive(recovery, three_pieces.end_pose)
    final = outputs[-1].state
    assert final is not None and outputs[-1].done
    assert (final.nu, final.omega, final.wheel_right, final.wheel_left) == (0, 0, 0, 0)
    assert any(o.state is not None and o.state.wheel_right != 0 for o in outputs[:-1])


def test_a_blocked_chair_aborts_after_the_stall_time(three_pieces: PathModel) -> None:
    # the wheels are commanded but the chair does not move (against an obstacle)
    recovery = Recovery(three_pieces, PathFollower(CONFIG.gains), CONFIG)
    q = three_pieces.end_pose
    t, out = 0.0, recovery.step(0.0, q)
    while not out.done and t < 60.0:
        t += 0.01
        out = recovery.step(t, q)
    assert out.abort is not None and "no progress" in out.abort
    assert t == pytest.approx(TUNING.stall_time, abs=0.05)
    assert (out.wheel_right, out.wheel_left) == (0.0, 0.0)


def test_a_chair_that_does_not_slow_down_stops_past_the_fixed_point() -> None:
    # the motors ignore the ramp: the chair rolls on at 0.3 m/s (above jump_speed) along a
    # 1 m line and past its start; it is never slow enough to arrive, and passing the point
    # counts as progress, so only the overshoot guard stops it
    geo = CONFIG.geometry
    line = build_path(segment_samples(geo, [("line", 1.0, 40)], dt=0.1), geo)
    recovery = Recovery(line, PathFollower(CONFIG.gains), CONFIG)
    x, y, phi = line.end_pose
    out, t = recovery.step(0.0, (x, y, phi)), 0.0
    while not out.done and t < 30.0:
        t += 0.01
        back = 0.3 * t  # metres rolled towards (and past) the start
        out = recovery.step(t, (x - back * math.cos(phi), y - back * math.sin(phi), phi))
    assert out.abort is not None and "past the fixed point of piece 0" in out.abort, out.abort
    assert 0.3 * t == pytest.approx(line.length + CONFIG.limits.e_x_max, abs=0.01)
    assert (out.wheel_right, out.wheel_left) == (0.0, 0.0)


def test_k_mov_min_must_be_below_the_jump_speed() -> None:
    with pytest.raises(ConfigError, match=r"k_mov_min = 0\.12 m/s must be below"):
        RecoveryTuning(k_mov_min=0.12)
    assert RecoveryTuning(k_mov_min=0.12, jump_speed=0.2).k_mov_min == 0.12


# -- the same formulas over arrays (the batch engine) --------------------------------------------


def test_ramps_verdicts_and_limits_over_arrays_equal_them_per_trial() -> None:
    rng = np.random.default_rng(5)
    n = 500
    tuning = RecoveryTuning(ramp_up_time=0.5)
    remaining = rng.uniform(-0.1, 0.6, n)
    elapsed = rng.uniform(-0.1, 2.0, n)
    k_nom = rng.uniform(0.01, 0.6, n)
    errors = rng.normal(0.0, [0.06, 0.06, 0.15, 0.2, 0.3, 1.0], (n, 6))
    errors[:5, 1] = np.nan
    status = rng.integers(0, 5, n)
    stalled = rng.uniform(0.0, 12.0, n)
    speed = rng.uniform(0.0, 0.2, n)
    coast = rng.uniform(0.0, 0.02, n)
    mismatched = rng.uniform(0.0, 1.0, n) < 0.1
    leaving = rng.uniform(0.0, 1.0, n) < 0.1
    limits = Limits()
    k_mov = k_mov_at(remaining, elapsed, k_nom, tuning)
    breach = breached(*errors.T, limits, 0.25)
    code = verdict(status, breach, stalled, remaining, speed, tuning, 0.05, coast, mismatched,
                   outside=leaving)
    best, since = progress_mark(np.full(n, 0.3), np.zeros(n), 1.0, remaining)
    for i in range(n):
        assert k_mov[i] == k_mov_at(float(remaining[i]), float(elapsed[i]), float(k_nom[i]),
                                    tuning)
        one = breached(*map(float, errors[i]), limits, 0.25)
        assert bool(breach[i]) == one
        assert code[i] == verdict(int(status[i]), one, float(stalled[i]), float(remaining[i]),
                                  float(speed[i]), tuning, 0.05, float(coast[i]),
                                  bool(mismatched[i]), outside=bool(leaving[i]))
        assert (best[i], since[i]) == progress_mark(0.3, 0.0, 1.0, float(remaining[i]))
    assert set(np.unique(code)) == {int(v) for v in Verdict}


def test_the_end_tolerance_is_half_the_next_steps_travel_within_rest_distance() -> None:
    """At 0.05 m/s and 10 ms the next step brings the chair 0.5 mm nearer: its zero command
    goes once the predicted rest is within 0.25 mm; fast, within ``rest_distance``; at the
    first step (speed unknown: inf), within ``rest_distance``."""
    assert_allclose(end_tolerance(0.003, 0.05, 0.01), 0.00025)
    assert end_tolerance(0.003, 1.0, 0.01) == 0.003
    assert end_tolerance(0.003, math.inf, 0.01) == 0.003
    assert_allclose(end_tolerance(np.array([0.003, 0.003]), np.array([0.05, 1.0]), 0.01),
                    [0.00025, 0.003])
