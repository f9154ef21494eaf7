"""Trial set-up (``sirius_cli.trial``): where a simulated replay's chair truly starts.

A recording of the simulated chair stores the chair's true end pose (``sim_end_pose``): the
recording's odometry only estimates it, and on a chair whose wheels differ the estimate
drifts. A simulated replay must start the chair where it truly stands — as a real chair is
where it stopped — while its odometry starts from the recorded end pose.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest
from numpy.testing import assert_allclose

from sirius_cli.config import ChairDynamics, SiriusConfig
from sirius_cli.kinematics import offset_pose
from sirius_cli.recorder import Recorder, record_sim
from sirius_cli.records import REST_COUNTS, SIM_END_POSE
from sirius_cli.trial import (
    LoadedPath,
    TrialLog,
    load_path,
    make_controller,
    plan_trial,
    rest_pose,
    simulate_trial,
    start_poses,
    true_end,
)
from sirius_drivers.chair import ChairParams
from sirius_drivers.script import load_script, parse_script

SHORT_LEFT = 0.99
"""The left wheel's radius, × nominal: odometry drifts about 6 cm per metre of line."""

DRIVE = """
[[segment]]
linear = 0.5
distance = 3.0

[[segment]]
linear = 0.4
angular = 0.4
angle = 0.8

[[segment]]
linear = 0.5
distance = 1.5
"""


@pytest.mark.parametrize(("meta", "expected"), [
    ({SIM_END_POSE: [1.0, -2.0, 0.5]}, (1.0, -2.0, 0.5)),
    ({SIM_END_POSE: [1, 2, 3]}, (1.0, 2.0, 3.0)),
    ({}, None),
    ({SIM_END_POSE: [1.0, 2.0]}, None),
    ({SIM_END_POSE: [1.0, 2.0, math.nan]}, None),
    ({SIM_END_POSE: [1.0, True, 0.0]}, None),
    ({SIM_END_POSE: "1,2,3"}, None),
])
def test_true_end_is_three_finite_numbers_or_none(meta: dict[str, object],
                                                   expected: tuple[float, float, float] | None,
                                                   ) -> None:
    assert true_end(meta) == expected


@pytest.fixture(scope="module")
def uneven(tmp_path_factory: pytest.TempPathFactory) -> tuple[LoadedPath, ChairParams]:
    """A drive recorded on a chair whose left wheel is 1 % small, and that chair."""
    out = tmp_path_factory.mktemp("uneven") / "drive.mcap"
    config = SiriusConfig()
    recorder = Recorder(out, config)
    try:
        record_sim(parse_script(DRIVE, "drive.toml"), recorder, radius_scale_left=SHORT_LEFT)
    finally:
        recorder.close("end of the script")
    chair = dataclasses.replace(ChairParams.from_dynamics(config.chair),
                                radius_scale_left=SHORT_LEFT)
    return load_path(out, config), chair


def test_a_simulated_recording_carries_its_true_end_apart_from_the_odometry(
        uneven: tuple[LoadedPath, ChairParams]) -> None:
    loaded, _ = uneven
    assert loaded.true_end is not None
    drift = math.dist(loaded.true_end[:2], loaded.model.end_pose[:2])
    assert drift > 0.1  # m: the short wheel turns the odometry off the true path


def test_the_chair_starts_at_its_true_end_and_the_odometry_at_the_recorded_one(
        uneven: tuple[LoadedPath, ChairParams]) -> None:
    loaded, chair = uneven
    assert loaded.true_end is not None
    error = (0.01, -0.02, 0.03)
    plan = plan_trial(loaded.model, loaded.config, make_controller("pf", loaded.config.gains),
                      error, chair, true_end=loaded.true_end)
    assert_allclose(plan.chair.pose, offset_pose(loaded.true_end, error))
    assert_allclose(plan.start, offset_pose(loaded.model.end_pose, error))


@pytest.mark.parametrize("from_truth", [True, False])
def test_the_uneven_chair_comes_back_to_where_it_truly_started(
        uneven: tuple[LoadedPath, ChairParams], from_truth: bool) -> None:
    """Retracing the recorded wheel motions cancels the odometry's drift: started at its true
    end, the chair rests at its true start (the origin). Started at the odometry's end
    instead — as before the true end was stored — it rests as far off as the drift."""
    loaded, chair = uneven
    plan = plan_trial(loaded.model, loaded.config, make_controller("pf", loaded.config.gains),
                      chair=chair, true_end=loaded.true_end if from_truth else None)
    outcome = simulate_trial(plan, TrialLog())
    assert outcome.outcome == "completed", outcome.reason
    assert outcome.rest_truth is not None
    off = math.hypot(outcome.rest_truth[0], outcome.rest_truth[1])
    if from_truth:
        assert off < 0.01  # m
    else:
        assert off > 0.1


def test_without_a_true_end_the_chair_starts_at_the_odometry_end(
        uneven: tuple[LoadedPath, ChairParams]) -> None:
    """A real chair's recording, or one made before ``sim_end_pose``: the simulated chair
    starts where the odometry ends."""
    loaded, chair = uneven
    plan = plan_trial(loaded.model, loaded.config, make_controller("pf", loaded.config.gains),
                      (0.0, 0.02, 0.0), chair)
    assert_allclose(plan.chair.pose, plan.start)


# -- the rest: where the odometry starts ----------------------------------------------------------


def last_counts(loaded: LoadedPath) -> tuple[int, int]:
    """The counts at the last sample of the path's last piece (where its end pose is)."""
    last = loaded.model.pieces[-1].last_sample
    return int(loaded.model.samples.n_right[last]), int(loaded.model.samples.n_left[last])


def test_the_rest_pose_is_the_end_pose_moved_on_by_the_creep(
        uneven: tuple[LoadedPath, ChairParams]) -> None:
    """Both wheels on by n counts: the odometry moves n / c · R along the end heading; the
    right wheel alone: a pivot about the left wheel, by R n / (2 d c)."""
    loaded, _ = uneven
    right, left = last_counts(loaded)
    g, (x, y, phi) = loaded.model.geometry, loaded.model.end_pose
    n = 40
    ahead = rest_pose(loaded.model, {REST_COUNTS: [right + n, left + n]})
    assert ahead is not None
    step = n / g.counts_per_rad * g.wheel_radius
    assert_allclose(ahead, (x + step * math.cos(phi), y + step * math.sin(phi), phi), atol=1e-12)
    pivot = rest_pose(loaded.model, {REST_COUNTS: [right + n, left]})
    assert pivot is not None
    assert_allclose(pivot[2] - phi, step / (2.0 * g.half_track), rtol=1e-12)
    assert rest_pose(loaded.model, {REST_COUNTS: [right, left]}) == loaded.model.end_pose


@pytest.mark.parametrize("value", [None, [1, 2, 3], [1.0, 2.0], [True, 0], "1,2"])
def test_a_rest_that_is_not_two_integers_is_none(
        uneven: tuple[LoadedPath, ChairParams], value: object) -> None:
    loaded, _ = uneven
    meta = {} if value is None else {REST_COUNTS: value}
    assert rest_pose(loaded.model, meta) is None


def test_a_rest_the_recorder_would_have_kept_as_a_sample_is_none(
        uneven: tuple[LoadedPath, ChairParams]) -> None:
    """(ΔN_R)² + (ΔN_L)² ≥ Δ_max from the last sample: another recording's counts."""
    loaded, _ = uneven
    right, left = (int(loaded.model.samples.n_right[-1]), int(loaded.model.samples.n_left[-1]))
    delta_max = loaded.recording.meta["decimation"]["delta_max"]  # type: ignore[index]
    reach = math.isqrt(int(delta_max) - 1) + 1  # the least count with reach² ≥ Δ_max
    meta = dict(loaded.recording.meta)
    assert rest_pose(loaded.model, meta | {REST_COUNTS: [right + reach - 1, left]}) is not None
    assert rest_pose(loaded.model, meta | {REST_COUNTS: [right + reach, left]}) is None


def test_the_odometry_starts_at_the_rest_pose(uneven: tuple[LoadedPath, ChairParams]) -> None:
    loaded, _ = uneven
    rest = (0.1, 0.2, 0.3)
    start, chair_start = start_poses(loaded.model, (0.01, 0.0, 0.0), None, rest)
    assert_allclose(start, offset_pose(rest, (0.01, 0.0, 0.0)))
    assert chair_start == start


UNEVEN_LAGS = {"motor_tau": 0.374, "motor_tau_left": 0.411, "delay": 0.044,
               "max_wheel_accel": 20.9}
"""A chair whose left motor lags 10 % more than its right (random chair 8 of seed 2026 in
``benchmarks/unseen_chairs.py``): braking into its stop, it turns by about 1 mrad after the
recording's last sample."""
CORRIDOR = Path(__file__).resolve().parents[1] / "sample_logs" / "corridor.toml"


@pytest.mark.slow
def test_from_its_rest_the_uneven_chair_comes_back_to_its_start(tmp_path: Path) -> None:
    """15 m of corridor: started from the last sample's pose, the heading the creep turned
    takes the chair 1.2 cm off its start; from the rest pose, 0.2 cm."""
    table = ChairDynamics(motor_lag=0.374, motor_lag_left=0.411, delay=0.044,
                          max_wheel_accel=20.9)
    config = dataclasses.replace(SiriusConfig(), chair=table)
    with Recorder(tmp_path / "corridor.mcap", config) as recorder:
        record_sim(load_script(CORRIDOR), recorder, seed=3, **UNEVEN_LAGS)
    loaded = load_path(tmp_path / "corridor.mcap", config)
    assert loaded.rest is not None and loaded.rest != loaded.model.end_pose
    off = []
    for rest in (loaded.rest, None):
        plan = plan_trial(loaded.model, loaded.config,
                          make_controller("pf", loaded.config.gains),
                          chair=ChairParams.from_dynamics(table), true_end=loaded.true_end,
                          rest=rest)
        outcome = simulate_trial(plan, TrialLog())
        assert outcome.outcome == "completed", outcome.reason
        assert outcome.rest_truth is not None
        off.append(math.hypot(outcome.rest_truth[0], outcome.rest_truth[1]))
    assert off[0] < 0.004
    assert off[1] > 0.008
