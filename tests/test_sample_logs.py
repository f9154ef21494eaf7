"""sample_logs/: reproducible from their scripts, checked and recovered as documented."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from sirius_cli.cli import run
from sirius_cli.logs import read_recording, read_run_log

SAMPLES = Path(__file__).resolve().parent.parent / "sample_logs"
PASSING = ["corridor", "bathroom", "five_pieces", "long_mixed"]
REFUSED = ["abrupt_turn"]


def test_every_script_has_its_recording_and_the_readme_lists_it() -> None:
    scripts = sorted(p.stem for p in SAMPLES.glob("*.toml"))
    assert scripts == sorted(PASSING + REFUSED)
    readme = (SAMPLES / "README.md").read_text()
    for name in scripts:
        assert (SAMPLES / f"{name}.mcap").is_file()
        assert f"`{name}.mcap`" in readme


@pytest.mark.slow
def test_regenerating_gives_the_same_samples(tmp_path: Path) -> None:
    spec = importlib.util.spec_from_file_location("regenerate", SAMPLES / "regenerate.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    for fresh in module.regenerate(tmp_path):
        committed = read_recording(SAMPLES / fresh.name)
        assert read_recording(fresh).samples == committed.samples, fresh.name


@pytest.mark.slow
@pytest.mark.parametrize("name", PASSING)
def test_check_passes_and_replay_recovers(name: str, tmp_path: Path) -> None:
    recording = SAMPLES / f"{name}.mcap"
    assert run(["check", str(recording)]) == 0
    log = tmp_path / f"{name}.run.mcap"
    assert run(["replay", str(recording), "-o", str(log)]) == 0
    states = read_run_log(log).states
    assert max(abs(s.e_y) for s in states) < 0.03


@pytest.mark.parametrize("name", REFUSED)
def test_check_refuses_the_bound_breaking_drive(name: str) -> None:
    assert run(["check", str(SAMPLES / f"{name}.mcap")]) == 1
