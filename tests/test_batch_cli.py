"""``sirius batch``: options, summary, result files, bad input, and agreement with
``sirius replay --seed`` through the real entry point."""

from __future__ import annotations

import csv
import json
import math
import threading
from dataclasses import asdict
from pathlib import Path

import pytest
from conftest import segment_samples, sirius

from sirius_cli.batch import load_path, run_log_metrics
from sirius_cli.commands.batch import _progress_bar
from sirius_cli.config import RobotGeometry, SiriusConfig
from sirius_cli.logs import RecordingWriter, read_run_log

GEOMETRY = RobotGeometry()
SCENARIO = """\
[scenario]
name = "cli sweep"
seeds = [4, 5]
initial_error = [0.0, 0.02, 0.0]

[gains]
k_mov = [0.3, 0.4]
"""


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """0.5 m straight, stop, a 30° turn on the spot: a few seconds to recover."""
    path = tmp_path_factory.mktemp("cli") / "short.mcap"
    legs = [("line", 0.5, 30), ("spin", math.pi / 6, 15)]
    with RecordingWriter(path, {"geometry": asdict(GEOMETRY)}) as writer:
        for sample in segment_samples(GEOMETRY, legs, dt=0.1):
            writer.add(sample)
    return path



def read_rows(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8") as stream:
        return list(csv.DictReader(stream))


@pytest.mark.slow
def test_sweep_writes_rows_and_prints_the_summary(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = tmp_path / "s.toml"
    spec.write_text(SCENARIO, encoding="utf-8")
    out_csv = tmp_path / "r.csv"
    code, out, _ = sirius(["batch", str(recording), "-s", str(spec), "--controller",
                           "pf,kanayama", "-o", str(out_csv)], capsys)
    assert code == 0
    assert "8 trials" in out and "median / worst" in out and "kanayama" in out
    assert "4 of 4" in out  # pf completed all four
    assert "completed" in out and "max |e_y|, cm" in out and f"results: {out_csv}" in out
    rows = read_rows(out_csv)
    assert len(rows) == 8
    assert [(r["controller"], r["gains.k_mov"], r["seed"]) for r in rows] == [
        (c, k, s) for k in ("0.3", "0.4") for s in ("4", "5") for c in ("pf", "kanayama")]
    assert all(r["scenario"] == "cli sweep" for r in rows)
    assert {r["outcome"] for r in rows if r["controller"] == "pf"} == {"completed"}


def test_trials_seed_json_and_kept_logs(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out_json = tmp_path / "r.json"
    logs = tmp_path / "logs"
    code, out, _ = sirius(["batch", str(recording), "--trials", "2", "--seed", "7",
                           "--controller", "pf", "-o", str(out_json), "--keep-logs", str(logs)],
                          capsys)
    assert code == 0 and f"run logs: {logs}" in out
    rows = json.loads(out_json.read_text(encoding="utf-8"))
    assert [(r["seed"], r["controller"], r["scenario"]) for r in rows] == [
        (7, "pf", "default"), (8, "pf", "default")]
    assert len(list(logs.glob("*.run.mcap"))) == 2


@pytest.mark.slow
def test_batch_agrees_with_sirius_replay_seed(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run_log = tmp_path / "one.run.mcap"
    code, _, _ = sirius(["replay", str(recording), "--seed", "5", "--initial-error",
                         "0,0.02,0", "-o", str(run_log)], capsys)
    assert code == 0
    spec = tmp_path / "s.toml"
    spec.write_text("[scenario]\nseeds = [5]\ninitial_error = [0.0, 0.02, 0.0]\n",
                    encoding="utf-8")
    out_csv = tmp_path / "r.csv"
    code, _, _ = sirius(["batch", str(recording), "-s", str(spec), "--controller", "pf",
                         "-o", str(out_csv)], capsys)
    assert code == 0
    (row,) = read_rows(out_csv)
    model = load_path(recording, SiriusConfig()).model
    expected = asdict(run_log_metrics(read_run_log(run_log), model))
    for key, value in expected.items():
        if isinstance(value, float):
            assert float(row[key]) == pytest.approx(value, abs=1e-9), key
        else:
            assert row[key] == str(value), key


@pytest.mark.slow
def test_engine_loop_gives_the_fleets_rows(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    files = []
    for engine in ("fleet", "loop"):
        out_csv = tmp_path / f"{engine}.csv"
        code, _, _ = sirius(["batch", str(recording), "--trials", "3", "--controller", "pf",
                             "--engine", engine, "-o", str(out_csv)], capsys)
        assert code == 0
        files.append(read_rows(out_csv))
    assert len(files[0]) == 3
    for mine, theirs in zip(*files, strict=True):
        for key, value in theirs.items():
            if key == "engine":  # which engine ran the row: the one column that differs
                continue
            try:
                assert float(mine[key]) == pytest.approx(float(value), abs=1e-9, nan_ok=True)
            except ValueError:
                assert mine[key] == value, key


@pytest.mark.slow
def test_dask_executor_matches_processes(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("dask.distributed")
    files = []
    for extra in (["--workers", "2"], ["--executor", "dask"]):
        out_csv = tmp_path / f"{len(files)}.csv"
        code, _, _ = sirius(["batch", str(recording), "--trials", "2", "-o", str(out_csv),
                             *extra], capsys)
        assert code == 0
        files.append(read_rows(out_csv))
    assert files[0] == files[1] and len(files[0]) == 6


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--controller", "pf,mpc"], "unknown controller 'mpc'"),
        (["--executor", "mpi"], "--executor must be process or dask"),
        (["--scheduler", "tcp://127.0.0.1:1"], "--scheduler needs --executor dask"),
        (["--workers", "0"], "--workers must be at least 1"),
        (["--engine", "gpu"], "--engine must be fleet or loop, not 'gpu'"),
        (["--trials", "0"], "--trials = 0"),
    ],
)
def test_bad_options_exit_2_with_one_line(
    recording: Path, capsys: pytest.CaptureFixture[str], args: list[str], words: str
) -> None:
    code, _, err = sirius(["batch", str(recording), *args], capsys)
    assert code == 2
    assert words in err and err.count("\n") == 1 and "Traceback" not in err


@pytest.mark.slow
def test_bad_files_exit_2_naming_them(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = tmp_path / "bad.toml"
    spec.write_text("[gains]\nk_mov = [0.3, 9.0]\n", encoding="utf-8")
    code, _, err = sirius(["batch", str(recording), "-s", str(spec)], capsys)
    assert code == 2 and f"{spec}:2: gains.k_mov = 9.0 is out of range" in err
    missing = tmp_path / "nope.mcap"
    code, _, err = sirius(["batch", str(missing)], capsys)
    assert code == 2 and str(missing) in err and err.count("\n") == 1
    code, _, err = sirius(["batch", str(recording), "--executor", "dask", "--scheduler",
                           "tcp://127.0.0.1:9"], capsys)
    assert code == 2 and "cannot reach the Dask scheduler" in err


def test_help_lists_the_options(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = sirius(["batch", "--help"], capsys)
    assert code == 0
    for option in ("--scenarios", "--trials", "--controller", "--workers", "--seed",
                   "--output", "--keep-logs", "--executor", "--scheduler", "--engine"):
        assert option in out


def test_the_progress_bar_on_a_terminal_runs_no_thread(monkeypatch: pytest.MonkeyPatch) -> None:
    """Drawn at each update: a refresh thread would make the batch start its workers from a
    fork server (batch.pool_context), half a second later."""
    monkeypatch.setenv("FORCE_COLOR", "1")  # rich: a terminal
    before = threading.active_count()
    with _progress_bar() as update:
        assert update is not None  # a bar, on a terminal
        update(1, 2)
        assert threading.active_count() == before
