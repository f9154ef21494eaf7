"""The K_mov plan (issue 15) and its hold over the braking creep of a fixed point (issue 19)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.testing import assert_allclose

from sirius_cli.bound import CheckSettings
from sirius_cli.config import SiriusConfig
from sirius_cli.engine import PaperFollower, RecoveryEngine
from sirius_cli.path import build_path
from sirius_cli.planner import (
    PlanLimits,
    braking_creep,
    curl_creep,
    motion_coast,
    plan_speeds,
    wheel_rates,
)
from sirius_cli.records import EncoderSample

CONFIG = SiriusConfig()
LIMITS = PlanLimits.of(CONFIG)


def straight(length: float, n: int = 2001) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """Travel grid (m) and wheel rates of a straight line."""
    s = np.linspace(0.0, length, n)
    return s, wheel_rates(np.ones(n), np.zeros(n), LIMITS)


def test_braking_creep_is_the_coast_at_jump_speed() -> None:
    """v_j (τ_m + d) where the acceleration limit does not bind: the coast is then linear in
    the speed, and a motion of v_j brakes over the same distance however the wheels share
    it; longer on a chair too weak to brake within its lag."""
    lagging = CONFIG.with_overrides({"chair.max_wheel_accel": 1000.0})
    assert_allclose(braking_creep(lagging), 0.1 * (0.2 + 0.03), rtol=1e-4)
    slow = lagging.with_overrides({"chair.motor_lag": 0.4, "recovery.jump_speed": 0.2})
    assert_allclose(braking_creep(slow), 0.2 * 0.43, rtol=1e-4)
    weak = CONFIG.with_overrides({"chair.motor_lag": 0.1, "chair.max_wheel_accel": 1.5})
    decel = 1.5 * CONFIG.geometry.wheel_radius  # m/s², the wheel's limit at the rim
    bound = decel * 0.1
    expected = 0.1 * 0.03 + (0.1**2 - bound**2) / (2 * decel) + bound * 0.1
    assert_allclose(motion_coast(0.1, weak, 0.03), expected)  # straight
    assert braking_creep(weak) >= expected > 1.8 * 0.1 * (0.1 + 0.03)


def test_a_creep_shared_on_a_pivot_brakes_longer_at_the_acceleration_limit() -> None:
    """Without lag or delay a wheel at rim speed v brakes over v²/2A: straight that is
    v_j²/2A; on a pivot a motion of v_j is one wheel at v_j / c (c = ½√(1 + (b_φ/d)²), the
    motion of a unit rim speed), which brakes over v_j²/(2A c) — the longest share but for
    the 1 % that a slightly backward inner wheel adds."""
    kinematic = CONFIG.with_overrides({"chair.motor_lag": 0.0, "chair.delay": 0.0})
    g, b_phi = CONFIG.geometry, CONFIG.gains.b_phi
    decel = CONFIG.chair.max_wheel_accel * g.wheel_radius
    c = 0.5 * math.hypot(1.0, b_phi / g.half_track)
    pivot = 0.1**2 / (2.0 * decel * c)
    assert_allclose(motion_coast(0.1, kinematic, 0.0), 0.1**2 / (2.0 * decel))
    assert pivot <= curl_creep(0.1, kinematic) <= 1.02 * pivot
    assert braking_creep(kinematic) == curl_creep(0.1, kinematic)
    assert braking_creep(CONFIG) == max(motion_coast(0.1, CONFIG, 0.03), curl_creep(0.1, CONFIG))


def test_each_wheel_brakes_with_its_own_drive_no_longer_than_the_weaker() -> None:
    weak = CONFIG.with_overrides({"chair.motor_lag": 0.1, "chair.max_wheel_accel": 1.5})
    uneven = weak.with_overrides({"chair.motor_lag": 0.3, "chair.motor_lag_left": 0.1,
                                  "chair.max_wheel_accel": 4.0, "chair.max_wheel_accel_left": 1.5})
    worse = weak.with_overrides({"chair.motor_lag": 0.3})  # the slower lag, the weaker limit
    assert curl_creep(0.1, uneven) <= curl_creep(0.1, worse)
    assert braking_creep(uneven) >= motion_coast(0.1, worse, 0.03)  # the straight bound
    assert braking_creep(uneven) > braking_creep(weak)
    assert (LIMITS.start_hold, LIMITS.hold_speed) == (braking_creep(CONFIG), 0.1)
    assert CheckSettings.from_config(CONFIG).neighbourhood_end == LIMITS.start_hold


def test_plan_holds_the_motion_below_jump_speed_over_the_creep() -> None:
    """The guard: without the hold the wheel-acceleration limit alone lets K_mov pass
    jump_speed after 15 mm, inside the 23 mm that check waives on the braking side."""
    s, rates = straight(1.0)
    held = plan_speeds(s, rates, LIMITS)
    inside = s <= LIMITS.start_hold
    assert np.max(held[inside]) <= LIMITS.hold_speed + 1e-12
    assert held[np.searchsorted(s, 2.0 * LIMITS.start_hold)] > LIMITS.hold_speed
    free = plan_speeds(s, rates, dataclasses.replace(LIMITS, start_hold=0.0))
    assert np.max(free[inside]) > LIMITS.hold_speed
    assert np.all(held <= free + 1e-12)  # the hold only ever lowers the motion
    assert_allclose(held[-1], LIMITS.k_mov_min)


def test_plan_without_hold_is_the_plan_of_before() -> None:
    s, rates = straight(0.5)
    plain = dataclasses.replace(LIMITS, start_hold=0.0, hold_speed=float("inf"))
    assert_allclose(plan_speeds(s, rates, plain),
                    plan_speeds(s, rates, dataclasses.replace(plain, hold_speed=10.0)))


def test_engine_legs_leave_their_fixed_points_below_jump_speed() -> None:
    """Every leg of a replay is planned below jump_speed over its first L of motion (the
    neighbourhood check waives), on the engine's own motion tables."""
    step = 2000
    counts = [(i * step, i * step) for i in range(40)]  # a line …
    counts += [counts[-1]] * 3  # … a stop …
    turn = [(counts[-1][0] + i * step, counts[-1][1] - i * step) for i in range(1, 30)]
    samples = [EncoderSample(0.05 * k, r, le, k == 41) for k, (r, le) in enumerate(counts + turn)]
    model = build_path(samples, CONFIG.geometry)
    engine = RecoveryEngine(model, [CONFIG], PaperFollower())
    for leg, piece in enumerate(engine.stack.pieces):
        r = np.linspace(0.0, piece.r_max, 4001)
        travelled = engine.tables.end[leg] - engine.tables.remaining(np.full(r.size, leg), r)
        planned = engine.tables.planned(np.zeros(r.size, dtype=np.intp),
                                        np.full(r.size, leg), r)
        inside = travelled <= LIMITS.start_hold
        assert inside.any() and not inside.all()
        assert np.max(planned[inside]) <= LIMITS.hold_speed + 1e-9
