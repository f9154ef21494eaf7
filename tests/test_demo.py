"""``sirius demo``: the README's first command, end to end on the simulated chair."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from PIL import Image

from sirius_cli.cli import run
from sirius_cli.commands.demo import steps
from sirius_cli.logs import read_run_log

EXPECTED = ["drive.mcap", "check.json", "run.mcap", "run.errors.png", "run.xy.png",
            "run.inputs.png", "run.csv", "drive.xy.png"]


@pytest.mark.slow
def test_demo_records_checks_recovers_and_plots(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "demo"
    assert run(["demo", "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    for name in EXPECTED:
        assert (out / name).is_file(), name
    for args in steps(out, "bathroom"):  # it shows each command it runs
        assert f"$ sirius {args[0]}" in printed
    assert f"everything is in {out}/" in printed
    assert json.loads((out / "check.json").read_text())["ok"] is True
    log = read_run_log(out / "run.mcap")
    assert log.meta["outcome"] == "completed"
    assert abs(log.states[0].e_y) == pytest.approx(0.03, abs=0.005)  # the demo's start offset
    assert abs(log.states[-1].e_y) < 0.005
    with Image.open(out / "run.errors.png") as picture:
        assert picture.size[0] > 500 and picture.size[1] > 400


def test_demo_stops_at_the_first_failing_step(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert run(["demo", "-o", str(tmp_path), "--script", "no-such-script"]) == 2
    err = capsys.readouterr().err
    assert "step 'sirius record' failed (exit 2)" in err
    assert not (tmp_path / "run.mcap").exists()
