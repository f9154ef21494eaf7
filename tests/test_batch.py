"""The batch engine: sweeps, determinism across executors, failures as rows, and identity
with ``sirius replay`` on the in-process chair (same seed, same scenario → same trial)."""

from __future__ import annotations

import csv
import json
import math
import threading
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import pytest
from conftest import segment_samples
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from sirius_cli.batch import (
    CONTROLLERS,
    ERROR,
    NO_TRUE_PATH,
    REFUSED,
    PathReference,
    TrialLog,
    TrialResult,
    chunk_size,
    evaluate,
    load_path,
    make_controller,
    parse_controllers,
    plan_trial,
    pool_context,
    pool_size,
    run_log_metrics,
    simulate_trial,
    summarise,
    write_csv,
    write_json,
)
from sirius_cli.commands.replay import ReplayRequest, replay
from sirius_cli.config import RobotGeometry, SiriusConfig
from sirius_cli.control import PathFollower
from sirius_cli.engine import ABORTED, COMPLETED
from sirius_cli.errors import BadInputError
from sirius_cli.logs import RecordingWriter, read_run_log
from sirius_cli.path import build_path
from sirius_cli.records import EncoderSample
from sirius_cli.scenarios import Scenario, ScenarioPoint
from sirius_drivers.chair import ChairParams
from sirius_drivers.codec import ChairCodec

GEOMETRY = RobotGeometry()
LEGS = [("line", 0.6, 40), ("spin", math.pi / 4, 20), ("line", 0.3, 20)]
FAULTS = ChairParams(motor_tau=0.15, slip=6e-4, encoder_noise=2.0, drop_rate=0.05,
                     delay_rate=0.05, delay_max=0.03)
SWEEP = Scenario(
    "sweep",
    axes=(("gains.k_mov", (0.3, 0.4)), ("chair.motor_tau", (0.1, 0.2))),
    initial_errors=((0.0, 0.02, 0.0),),
    seeds=(3, 4, 5),
)


def write_recording(path: Path, samples: list[EncoderSample]) -> Path:
    with RecordingWriter(path, {"geometry": asdict(GEOMETRY)}) as writer:
        for sample in samples:
            writer.add(sample)
    return path


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """0.6 m straight, stop, a 45° turn on the spot, stop, 0.3 m: about 6 s to recover."""
    folder = tmp_path_factory.mktemp("batch")
    return write_recording(folder / "short.mcap", segment_samples(GEOMETRY, LEGS, dt=0.1))


@pytest.fixture(scope="module")
def sweep_rows(recording: Path) -> list[TrialResult]:
    return evaluate([recording], [SWEEP], controllers=CONTROLLERS, workers=1)


@pytest.mark.slow
def test_a_2x2x3_sweep_gives_12_rows_per_controller_with_their_parameters(
    sweep_rows: list[TrialResult], recording: Path
) -> None:
    assert [r.index for r in sweep_rows] == list(range(36))
    for name in CONTROLLERS:
        own = [r for r in sweep_rows if r.controller == name]
        assert len(own) == 12
        got = [(dict(r.settings)["gains.k_mov"], dict(r.settings)["chair.motor_tau"], r.seed)
               for r in own]
        assert got == [(k, tau, s) for k in (0.3, 0.4) for tau in (0.1, 0.2) for s in (3, 4, 5)]
        assert [r.trial for r in own] == list(range(12))
        assert all(r.initial_error == (0.0, 0.02, 0.0) and r.recording == str(recording)
                   for r in own)
    pf = [r for r in sweep_rows if r.controller == "pf"]
    assert all(r.outcome == COMPLETED and r.jumps == 2 for r in pf)
    assert all(0.019 < r.max_e_y < 0.03 and r.steps > 100 for r in pf)  # starts 2 cm off
    # the end comes a coast before the start (odometry at the last step); at rest, nearer
    assert all(r.end_distance_odometry < 0.04 and r.end_distance_true < 0.025
               and r.deviation_reference == NO_TRUE_PATH for r in pf)
    slow, fast = (sorted(r.duration for r in pf if dict(r.settings)["gains.k_mov"] == k)
                  for k in (0.3, 0.4))
    assert min(slow) > max(fast)  # a larger K_mov recovers sooner


@pytest.mark.slow
def test_the_same_seed_gives_the_same_rows(recording: Path,
                                           sweep_rows: list[TrialResult]) -> None:
    again = evaluate([recording], [SWEEP], controllers=CONTROLLERS, workers=1)
    assert [r.to_dict() for r in again] == [r.to_dict() for r in sweep_rows]
    faulty = Scenario("f", (("chair.slip", (6e-4,)),), ((0.0, 0.02, 0.0),), (3, 3, 9))
    a, b, c = evaluate([recording], [faulty], ("pf",))
    assert a.to_dict() | {"trial": 0, "index": 0} == b.to_dict() | {"trial": 0, "index": 0}
    assert a.end_distance_true != c.end_distance_true  # another seed, another slip


@pytest.mark.slow
def test_scenario_files_are_read_with_the_base_seed(recording: Path, tmp_path: Path) -> None:
    spec = tmp_path / "s.toml"
    spec.write_text("[scenario]\ntrials = 2\n[chair]\nslip = 6e-4\n", encoding="utf-8")
    rows = evaluate([recording], [spec], controllers=("pf",), seed=20)
    assert [(r.seed, r.scenario, dict(r.settings)) for r in rows] == [
        (20, "s", {"chair.slip": 6e-4}), (21, "s", {"chair.slip": 6e-4})]


@pytest.mark.slow
def test_workers_and_dask_give_identical_results(recording: Path,
                                                 sweep_rows: list[TrialResult]) -> None:
    small = replace(SWEEP, axes=(SWEEP.axes[0], ("chair.motor_tau", (0.1,))))
    expect = [r.to_dict() | {"index": 0, "trial": 0} for r in sweep_rows
              if dict(r.settings)["chair.motor_tau"] == 0.1]
    two = evaluate([recording], [small], controllers=CONTROLLERS, workers=2)
    done: list[tuple[int, int]] = []
    dask = evaluate([recording], [small], controllers=CONTROLLERS, workers=2,
                    executor="dask", progress=lambda n, total: done.append((n, total)))
    for rows in (two, dask):
        assert [r.index for r in rows] == list(range(18))
        assert [r.to_dict() | {"index": 0, "trial": 0} for r in rows] == expect
    assert done[-1] == (18, 18)


@pytest.mark.slow
def test_dask_on_a_scheduler_address(recording: Path, sweep_rows: list[TrialResult]) -> None:
    distributed = pytest.importorskip("dask.distributed")
    point = replace(SWEEP, axes=(), seeds=(3,))
    local = evaluate([recording], [point], controllers=("pf", "kanayama"))
    with distributed.LocalCluster(n_workers=1, processes=False, dashboard_address=None) as c:
        remote = evaluate([recording], [point], controllers=("pf", "kanayama"),
                          executor="dask", scheduler=c.scheduler_address)
    assert [r.to_dict() for r in remote] == [r.to_dict() for r in local]


@pytest.mark.slow
def test_a_failing_trial_is_a_row_not_the_end_of_the_batch(recording: Path) -> None:
    wild = Scenario("wild", initial_errors=((0.0, 0.02, 0.0), (0.0, 0.5, 0.0)), seeds=(1,))
    ok, huge = evaluate([recording], [wild], controllers=("pf",))
    assert ok.outcome == COMPLETED
    assert huge.outcome == ABORTED and "e_y = +0.500 m left its limit" in huge.reason
    assert huge.steps == 1 and huge.max_e_y == pytest.approx(0.5)
    broken = Scenario("broken", (("chair.max_step", (5.0,)),), seeds=(1,))  # not validated
    (row,) = evaluate([recording], [broken], controllers=("pf",))
    assert row.outcome == ERROR and "ConfigError" in row.reason and "max_step" in row.reason
    assert math.isnan(row.max_e_y)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("chair", "error", "expect"),
    [(FAULTS, (0.01, 0.03, 0.05), COMPLETED),
     (ChairParams(drop_rate=0.97), (0.0, 0.0, 0.0), ABORTED)],  # lost frames: the 200 ms guard
)
def test_batch_equals_sirius_replay_on_the_in_process_chair(
    recording: Path, tmp_path: Path, chair: ChairParams, error: tuple[float, float, float],
    expect: str,
) -> None:
    log = tmp_path / "run.mcap"
    report = replay(ReplayRequest(recording, log, SiriusConfig(), initial_error=error, seed=11,
                                  chair=chair))
    assert report.outcome.outcome == expect and report.simulated
    run = read_run_log(log)
    loaded = load_path(recording, SiriusConfig())
    plan = plan_trial(loaded.model, loaded.config, PathFollower(loaded.config.gains), error,
                      chair, 11)
    mine = TrialLog()
    outcome = simulate_trial(plan, mine)
    assert (outcome.outcome, outcome.reason, outcome.steps) == (
        report.outcome.outcome, report.outcome.reason, report.outcome.steps)
    if expect == ABORTED:
        assert outcome.reason == "no encoder frame for 200 ms"
    assert len(mine.states) == len(run.states) == outcome.steps
    assert_allclose(np.array([astuple(s) for s in mine.states]),
                    np.array([astuple(s) for s in run.states]), rtol=0, atol=1e-9)
    assert_allclose(np.array([astuple(p) for p in mine.truth]),
                    np.array([astuple(p) for p in run.truth]), rtol=0, atol=1e-9)
    assert [(e.kind, e.detail) for e in mine.events] == [(e.kind, e.detail) for e in run.events]
    scenario = Scenario("same", tuple((f"chair.{k}", (v,)) for k, v in asdict(chair).items()),
                        (error,), (11,))
    (row,) = evaluate([recording], [scenario], controllers=("pf",))
    expected = asdict(run_log_metrics(run, loaded.model))
    got = asdict(row.metrics)
    for key, value in expected.items():
        if isinstance(value, float):
            assert got[key] == pytest.approx(value, abs=1e-9, nan_ok=True), key
        else:
            assert got[key] == value, key


def astuple(record: object) -> tuple[float, ...]:
    return tuple(float(getattr(record, name)) for name in record.__slots__)  # type: ignore[attr-defined]


@pytest.mark.slow
def test_kept_logs_hold_the_rows_trials(recording: Path, tmp_path: Path) -> None:
    point = Scenario("k", seeds=(2,), initial_errors=((0.0, 0.01, 0.0),))
    rows = evaluate([recording], [point], controllers=("pf", "kanayama"), keep_logs=tmp_path)
    logs = sorted(tmp_path.glob("*.run.mcap"))
    assert [p.name for p in logs] == ["short.kanayama.00001.run.mcap", "short.pf.00000.run.mcap"]
    model = load_path(recording, SiriusConfig()).model
    for row, path in zip(rows, reversed(logs), strict=True):
        log = read_run_log(path)
        assert log.meta["outcome"] == row.outcome and log.meta["controller"] == row.controller
        assert log.meta["seed"] == 2 and log.meta["source_sha256"]
        assert run_log_metrics(log, model) == row.metrics


@pytest.mark.slow
def test_export_csv_and_json(recording: Path, tmp_path: Path) -> None:
    rows = evaluate([recording], [Scenario("e", (("gains.k_mov", (0.35,)),), seeds=(1,))],
                    controllers=("pf",))
    rows.append(replace(rows[0], index=1, outcome=ERROR, max_e_y=math.nan, settings=()))
    with write_csv(rows, tmp_path / "r.csv").open(encoding="utf-8") as stream:
        table = list(csv.DictReader(stream))
    assert len(table) == 2 and table[0]["controller"] == "pf"
    assert float(table[0]["gains.k_mov"]) == 0.35 and table[1]["gains.k_mov"] == ""
    assert float(table[0]["max_e_y"]) == rows[0].max_e_y  # repr round trip: exact
    data = json.loads((write_json(rows, tmp_path / "r.json")).read_text(encoding="utf-8"))
    assert data[0] == json.loads(json.dumps(rows[0].to_dict()))
    assert data[1]["max_e_y"] is None
    with pytest.raises(BadInputError, match="cannot create the file"):
        write_csv(rows, tmp_path / "missing" / "r.csv")


@pytest.mark.slow
def test_summary_median_and_worst(sweep_rows: list[TrialResult]) -> None:
    summaries = {s.controller: s for s in summarise(sweep_rows)}
    assert list(summaries) == list(CONTROLLERS)
    pf = summaries["pf"]
    values = sorted(r.max_e_y for r in sweep_rows if r.controller == "pf")
    assert pf.trials == 12 and pf.completed == 12
    assert pf.median["max_e_y"] == pytest.approx(0.5 * (values[5] + values[6]))
    assert pf.worst["max_e_y"] == values[-1]
    speeds = [r.mean_speed for r in sweep_rows if r.controller == "pf"]
    assert pf.worst["mean_speed"] == min(speeds)  # slower is worse


def test_path_reference_distances_are_exact_on_a_line() -> None:
    samples = [EncoderSample(0.1 * k, 300 * k, 300 * k) for k in range(20)]
    reference = PathReference.from_model(build_path(samples, GEOMETRY))
    end = reference.points[-1, 0]
    xy = np.array([[0.5 * end, 0.03], [0.2 * end, -0.01], [end + 0.04, 0.03], [-0.03, 0.04]])
    assert_allclose(reference.distances(xy), [0.03, 0.01, 0.05, 0.05], atol=1e-9)
    assert reference.distances(np.zeros((0, 2))).shape == (0,)


def test_controllers_and_bad_input(recording: Path, tmp_path: Path) -> None:
    gains = SiriusConfig().gains
    assert [type(make_controller(n, gains)).__name__ for n in CONTROLLERS] == [
        "PathFollower", "Kanayama", "PurePursuit"]
    assert parse_controllers(" pf,kanayama,pf ") == ("pf", "kanayama")
    for text in ("", "pf,lqr"):
        with pytest.raises(BadInputError):
            parse_controllers(text)
    with pytest.raises(BadInputError, match="unknown controller"):
        evaluate([recording], controllers=("mpc",))
    with pytest.raises(BadInputError, match="--workers"):
        evaluate([recording], workers=0)
    with pytest.raises(BadInputError, match=r"missing\.mcap"):
        evaluate([tmp_path / "missing.mcap"])
    with pytest.raises(BadInputError, match="unknown executor"):
        evaluate([recording], executor="mpi")  # type: ignore[arg-type]


@pytest.mark.slow
def test_a_recording_that_fails_check_needs_force(tmp_path: Path, recording: Path) -> None:
    wiggle = [EncoderSample(0.1 * k, 300 * k + (120 if k % 2 else 0), 300 * k)
              for k in range(30)]  # sharp curvature reversals at every sample
    bad = write_recording(tmp_path / "bad.mcap", wiggle)
    refused, fine = evaluate([bad, recording], controllers=("pf",))
    assert refused.outcome == REFUSED and "fails sirius check" in refused.reason
    assert refused.steps == 0 and math.isnan(refused.max_e_y)
    assert fine.outcome == COMPLETED  # the batch went on
    (summary,) = summarise([refused, fine])
    assert summary.trials == summary.completed == 1  # refused rows are no trials
    (row,) = evaluate([bad], controllers=("pf",), force=True)
    assert row.recording == str(bad) and row.outcome != REFUSED and row.steps > 0


ABRUPT = Path(__file__).resolve().parents[1] / "sample_logs" / "abrupt_turn.mcap"


def test_each_trial_is_checked_with_its_own_configuration() -> None:
    """abrupt_turn breaks the simplified bound of ε = 0.1 m by 8 % and passes with ε = 0.05 m:
    a sweep over ε refuses the one trial and runs the other, as ``sirius replay`` with each
    configuration would — not both by the batch's own ε."""
    sweep = Scenario("eps", (("limits.epsilon", (0.1, 0.05)),), seeds=(1,))
    strict, loose = evaluate([ABRUPT], [sweep], controllers=("pf",))
    assert dict(strict.settings)["limits.epsilon"] == 0.1
    assert strict.outcome == REFUSED and "fails sirius check" in strict.reason
    assert loose.outcome != REFUSED and loose.steps > 0
    base = SiriusConfig().with_overrides({"limits.epsilon": 0.05})
    (again,) = evaluate([ABRUPT], [replace(sweep, axes=(("limits.epsilon", (0.1,)),))],
                        controllers=("pf",), config=base)
    assert again.outcome == REFUSED  # judged with the trial's ε, whatever the batch's


@settings(max_examples=200, deadline=None)
@given(st.floats(-200.0, 200.0), st.floats(-200.0, 200.0))
def test_quantised_commands_equal_the_frame_round_trip(right: float, left: float) -> None:
    codec = CODEC
    assert codec.quantise_command(right, left) == codec.decode_command(
        codec.encode_command(right, left))


CODEC = ChairCodec()


@pytest.mark.slow
def test_points_carry_into_rows(recording: Path) -> None:
    point = ScenarioPoint("one", 0, 7, (0.0, 0.01, 0.0), (("geometry.counts_per_rev", 4096),))
    scenario = Scenario("one", (("geometry.counts_per_rev", (4096,)),), ((0.0, 0.01, 0.0),),
                        (7,))
    assert scenario.points() == (point,)
    (row,) = evaluate([recording], [scenario], controllers=("pf",))
    assert row.outcome == COMPLETED and dict(row.settings) == {"geometry.counts_per_rev": 4096}
    (fine,) = evaluate([recording], [replace(scenario, axes=())], controllers=("pf",))
    assert row.max_e_y != fine.max_e_y  # a coarser encoder changes the trial


@pytest.mark.parametrize(("trials", "workers", "engine", "sizes"), [
    (64, 2, "fleet", [64]),  # small work: one fleet, in this process
    (1000, 2, "fleet", [1000]),
    (2048, 2, "fleet", [1024, 1024]),
    (10000, 2, "fleet", [4096, 4096, 1808]),
    (64, 2, "loop", [8] * 8),  # per-trial loops balance over the workers
])
def test_fleets_are_split_between_workers_only_where_that_repays_the_pool(
        trials: int, workers: int, engine: str, sizes: list[int]) -> None:
    size = chunk_size(trials, workers, engine)  # type: ignore[arg-type]
    chunks = [min(size, trials - k) for k in range(0, trials, size)]
    assert chunks == sizes
    assert pool_size(len(chunks), workers) == (1 if len(chunks) == 1 else workers)


@pytest.mark.slow
def test_workers_are_forked_only_from_a_process_without_other_threads(recording: Path) -> None:
    """Forked workers start at once; with another thread running (which may hold a lock the
    child would wait on forever) they come from a fork server. Both give this process's rows."""
    small = replace(SWEEP, axes=(SWEEP.axes[0], ("chair.motor_tau", (0.1,))))
    expect = [r.to_dict() for r in evaluate([recording], [small], CONTROLLERS, engine="loop")]
    if threading.active_count() == 1:  # this test's process, unless a fixture left threads
        assert pool_context().get_start_method() == "fork"
    forked = evaluate([recording], [small], CONTROLLERS, workers=2, engine="loop")
    stop = threading.Event()
    helper = threading.Thread(target=stop.wait)
    helper.start()
    try:
        assert pool_context().get_start_method() == "forkserver"
        served = evaluate([recording], [small], CONTROLLERS, workers=2, engine="loop")
    finally:
        stop.set()
        helper.join()
    for rows in (forked, served):  # the loop's chunks: six, on two processes
        assert [r.to_dict() for r in rows] == expect
