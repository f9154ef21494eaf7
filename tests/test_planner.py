"""The K_mov plan (issue 15) and its hold over the braking creep of a fixed point (issue 19)."""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.testing import assert_allclose

from sirius_cli.bound import CheckSettings
from sirius_cli.config import SiriusConfig
from sirius_cli.engine import PaperFollower, RecoveryEngine
from sirius_cli.path import build_path
from sirius_cli.planner import PlanLimits, braking_creep, plan_speeds, wheel_rates
from sirius_cli.records import EncoderSample

CONFIG = SiriusConfig()
LIMITS = PlanLimits.of(CONFIG)


def straight(length: float, n: int = 2001) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """Travel grid (m) and wheel rates of a straight line."""
    s = np.linspace(0.0, length, n)
    return s, wheel_rates(np.ones(n), np.zeros(n), LIMITS)


def test_braking_creep_is_the_coast_at_jump_speed() -> None:
    """v_j (τ_m + d): the [chair] table's lag and delay, at the recovery's jump speed — where
    its acceleration limit does not bind; longer on a chair too weak to brake within it."""
    assert_allclose(braking_creep(CONFIG), 0.1 * (0.2 + 0.03), rtol=1e-4)
    slow = CONFIG.with_overrides({"chair.motor_lag": 0.4, "recovery.jump_speed": 0.2})
    assert_allclose(braking_creep(slow), 0.2 * 0.43, rtol=1e-4)
    weak = CONFIG.with_overrides({"chair.motor_lag": 0.1, "chair.max_wheel_accel": 1.5})
    decel = 1.5 * CONFIG.geometry.wheel_radius  # m/s², the wheel's limit at the rim
    bound = decel * 0.1
    expected = 0.1 * 0.03 + (0.1**2 - bound**2) / (2 * decel) + bound * 0.1
    assert_allclose(braking_creep(weak), expected)
    assert braking_creep(weak) > 1.8 * 0.1 * (0.1 + 0.03)
    uneven = weak.with_overrides({"chair.motor_lag": 0.3, "chair.motor_lag_left": 0.1,
                                  "chair.max_wheel_accel": 4.0, "chair.max_wheel_accel_left": 1.5})
    worse = weak.with_overrides({"chair.motor_lag": 0.3})  # the slower lag, the weaker limit
    assert_allclose(braking_creep(uneven), braking_creep(worse))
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
