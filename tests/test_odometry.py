"""Odometry against exact kinematics: lines, circles, spins, and step-size independence."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from sirius_cli.config import RobotGeometry
from sirius_cli.kinematics import wrap_angle
from sirius_cli.odometry import SPEED_WINDOW, Odometer, odometry_step, windowed_speeds

GEOMETRY = RobotGeometry()
C = GEOMETRY.counts_per_rad
R, D = GEOMETRY.wheel_radius, GEOMETRY.half_track


def test_straight_counts() -> None:
    counts = 2.0 / R * C  # two metres
    assert_allclose(odometry_step((0, 0, 0), counts, counts, GEOMETRY), (2.0, 0.0, 0.0))


def test_spin_in_place() -> None:
    counts = D * math.pi / R * C
    x, y, phi = odometry_step((1.0, 2.0, 0.0), counts, -counts, GEOMETRY)
    assert_allclose((x, y, phi), (1.0, 2.0, math.pi), atol=1e-12)


def test_quarter_circle_in_one_step_is_exact() -> None:
    radius, turn = 0.5, math.pi / 2
    pose = odometry_step(
        (0.0, 0.0, 0.0), (radius + D) * turn / R * C, (radius - D) * turn / R * C, GEOMETRY
    )
    assert_allclose(pose, (0.5, 0.5, math.pi / 2), atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(st.floats(-3, 3), st.floats(-3, 3), st.integers(1, 50))
def test_splitting_a_constant_arc_changes_nothing(right_m: float, left_m: float, k: int) -> None:
    total_r, total_l = right_m / R * C, left_m / R * C
    whole = odometry_step((0.0, 0.0, 0.0), total_r, total_l, GEOMETRY)
    pose = (0.0, 0.0, 0.0)
    for _ in range(k):
        pose = odometry_step(pose, total_r / k, total_l / k, GEOMETRY)
    assert_allclose(pose, whole, atol=1e-9)


def test_odometer_tracks_counts() -> None:
    odo = Odometer(GEOMETRY, (0.0, 0.0, 0.0), 100, -100)
    odo.update(100 + int(C), -100 + int(C))
    assert odo.n_right == 100 + int(C)
    assert_allclose(odo.pose[0], int(C) * R / C, rtol=1e-12)


@settings(max_examples=50)
@given(st.lists(st.tuples(st.floats(-30.0, 30.0), st.floats(-3.0, 3.0), st.floats(-3.0, 3.0),
                          st.integers(-3000, 3000), st.integers(-3000, 3000)),
                min_size=1, max_size=30))
def test_odometry_and_angles_over_arrays_equal_them_per_chair(
    cases: list[tuple[float, float, float, int, int]],
) -> None:
    """odometry_step and wrap_angle take arrays (the batch engine) with the same results."""
    geometry = RobotGeometry()
    a = np.array(cases, dtype=np.float64)
    x, y, phi = odometry_step((a[:, 1], a[:, 2], a[:, 0]), a[:, 3], a[:, 4], geometry)
    wrapped = wrap_angle(a[:, 0])
    for i, (angle, px, py, dr, dl) in enumerate(cases):
        assert (x[i], y[i], phi[i]) == odometry_step((px, py, angle), dr, dl, geometry)
        assert wrapped[i] == wrap_angle(angle)
        assert -math.pi < wrapped[i] <= math.pi


@given(st.one_of(st.floats(-1e4, 1e4), st.sampled_from([math.pi, -math.pi, 3 * math.pi, 0.0])))
def test_wrap_angle_is_the_ieee_remainder_into_the_half_open_interval(angle: float) -> None:
    """(−π, π], and within rounding of math.remainder (the definition it replaced)."""
    wrapped = wrap_angle(angle)
    reference = math.remainder(angle, 2.0 * math.pi)
    reference = math.pi if reference == -math.pi else reference
    assert -math.pi < wrapped <= math.pi
    gap = abs(wrapped - reference)
    assert min(gap, abs(gap - 2.0 * math.pi)) <= 1e-15 * max(1.0, abs(angle))
    if -math.pi < angle <= math.pi:
        assert wrapped == angle


def test_regular_frames_give_each_intervals_own_speed() -> None:
    t = np.arange(50) * 0.01
    theta = np.cumsum(np.random.default_rng(1).uniform(-0.05, 0.05, 50))
    assert_allclose(windowed_speeds(t, theta), np.abs(np.diff(theta)) / np.diff(t))


def test_a_burst_is_measured_over_the_window() -> None:
    # frame 2, taken at 0.02 s, came late, with frame 3 (a stalled adapter's catch-up)
    t = np.array([0.0, 0.01, 0.03, 0.03, 0.04])
    theta = np.array([0.0, 0.02, 0.04, 0.06, 0.08])  # 2 rad/s throughout
    assert_allclose(windowed_speeds(t, theta), [2.0, 1.0, 2.0, 2.0])  # never a zero gap


def test_a_piece_that_starts_with_a_burst_has_no_speed_there() -> None:
    t = np.array([0.0, 0.0, 0.01 + SPEED_WINDOW])
    speeds = windowed_speeds(t, np.array([0.0, 1.0, 1.03]))
    assert math.isnan(speeds[0])
    assert_allclose(speeds[1], 0.03 / (0.01 + SPEED_WINDOW))
