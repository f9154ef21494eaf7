"""``sirius check``: tables, JSON report, exit codes 0/1/2, recovered files (issue 5)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from mcap.writer import CompressionType, Writer
from typer.testing import CliRunner

from sirius_cli import __version__
from sirius_cli.cli import app
from sirius_cli.config import Decimation, RobotGeometry
from sirius_cli.decimate import decimate
from sirius_cli.logs import ENCODERS, RECORDING_METADATA, RecordingWriter, RunLogWriter
from sirius_cli.records import EncoderSample
from tests.conftest import sirius

GEOMETRY = RobotGeometry()
STEP = 160  # counts per wheel and sample: just over √(Δ_max/2) for the default Δ_max


def line_samples(n: int, step: int = STEP, start: int = 1000) -> list[EncoderSample]:
    """A straight drive sampled at a regular count step (as the Δ_max rule keeps it)."""
    return [EncoderSample(0.03 * k, start + step * k, start + step * k) for k in range(n)]


def line_then_spin(n: int = 120) -> list[EncoderSample]:
    """A straight line that runs into an in-place left turn without stopping."""
    t = [0.001 * k for k in range(2 * n * 40)]
    right = [min(k, n * 40) * 4 + max(0, k - n * 40) * 4 for k in range(len(t))]
    left = [min(k, n * 40) * 4 - max(0, k - n * 40) * 4 for k in range(len(t))]
    return decimate(t, right, left, Decimation())


def write_recording(
    path: Path, samples: list[EncoderSample], meta: dict[str, Any] | None = None,
    flush_interval: float = 1.0,
) -> Path:
    with RecordingWriter(path, meta or {}, flush_interval=flush_interval) as writer:
        for sample in samples:
            writer.add(sample)
    return path



def test_help_names_the_options() -> None:
    result = CliRunner().invoke(app, ["check", "--help"])
    assert result.exit_code == 0
    for option in ("--config", "--eps", "--delta", "--kphi", "--json"):
        assert option in result.output


def test_straight_line_passes_with_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = write_recording(tmp_path / "line.mcap", line_samples(200))
    report = tmp_path / "report.json"
    code, out, err = sirius(["check", str(rec), "--json", str(report)], capsys)
    assert code == 0, err
    assert "ok: the path may be recovered" in out
    assert "Pieces" in out
    data = json.loads(report.read_text())
    assert data["ok"] is True
    assert data["file"] == str(rec)
    assert data["recovered"] is False
    assert data["samples"] == 200
    (piece,) = data["pieces"]
    expected = 199 * STEP / GEOMETRY.counts_per_rad * GEOMETRY.wheel_radius
    assert math.isclose(piece["length"], expected, rel_tol=1e-6)
    assert piece["margin_uniqueness"] == 1.0
    assert data["violations"] == []
    assert data["settings"]["epsilon"] == 0.1


def test_line_into_turn_fails_with_exit_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = write_recording(tmp_path / "jump.mcap", line_then_spin())
    report = tmp_path / "report.json"
    code, out, err = sirius(["check", str(rec), "--json", str(report)], capsys)
    assert code == 1
    assert "curvature_jump" in out
    assert "Violations" in out
    assert err.strip().splitlines() == [
        f"sirius: error: {rec}: {len(json.loads(report.read_text())['violations'])} "
        "violation(s); the path may not be recovered"
    ]
    data = json.loads(report.read_text())
    assert data["ok"] is False
    assert {v["bound"] for v in data["violations"]} >= {"uniqueness"}
    assert any(p["kind"] == "curvature_jump" for p in data["singular_points"])


def test_options_change_the_bounds(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rec = write_recording(tmp_path / "line.mcap", line_samples(50))
    report = tmp_path / "r.json"
    args = ["check", str(rec), "--eps", "0.05", "--delta", "3", "--kphi", "0.3"]
    code, _, err = sirius([*args, "--json", str(report)], capsys)
    assert code == 0, err
    settings = json.loads(report.read_text())["settings"]
    assert (settings["epsilon"], settings["delta"], settings["k_phi"]) == (0.05, 3.0, 0.3)


def test_config_file_sets_limits(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rec = write_recording(tmp_path / "line.mcap", line_samples(50))
    config = tmp_path / "sirius.toml"
    config.write_text("[limits]\nepsilon = 0.08\n[gains]\nk_mov = 0.5\n")
    report = tmp_path / "r.json"
    code, _, _ = sirius(["check", str(rec), "--config", str(config), "--json", str(report)],
                        capsys)
    assert code == 0
    data = json.loads(report.read_text())
    assert data["settings"]["epsilon"] == 0.08
    assert data["settings"]["omega_limit"] == 2.0


def test_geometry_from_the_recording_metadata(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    meta = {"geometry": {"wheel_radius": 0.33, "half_track": 0.28, "counts_per_rev": 15872}}
    rec = write_recording(tmp_path / "line.mcap", line_samples(101), meta)
    report = tmp_path / "r.json"
    assert sirius(["check", str(rec), "--json", str(report)], capsys)[0] == 0
    data = json.loads(report.read_text())
    assert data["geometry"]["wheel_radius"] == 0.33
    expected = 100 * STEP / GEOMETRY.counts_per_rad * 0.33
    assert math.isclose(data["pieces"][0]["length"], expected, rel_tol=1e-6)


def test_truncated_recording_is_recovered_and_said(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = write_recording(tmp_path / "cut.mcap", line_samples(300), flush_interval=1e-9)
    data = rec.read_bytes()
    rec.write_bytes(data[: int(len(data) * 0.6)])
    report = tmp_path / "r.json"
    code, out, err = sirius(["check", str(rec), "--json", str(report)], capsys)
    assert code == 0, err
    assert "recovered from a truncated recording" in out
    payload = json.loads(report.read_text())
    assert payload["recovered"] is True
    assert 2 <= payload["samples"] < 300


def _crafted(path: Path, schema_name: str, times: tuple[str, ...]) -> Path:
    """A sirius recording written by hand: any schema name, any JSON number text for t."""
    with path.open("wb") as stream:
        writer = Writer(stream, compression=CompressionType.NONE)
        writer.start(profile="sirius", library="test")
        writer.add_metadata(RECORDING_METADATA, {"sirius_version": json.dumps(__version__)})
        schema = writer.register_schema(schema_name, "jsonschema", ENCODERS.schema_data)
        channel = writer.register_channel(ENCODERS.topic, "json", schema)
        for k, t in enumerate(times):
            body = f'{{"t": {t}, "n_right": {100 * k}, "n_left": {100 * k}, "stop": false}}'
            writer.add_message(channel, k, body.encode(), k)
        writer.finish()
    return path


def _bad_files(tmp: Path) -> dict[str, Path]:
    text = tmp / "notes.mcap"
    text.write_text("not an mcap file at all\n")
    good = write_recording(tmp / "good.mcap", line_samples(100))
    stub = tmp / "stub.mcap"
    stub.write_bytes(good.read_bytes()[:5])
    runlog = tmp / "run.mcap"
    RunLogWriter(runlog, {}).close()
    one = write_recording(tmp / "one.mcap", line_samples(1))
    still = write_recording(tmp / "still.mcap", line_samples(5, step=0))
    return {
        "not MCAP": text, "truncated": stub, "wrong kind": runlog, "one sample": one,
        "never moved": still,
        "NaN": _crafted(tmp / "nan.mcap", ENCODERS.schema_name, ("0.0", "NaN", "2.0")),
        "wrong schema": _crafted(tmp / "schema.mcap", "other.Pose", ("0.0", "1.0")),
        "missing": tmp / "missing.mcap",
    }


@pytest.mark.parametrize(
    "case",
    ["not MCAP", "truncated", "wrong kind", "wrong schema", "one sample", "never moved", "NaN",
     "missing"],
)
def test_bad_input_is_one_line_exit_2(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _bad_files(tmp_path)[case]
    code, _, err = sirius(["check", str(path)], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"sirius: error: {path}")
    assert "Traceback" not in err


def test_bad_option_value_is_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rec = write_recording(tmp_path / "line.mcap", line_samples(20))
    code, _, err = sirius(["check", str(rec), "--eps", "-1"], capsys)
    assert code == 2
    assert "limits.epsilon" in err


def test_unwritable_json_is_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rec = write_recording(tmp_path / "line.mcap", line_samples(20))
    target = tmp_path / "no-such-dir" / "r.json"
    code, _, err = sirius(["check", str(rec), "--json", str(target)], capsys)
    assert code == 2
    assert err.strip() == f"sirius: error: {target}: cannot create the file: " \
        "No such file or directory"


@pytest.mark.slow
def test_console_script_exit_codes(tmp_path: Path) -> None:
    """End to end through the installed entry point: 0 for a line, 2 for a text file."""
    rec = write_recording(tmp_path / "line.mcap", line_samples(30))
    text = tmp_path / "notes.mcap"
    text.write_text("hello")
    codes = [
        subprocess.run([sys.executable, "-m", "sirius_cli", "check", str(p)],
                       capture_output=True, text=True, check=False).returncode
        for p in (rec, text)
    ]
    assert codes == [0, 2]


def _chunk_offsets(path: Path) -> list[tuple[int, int]]:
    """(offset, length) of every chunk record, from the file's own summary (mcap's reader)."""
    from mcap.reader import make_reader  # noqa: PLC0415

    with path.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    return [(c.chunk_start_offset, c.chunk_length) for c in summary.chunk_indexes]


def test_a_damaged_chunk_anywhere_is_exit_2_naming_the_byte(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = write_recording(tmp_path / "bad.mcap", line_samples(300), flush_interval=1e-9)
    chunks = _chunk_offsets(rec)
    offset, length = chunks[len(chunks) // 2]  # one in the middle: the footer stays intact
    data = bytearray(rec.read_bytes())
    data[offset + length - 20] ^= 0x5A  # inside its compressed records
    rec.write_bytes(bytes(data))
    code, out, err = sirius(["check", str(rec)], capsys)
    assert code == 2 and "ok" not in out
    (line,) = err.strip().splitlines()
    assert line.startswith(f"sirius: error: {rec}: damaged at byte {offset}: a ")
    assert "chunk" in line


def test_a_truncated_recording_is_checked_and_plotted_with_a_note(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = write_recording(tmp_path / "cut.mcap", line_samples(300), flush_interval=1e-9)
    data = rec.read_bytes()
    rec.write_bytes(data[: int(len(data) * 0.7)])
    code, out, _ = sirius(["check", str(rec)], capsys)
    assert code == 0 and "recovered from a truncated recording: the file is cut" in out
    code, out, err = sirius(["plot", str(rec), "-o", str(tmp_path / "cut.png")], capsys)
    assert code == 0, err
    assert "truncated" in out + err and (tmp_path / "cut.png").stat().st_size > 0


def test_waivers_are_tabled_and_in_the_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """An uneven chair's braking curl (issue 19): passed, with the waiver's reach, allowed
    size and tube in the table and the JSON."""
    from tests.test_bound import CURL, braking_curl, drive  # noqa: PLC0415

    rec = write_recording(tmp_path / "curl.mcap", drive(braking_curl(-CURL)))
    report = tmp_path / "report.json"
    code, out, err = sirius(["check", str(rec), "--json", str(report)], capsys)
    assert code == 0, err
    assert "Waived (near fixed points" in out and "braking" in out
    assert "> 20.0" in out  # unique for d_q beyond the 20 mm the recovery leaves with
    assert "waived: see the table)" in out
    data = json.loads(report.read_text())
    (first, *_) = data["waivers"]
    assert first["side"] == "end"
    assert first["neighbourhood"] == pytest.approx(0.0248, abs=1e-4)  # the braking creep
    assert first["leaving_error"] == pytest.approx(0.02)
    assert first["unique_within"] is None or first["unique_within"] > 0.02
    assert data["settings"]["leaving_error"] == pytest.approx(0.02)


def test_a_tube_inside_a_piece_is_tabled_and_in_the_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A tightening turn inside a piece: passed, held to a tube of more than ε/2."""
    from tests.test_bound import drive, tightening_turn  # noqa: PLC0415

    rec = write_recording(tmp_path / "turn.mcap", drive(tightening_turn()))
    report = tmp_path / "report.json"
    code, out, err = sirius(["check", str(rec), "--json", str(report)], capsys)
    assert code == 0, err
    assert "tube" in out and "> 50.0" in out
    tubes = [w for w in json.loads(report.read_text())["waivers"] if w["side"] == "tube"]
    assert tubes and all(w["fixed_point"] is None and w["neighbourhood"] is None for w in tubes)
    assert all(w["unique_within"] > 0.05 and len(w["certified"]) == 2 for w in tubes)


HEAVY = ("scipy", "cantools", "can", "matplotlib", "pydantic", "logging", "importlib.metadata",
         "rich.live", "rich._emoji_codes", "hashlib", "msgspec", "sirius_cli.foxglove",
         "sirius_cli.recovery", "sirius_cli.engine", "tomllib")
"""Modules ``sirius check`` of a recording that may be recovered does without (issue 18):
the optimiser, the DBC and bus stack, plotting, typer ≥ 0.29's option coercion, logging
(for python-can's logger only), the package metadata (``--version`` only), live displays,
emoji codes, OpenSSL (run logs' hashes), the writers' JSON and Foxglove messages (the
samples come from the block), the recovery controller, the batch engine and, without a
config file, the TOML parser."""


def test_checking_a_recording_imports_none_of_the_heavy_modules(tmp_path: Path) -> None:
    path = write_recording(tmp_path / "r.mcap", line_samples(30) + [
        EncoderSample(0.03 * (30 + k), 1000 + STEP * 29 + STEP * k, 1000 + STEP * 29,
                      stop=k == 0) for k in range(30)])  # a stop, then a turn on one wheel
    probe = ("import sys, io\n"
             "from sirius_cli.cli import run\n"
             "sys.stdout = io.StringIO()\n"
             f"code = run(['check', {str(path)!r}])\n"
             "report = sys.stdout.getvalue()\n"
             "sys.stdout = sys.__stdout__\n"
             "print(code, 'Singular points' in report,\n"
             f"      [m for m in {HEAVY!r} if m in sys.modules])")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          check=False, cwd=tmp_path)
    assert done.stdout.strip().split(maxsplit=2) == ["0", "True", "[]"], done.stderr
