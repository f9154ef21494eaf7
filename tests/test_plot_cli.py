"""``sirius plot``: file kinds, formats, names, the source recording, exit codes (issue 8)."""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.writer import Writer
from numpy.testing import assert_allclose
from PIL import Image
from typer.testing import CliRunner

from sirius_cli import plot
from sirius_cli.cli import app, run
from sirius_cli.commands import plot as command
from sirius_cli.config import RobotGeometry
from sirius_cli.errors import EXIT_BAD_INPUT, BadInputError, SiriusError
from sirius_cli.logs import RecordingWriter, RunLogWriter, TruthWriter, read_run_log
from sirius_cli.records import EncoderSample, TruthPose
from tests.conftest import segment_samples, sirius

GEOMETRY = RobotGeometry()
LEGS = [("line", 1.0, 100), ("spin", math.pi / 2, 60), ("line", 0.5, 50)]
RUNNER = CliRunner()


@dataclass(frozen=True)
class Inputs:
    folder: Path
    recording: Path
    run: Path
    aborted: Path


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> Inputs:
    folder = tmp_path_factory.mktemp("plotcli")
    rec = folder / "drive.mcap"
    with RecordingWriter(rec, {"geometry": {"wheel_radius": GEOMETRY.wheel_radius}}) as writer:
        for sample in segment_samples(GEOMETRY, LEGS):
            writer.add(sample)
    good, bad = folder / "drive.run.mcap", folder / "abort.run.mcap"
    assert run(["replay", str(rec), "-o", str(good), "--initial-error", "0,0.04,0"]) == 0
    assert run(["replay", str(rec), "-o", str(bad), "--initial-error", "0,0.2,0"]) == 1
    return Inputs(folder, rec, good, bad)



def png_size(path: Path) -> tuple[int, int]:
    with Image.open(path) as image:
        assert image.format == "PNG"
        return image.size


@pytest.mark.slow
def test_default_outputs_go_next_to_the_run_log(inputs: Inputs, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    log = shutil.copy(inputs.run, tmp_path / "copy.run.mcap")
    code, out, _ = sirius(["plot", str(log)], capsys)
    assert code == 0
    want = [tmp_path / f"copy.run.{name}.png" for name in ("errors", "xy", "inputs")]
    assert out.splitlines() == [str(p) for p in want]
    style = plot.PlotStyle()
    assert png_size(want[0]) == (round(style.width * style.dpi), round(style.height * style.dpi))
    assert png_size(want[1])[0] == round(style.width * style.dpi)


@pytest.mark.slow
@pytest.mark.parametrize("fmt", ["png", "svg", "pdf", "csv"])
def test_each_format_from_the_option_and_from_the_suffix(
    inputs: Inputs, tmp_path: Path, fmt: str
) -> None:
    by_option = RUNNER.invoke(app, ["plot", str(inputs.run), "--what", "errors", "--format",
                                    fmt, "-o", str(tmp_path / "a")])
    assert by_option.exit_code == 0, by_option.output
    by_suffix = RUNNER.invoke(app, ["plot", str(inputs.run), "--what", "errors", "-o",
                                    str(tmp_path / f"b.{fmt}")])
    assert by_suffix.exit_code == 0, by_suffix.output
    first, second = tmp_path / f"a.{fmt}", tmp_path / f"b.{fmt}"
    assert by_option.output.strip() == str(first)
    assert first.read_bytes() == second.read_bytes()  # same input, same bytes
    data = first.read_bytes()
    if fmt == "png":
        assert png_size(first) == (990, 825)
    elif fmt == "svg":
        assert ET.fromstring(data).tag.endswith("svg")
    elif fmt == "pdf":
        assert data.startswith(b"%PDF-")
    else:
        assert data.startswith(b"t_s,piece,r,e_x_m,e_y_m,e_phi_rad,d_q_m,nu_m_per_s,")


def test_csv_values_equal_the_run_log(inputs: Inputs, tmp_path: Path) -> None:
    out = tmp_path / "t.csv"
    assert RUNNER.invoke(app, ["plot", str(inputs.run), "-o", str(out)]).exit_code == 0
    with out.open(newline="") as stream:
        rows = list(csv.DictReader(stream))
    log = read_run_log(inputs.run)
    assert len(rows) == len(log.states)
    for field, name in plot.TRACE_COLUMNS:
        assert_allclose([float(r[name]) for r in rows], [getattr(s, field) for s in log.states],
                        rtol=0, atol=0)
    # a true pose beside each state; the last true pose is where the chair came to rest
    assert len(log.truth) == len(log.states) + 1
    assert_allclose([float(r["phi_true_rad"]) for r in rows], [p.phi for p in log.truth[:-1]])


@pytest.mark.slow
def test_several_figures_share_the_output_stem(inputs: Inputs, tmp_path: Path) -> None:
    result = RUNNER.invoke(app, ["plot", str(inputs.run), "-o", str(tmp_path / "fig.svg")])
    assert result.exit_code == 0
    assert result.output.split() == [str(tmp_path / f"fig.{n}.svg")
                                     for n in ("errors", "xy", "inputs")]
    result = RUNNER.invoke(app, ["plot", str(inputs.run), "--what", "xy", "-o", str(tmp_path)])
    assert result.output.split() == [str(tmp_path / "drive.run.xy.png")]


def test_a_recording_plots_its_path(inputs: Inputs, tmp_path: Path) -> None:
    result = RUNNER.invoke(app, ["plot", str(inputs.recording), "-o", str(tmp_path / "p.png")])
    assert result.exit_code == 0, result.output
    assert png_size(tmp_path / "p.png")[0] == 990
    result = RUNNER.invoke(app, ["plot", str(inputs.recording), "-o", str(tmp_path / "p.csv")])
    header = (tmp_path / "p.csv").read_text().splitlines()[0]
    assert header == "t_s,n_right_counts,n_left_counts,stop,piece,x_m,y_m,phi_rad"


@pytest.mark.slow
def test_an_aborted_run_still_plots(inputs: Inputs, tmp_path: Path) -> None:
    result = RUNNER.invoke(app, ["plot", str(inputs.aborted), "-o", str(tmp_path / "a.pdf")])
    assert result.exit_code == 0, result.output
    assert len(result.output.split()) == 3


@pytest.fixture
def relative_run(inputs: Inputs, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A replay made in tmp_path with relative names (the run log stores "src.mcap")."""
    shutil.copy(inputs.recording, tmp_path / "src.mcap")
    monkeypatch.chdir(tmp_path)
    assert run(["replay", "src.mcap", "-o", "rel.run.mcap"]) == 0
    return tmp_path / "rel.run.mcap"


def test_the_source_recording_is_found_unchanged(
    relative_run: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    log = read_run_log(relative_run)
    assert log.meta["source_recording"] == "src.mcap"
    assert command.find_source(log) == (Path("src.mcap"), "")  # as stored, from the same cwd
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert command.find_source(log) == (tmp_path / "src.mcap", "")  # relative to the run log
    moved = elsewhere / "rel.run.mcap"
    shutil.move(relative_run, moved)
    found, why = command.find_source(read_run_log(moved))
    assert found is None and why == "source recording src.mcap not found"
    (elsewhere / "src.mcap").write_bytes(b"another recording")
    found, why = command.find_source(read_run_log(moved))
    assert found is None and "changed since the replay (sha256 differs)" in why
    shutil.copy(tmp_path / "src.mcap", elsewhere / "src.mcap")
    monkeypatch.chdir(tmp_path / "..")
    assert command.find_source(read_run_log(moved)) == (elsewhere / "src.mcap", "")  # beside it


def test_without_its_source_the_xy_figure_uses_the_desired_poses(
    relative_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "src.mcap").unlink()
    code, out, err = sirius(["plot", str(relative_run), "--what", "xy"], capsys)
    assert code == 0 and out.strip() == str(tmp_path / "rel.run.xy.png")
    assert err == ("note: source recording src.mcap not found; drawing the run log's desired"
                   " poses instead\n")
    assert png_size(tmp_path / "rel.run.xy.png")[0] == 990


def test_run_config_reads_the_replays_settings(inputs: Inputs) -> None:
    config, note = command.run_config(read_run_log(inputs.run))
    assert note == "" and config.geometry == GEOMETRY and config.limits.e_y_max == 0.1


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["missing.mcap"], "missing.mcap: no such file"),
        (["{bad}"], "not an MCAP file"),
        (["{truth}"], "is a sirius simulated-truth file, not a run log or a recording"),
        (["{run}", "--format", "jpg"], "--format 'jpg'"),
        (["{run}", "-o", "x.jpg"], "cannot tell the file type"),
        (["{run}", "-o", "x.png", "--format", "svg"], "is a .png name but --format is 'svg'"),
        (["{run}", "--what", "speed"], "--what 'speed'"),
        (["{recording}", "--what", "errors"], "is a recording: it has no errors"),
        (["{run}", "-o", "{folder}/no/such/dir/x.png", "--what", "xy"], "cannot write"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(
    inputs: Inputs, tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str],
    message: str,
) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_text("not mcap")
    truth = tmp_path / "truth.mcap"
    with TruthWriter(truth, {}) as writer:
        writer.add(TruthPose(0.0, 0.0, 0.0, 0.0))
    names = {"bad": bad, "truth": truth, "run": inputs.run, "recording": inputs.recording,
             "folder": tmp_path}
    argv = ["plot", *(a.format(**names) for a in args)]
    code, out, err = sirius(argv, capsys)
    assert code == EXIT_BAD_INPUT
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("sirius: error: ") and message in err
    result = RUNNER.invoke(app, argv)  # the app itself raises the SiriusError
    assert isinstance(result.exception, SiriusError)
    assert result.exception.exit_code == EXIT_BAD_INPUT


def test_format_names_agree_with_the_figure_module() -> None:
    assert (*plot.FIGURE_FORMATS, "csv") == command.FORMATS
    with pytest.raises(BadInputError):
        command.resolve_format(None, Path("x.gif"))
    assert command.resolve_format(None, None) == "png"
    assert command.resolve_format("PDF", Path("out")) == "pdf"
    assert command.output_paths(Path("d/r.mcap"), None, "csv", ["table"]) == {
        "table": Path("d/r.csv")}
    assert command.output_paths(Path("r.mcap"), Path("o.v2"), "png", ["xy"]) == {
        "xy": Path("o.v2.png")}


def test_help_lists_the_options() -> None:
    result = RUNNER.invoke(app, ["plot", "--help"])
    assert result.exit_code == 0
    for option in ("--output", "--format", "--what", "--config"):
        assert option in result.output


def test_a_cut_run_log_plots_with_a_note(inputs: Inputs, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    full = read_run_log(inputs.run)
    whole = tmp_path / "whole.run.mcap"
    keys = ("sirius_version", "start_time_ns", "start_time", "outcome", "reason")
    with RunLogWriter(whole, {k: v for k, v in full.meta.items() if k not in keys}) as writer:
        for k, state in enumerate(full.states):
            writer.add_state(state)
            if k % 100 == 99:
                writer.flush()  # a chunk per 100 states, as a real-time replay writes them
    cut = tmp_path / "cut.run.mcap"
    data = whole.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    code, out, err = sirius(["plot", str(cut), "--what", "errors"], capsys)
    assert code == 0 and out.strip() == str(tmp_path / "cut.run.errors.png")
    assert "read from a damaged or unfinished file" in err
    log = read_run_log(cut)
    assert log.recovered and 100 <= len(log.states) < len(full.states)
    fig = plot.error_figure(log)
    assert "unknown" in fig.get_suptitle() and "recovered" in fig.get_suptitle()
    (e_y,) = [line for line in fig.axes[0].get_lines() if line.get_label() == "$e_y$"]
    assert_allclose(e_y.get_ydata(), [100 * s.e_y for s in log.states])


@pytest.mark.slow
def test_files_are_identical_across_processes(inputs: Inputs, tmp_path: Path) -> None:
    outputs = []
    for seed in ("1", "2"):
        out = tmp_path / f"p{seed}.svg"
        env = {**os.environ, "PYTHONHASHSEED": seed}
        subprocess.run([sys.executable, "-m", "sirius_cli", "plot", str(inputs.run), "--what",
                        "xy", "-o", str(out)], check=True, env=env, capture_output=True)
        outputs.append(out.read_bytes())
    assert outputs[0] == outputs[1]


def test_a_damaged_recording_reports_its_own_problem(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    """Not 'is a recording, not a run log': the recording reader's own complaint."""
    good = tmp_path / "good.mcap"
    with RecordingWriter(good, {"geometry": {"wheel_radius": 0.165, "half_track": 0.28,
                                             "counts_per_rev": 15872}}) as writer:
        for k in range(6):
            writer.add(EncoderSample(0.1 * k, 150 * k, 150 * k))
    bad = tmp_path / "nan.mcap"
    with good.open("rb") as src, bad.open("wb") as out:
        reader = make_reader(src)
        summary = reader.get_summary()
        assert summary is not None
        mcap = Writer(out)
        mcap.start(profile=reader.get_header().profile, library="test")
        for meta in reader.iter_metadata():
            mcap.add_metadata(meta.name, meta.metadata)
        schemas = {i: mcap.register_schema(s.name, s.encoding, s.data)
                   for i, s in summary.schemas.items()}
        channels = {i: mcap.register_channel(c.topic, c.message_encoding, schemas[c.schema_id],
                                             c.metadata) for i, c in summary.channels.items()}
        for n, (_, channel, message) in enumerate(reader.iter_messages()):
            data = json.loads(message.data)
            if n == 3:
                data["t"] = float("nan")
            mcap.add_message(channels[channel.id], message.log_time, json.dumps(data).encode(),
                             message.publish_time)
        mcap.finish()
    assert run(["plot", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "field 't' is not finite" in err and "not a run log" not in err
