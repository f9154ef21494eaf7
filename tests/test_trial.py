"""Trial set-up (``sirius_cli.trial``): where a simulated replay's chair truly starts.

A recording of the simulated chair stores the chair's true end pose (``sim_end_pose``): the
recording's odometry only estimates it, and on a chair whose wheels differ the estimate
drifts. A simulated replay must start the chair where it truly stands — as a real chair is
where it stopped — while its odometry starts from the recorded end pose.
"""

from __future__ import annotations

import dataclasses
import math

import pytest
from numpy.testing import assert_allclose

from sirius_cli.config import SiriusConfig
from sirius_cli.kinematics import offset_pose
from sirius_cli.recorder import Recorder, record_sim
from sirius_cli.records import SIM_END_POSE
from sirius_cli.trial import (
    LoadedPath,
    TrialLog,
    load_path,
    make_controller,
    plan_trial,
    simulate_trial,
    true_end,
)
from sirius_drivers.chair import ChairParams
from sirius_drivers.script import parse_script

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
