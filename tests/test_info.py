"""``sirius info``: kind, times, samples, outcome, channels and completeness of any file."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import can
import pytest
from mcap.writer import Writer

from sirius_cli.info import KIND_CAPTURE, KIND_RECORDING, KIND_RUN_LOG, describe
from sirius_cli.logs import file_sha256, read_recording
from tests.conftest import sirius

ROOT = Path(__file__).resolve().parents[1]
CORRIDOR = ROOT / "sample_logs" / "corridor.mcap"


def test_a_recording(capsys: pytest.CaptureFixture[str]) -> None:
    info = describe(CORRIDOR)
    recording = read_recording(CORRIDOR)
    assert info.kind == KIND_RECORDING
    assert info.samples == len(recording.samples) == 1020
    assert info.stops == int(recording.samples.stop.sum())
    assert info.pieces == 1
    assert info.start_time == recording.meta["start_time"]
    assert info.duration == pytest.approx(recording.samples.t[-1] - recording.samples.t[0],
                                          abs=1e-6)
    assert [(c.topic, c.messages) for c in info.channels] == [
        ("/sirius/encoders", 1020), ("/foxglove/path", 1), ("/foxglove/path/stops", 1)]
    assert not info.truncated
    code, out, _ = sirius(["info", str(CORRIDOR)], capsys)
    assert code == 0
    assert "samples:  1020 in 1 piece(s)" in out
    assert "complete: yes" in out


@pytest.fixture(scope="module")
def run_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("info")
    drive = folder / "drive.mcap"
    subprocess.run([sys.executable, "-m", "sirius_cli", "record", "-o", str(drive), "--script",
                    "corridor", "--duration", "2"], check=True, capture_output=True)
    subprocess.run([sys.executable, "-m", "sirius_cli", "replay", str(drive)], check=True,
                   capture_output=True)
    return folder / "drive.run.mcap"


def test_a_run_log_as_json(run_log: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = sirius(["info", str(run_log), "--json"], capsys)
    assert code == 0
    info = json.loads(out)
    assert info["kind"] == KIND_RUN_LOG
    assert info["outcome"] == "completed"
    assert info["source_sha256"] == file_sha256(run_log.with_name("drive.mcap"))
    counts = {c["topic"]: c["messages"] for c in info["channels"]}
    assert counts["/sirius/replay/state"] == info["samples"] > 10
    assert counts["/sirius/replay/events"] >= 2
    assert info["truncated"] is False


def test_a_cut_file_says_so(run_log: Path, tmp_path: Path) -> None:
    data = run_log.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) - 200])
    info = describe(cut)
    assert info.truncated
    assert info.note


def test_a_capture(tmp_path: Path) -> None:
    capture = tmp_path / "bus.asc"
    with can.Logger(str(capture)) as logger:
        for k in range(5):
            logger(can.Message(timestamp=1000.0 + 0.1 * k, arbitration_id=0x100 + k,
                               data=bytes([k])))
    info = describe(capture)
    assert (info.kind, info.samples) == (KIND_CAPTURE, 5)
    assert info.duration == pytest.approx(0.4, abs=1e-3)


def test_a_foreign_mcap_lists_its_channels(tmp_path: Path) -> None:
    path = tmp_path / "other.mcap"
    with path.open("wb") as stream:
        writer = Writer(stream)
        writer.start(profile="ros2", library="test")
        schema = writer.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
        channel = writer.register_channel("/chatter", "cdr", schema)
        for k in range(3):
            writer.add_message(channel, k * 10**9, b"\x00\x01\x00\x00", k * 10**9)
        writer.finish()
    info = describe(path)
    assert info.kind == "MCAP file (profile ros2)"
    assert [(c.topic, c.schema, c.messages) for c in info.channels] == [
        ("/chatter", "std_msgs/msg/String", 3)]
    assert info.duration == pytest.approx(2.0)


@pytest.mark.slow
def test_stdin_and_a_missing_file() -> None:
    done = subprocess.run([sys.executable, "-m", "sirius_cli", "info", "-"],
                          input=CORRIDOR.read_bytes(), capture_output=True, check=False)
    assert done.returncode == 0
    assert done.stdout.startswith(b"file:     <stdin>\nkind:     recording")
    missing = subprocess.run([sys.executable, "-m", "sirius_cli", "info", "nope.mcap"],
                             capture_output=True, text=True, check=False)
    assert missing.returncode == 2
    assert missing.stderr.strip() == "sirius: error: nope.mcap: no such file"
