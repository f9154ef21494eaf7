"""The recovery engine on chairs that lag, wait and cannot accelerate at will (issue 15).

Each test replays a real recording (made by ``sirius record``'s recorder on the simulated
chair) on a simulated chair with a motor lag, a command delay and an acceleration limit,
through the same engine ``sirius replay`` and ``sirius batch`` run, and compares the
recovery with the chair model (the ``[chair]`` table) against the kinematic one.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from sirius_cli.batch import (
    TrialLog,
    evaluate,
    load_path,
    plan_trial,
    simulate_trial,
)
from sirius_cli.config import ChairDynamics, RecoveryTuning, SiriusConfig
from sirius_cli.control import PathFollower
from sirius_cli.engine import COMPLETED, PaperFollower, RecoveryEngine
from sirius_cli.recorder import Recorder, record_sim
from sirius_cli.replay import ReplayOutcome
from sirius_cli.scenarios import Scenario
from sirius_drivers.chair import ChairParams
from sirius_drivers.script import load_script

STRESS = Path(__file__).resolve().parents[1] / "sample_logs" / "stress"
LAGGING = ChairDynamics(motor_lag=0.25, delay=0.03, max_wheel_accel=2.5)
"""An ordinary powered wheelchair with a person in it (issue 15)."""
KINEMATIC = ChairDynamics(motor_lag=0.0, delay=0.0, max_wheel_accel=1e4, max_wheel_speed=200)
"""The model of a chair that obeys at once: no inner loop, no plan (the recovery of old)."""
UNGUARDED = RecoveryTuning(mismatch_time=60.0)
"""Without the model-mismatch guard, as the recovery of old (a kinematic model is a wrong
``[chair]`` for a lagging chair, which the guard rightly stops)."""


def record(script: str, folder: Path, chair: ChairDynamics = LAGGING) -> Path:
    """Drive a stress script on the simulated ``chair`` and record it as ``sirius record``."""
    path = folder / f"{script}.mcap"
    params = ChairParams.from_dynamics(chair)
    with Recorder(path, replace(SiriusConfig(), chair=chair)) as recorder:
        record_sim(load_script(STRESS / f"{script}.toml"), recorder, seed=1,
                   motor_tau=params.motor_tau, delay=params.delay,
                   max_wheel_accel=params.max_wheel_accel)
    return path


@pytest.fixture(scope="module")
def arc(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Half a turn on a 5 cm radius, recorded on the lagging chair."""
    return record("arc_r5_left", tmp_path_factory.mktemp("engine"))


@pytest.fixture(scope="module")
def turns(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Out, half a turn on the spot, back alongside: three pieces, two jumps."""
    return record("line_spin_line", tmp_path_factory.mktemp("engine"))


def recover(path: Path, model: ChairDynamics, chair: ChairParams | None = None,
            tuning: RecoveryTuning | None = None) -> tuple[ReplayOutcome, TrialLog]:
    """One replay of ``path`` on the lagging simulated chair (or ``chair``) with ``model``."""
    config = replace(SiriusConfig(), chair=model, recovery=tuning or RecoveryTuning())
    loaded = load_path(path, config)
    plan = plan_trial(loaded.model, loaded.config, PathFollower(loaded.config.gains),
                      chair=chair or ChairParams.from_dynamics(LAGGING), seed=2)
    log = TrialLog()
    return simulate_trial(plan, log), log


def max_e_y(log: TrialLog) -> float:
    return max(abs(s.e_y) for s in log.states)


def rest_distance(log: TrialLog) -> float:
    """Where the chair came to rest (the run's last true pose) from the start, m."""
    return float(np.hypot(log.truth[-1].x, log.truth[-1].y))


def test_the_inner_loop_keeps_a_lagging_chair_on_a_tight_arc(arc: Path) -> None:
    modelled, with_model = recover(arc, LAGGING)
    kinematic, without = recover(arc, KINEMATIC, tuning=UNGUARDED)
    assert modelled.outcome == kinematic.outcome == COMPLETED
    assert max_e_y(with_model) < 0.005
    assert max_e_y(without) > 3 * max_e_y(with_model)


def test_a_lagging_chair_comes_to_rest_on_the_start(turns: Path) -> None:
    outcome, log = recover(turns, LAGGING)
    assert outcome.outcome == COMPLETED and outcome.jumps == 2 and outcome.rested
    assert rest_distance(log) < 0.01
    _, old = recover(turns, KINEMATIC, tuning=UNGUARDED)
    assert rest_distance(old) > rest_distance(log) + 0.005  # it coasted past before


def test_the_commands_lead_the_law_and_never_ask_past_the_limits(arc: Path) -> None:
    _, log = recover(arc, LAGGING)
    law = np.array([[s.wheel_right, s.wheel_left] for s in log.states])
    sent = np.array([[s.command_right, s.command_left] for s in log.states])
    lead = np.abs(sent - law)
    assert lead.max() > 0.01  # the inner loop acts
    cap = LAGGING.max_wheel_accel * (LAGGING.motor_lag + LAGGING.delay)
    assert lead.max() <= cap + 1e-9
    assert np.abs(sent).max() <= LAGGING.max_wheel_speed + 1e-9


def test_a_kinematic_model_sends_the_laws_speeds_exactly(arc: Path) -> None:
    _, log = recover(arc, ChairDynamics(motor_lag=0.0, delay=0.0))
    for s in log.states:
        assert (s.command_right, s.command_left) == (s.wheel_right, s.wheel_left)


def test_a_blocked_wheel_aborts_on_the_model_mismatch(turns: Path) -> None:
    blocked = ChairParams.from_dynamics(LAGGING, max_wheel_accel_left=1e-6)
    outcome, _ = recover(turns, LAGGING, blocked)
    assert outcome.outcome == "aborted"
    assert "the left wheel turns at" in outcome.reason and "chair model" in outcome.reason
    # without the guard the same chair is caught later, by an error limit (or not at all)
    patient = RecoveryTuning(mismatch_time=60.0)
    late, _ = recover(turns, LAGGING, blocked, patient)
    assert "chair model" not in late.reason
    assert late.duration > outcome.duration


def test_a_wrong_chair_table_aborts_on_the_model_mismatch(turns: Path) -> None:
    weak = ChairParams.from_dynamics(LAGGING, max_wheel_accel=0.3)  # not the table's 2.5
    outcome, _ = recover(turns, LAGGING, weak)
    assert outcome.outcome == "aborted" and "chair model" in outcome.reason


def test_a_kinematic_table_for_a_lagging_chair_is_a_mismatch(turns: Path) -> None:
    outcome, _ = recover(turns, KINEMATIC)
    assert outcome.outcome == "aborted" and "chair model" in outcome.reason


def test_a_model_half_or_one_and_a_half_the_chair_still_recovers(turns: Path) -> None:
    for scale in (0.5, 1.5):
        model = ChairDynamics(motor_lag=LAGGING.motor_lag * scale, delay=LAGGING.delay * scale,
                              max_wheel_accel=LAGGING.max_wheel_accel * scale)
        outcome, log = recover(turns, model)
        assert outcome.outcome == COMPLETED, (scale, outcome.reason)
        assert max_e_y(log) < 0.03 and rest_distance(log) < 0.03


def test_batch_reports_the_same_rest_as_the_replay_loop(turns: Path) -> None:
    scenario = Scenario("lag", axes=(("chair.motor_tau", (0.25,)), ("chair.delay", (0.03,)),
                                     ("chair.max_wheel_accel", (2.5,))), seeds=(2,))
    config = replace(SiriusConfig(), chair=LAGGING)
    fleet = evaluate([turns], [scenario], controllers=("pf",), config=config)
    loop = evaluate([turns], [scenario], controllers=("pf",), config=config, engine="loop")
    assert fleet[0].end_distance_true == pytest.approx(loop[0].end_distance_true, abs=1e-9)
    assert fleet[0].end_distance_true < 0.01


def test_the_plan_never_asks_the_wheels_for_more_than_their_share(turns: Path) -> None:
    config = replace(SiriusConfig(), chair=LAGGING)
    loaded = load_path(turns, config)
    engine = RecoveryEngine(loaded.model, [loaded.config], PaperFollower())
    k = engine.tables.plans[0]
    assert k.max() <= config.gains.k_mov + 1e-12
    assert k.min() >= config.recovery.k_mov_min - 1e-12
