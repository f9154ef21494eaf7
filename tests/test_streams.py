"""``-``: standard output where a file is written, standard input where one is read."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from sirius_cli.errors import FileFormatError
from sirius_cli.logs import read_recording, read_run_log
from sirius_cli.streams import input_path, output_path

ROOT = Path(__file__).resolve().parents[1]
CORRIDOR = ROOT / "sample_logs" / "corridor.mcap"


def _sirius(args: list[str], stdin: bytes = b"", cwd: Path | None = None,
            ) -> subprocess.CompletedProcess[bytes]:
    return subprocess.run([sys.executable, "-m", "sirius_cli", *args], input=stdin,
                          capture_output=True, check=False, cwd=cwd)


def test_output_path_sends_the_complete_file_and_moves_prints_to_stderr(
        capsysbinary: pytest.CaptureFixture[bytes]) -> None:
    with output_path(Path("-"), ".txt") as target:
        assert target.suffix == ".txt"
        print("for a person")
        target.write_bytes(b"data")
    out, err = capsysbinary.readouterr()
    assert out == b"data"
    assert b"for a person" in err


def test_output_path_sends_nothing_after_an_error(
        capsysbinary: pytest.CaptureFixture[bytes]) -> None:
    with pytest.raises(RuntimeError), output_path(Path("-")) as target:
        target.write_bytes(b"half")
        raise RuntimeError
    assert capsysbinary.readouterr().out == b""


def test_a_named_path_is_used_as_it_is(tmp_path: Path) -> None:
    with output_path(tmp_path / "a.json") as target, input_path(tmp_path / "b") as source:
        assert (target, source) == (tmp_path / "a.json", tmp_path / "b")


def test_a_bad_file_on_stdin_is_named_stdin(monkeypatch: pytest.MonkeyPatch) -> None:
    class _In:
        buffer = __import__("io").BytesIO(b"garbage")

    monkeypatch.setattr(sys, "stdin", _In)
    with pytest.raises(FileFormatError, match=r"^<stdin>: not an MCAP file"), \
            input_path(Path("-"), ".mcap") as copy:
        read_recording(copy)


def test_check_json_to_stdout_is_json_alone() -> None:
    done = _sirius(["check", str(CORRIDOR), "--json", "-"])
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["samples"] == 1020
    assert b"the path may be recovered" in done.stderr


def test_check_reads_stdin() -> None:
    done = _sirius(["check", "-"], stdin=CORRIDOR.read_bytes())
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(b"<stdin>: 1020 samples")


@pytest.mark.slow
def test_record_replay_and_plot_write_to_stdout(tmp_path: Path) -> None:
    record = _sirius(["record", "-o", "-", "--script", "corridor", "--duration", "2"])
    assert record.returncode == 0, record.stderr
    assert b"--duration reached" in record.stderr
    (tmp_path / "drive.mcap").write_bytes(record.stdout)
    assert len(read_recording(tmp_path / "drive.mcap").samples) > 10
    replay = _sirius(["replay", "drive.mcap", "-o", "-"], cwd=tmp_path)
    assert replay.returncode == 0, replay.stderr
    (tmp_path / "run.mcap").write_bytes(replay.stdout)
    assert read_run_log(tmp_path / "run.mcap").meta["outcome"] == "completed"
    assert not (tmp_path / "-").exists()
    plot = _sirius(["plot", "run.mcap", "-o", "-", "--what", "errors"], cwd=tmp_path)
    assert plot.returncode == 0, plot.stderr
    assert plot.stdout.startswith(b"\x89PNG")
    several = _sirius(["plot", "run.mcap", "-o", "-"], cwd=tmp_path)
    assert several.returncode == 2
    assert several.stdout == b""
    assert b"sends one file to standard output" in several.stderr
