"""MCAP as a python-can log format (issue 4): the ``.mcap`` writer and reader entry points.

python-can's own ``can.Logger``/``can.LogReader`` and its ``can.logger``, ``can.player`` and
``can.logconvert`` tools must read and write sirius MCAP files, on the ``/can/raw`` layout of
``RecordingWriter.add_raw``; a killed ``can.logger`` leaves a file that reads back.
"""

from __future__ import annotations

import io
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import can
import pytest

from sirius_cli.canio import McapCanReader, McapCanWriter
from sirius_cli.errors import FileFormatError
from sirius_cli.logs import RawFrameReader, RecordingWriter, RunLogWriter, frame_to_json
from sirius_cli.records import EncoderSample
from sirius_drivers.codec import ChairCodec

CODEC = ChairCodec()
PY = sys.executable
REAL_CHAIR = ["-i", "sirius_sim", "-c", "tool", "--bus-kwargs", "clock=real"]


def varied_frames() -> list[can.Message]:
    """Frames with every attribute python-can has: ids, flags, FD, channels, directions."""
    return [
        CODEC.encode_counts(2**31 - 1, -5, 1_700_000_000.25),
        can.Message(timestamp=1_700_000_000.5, arbitration_id=0x1ABCDEF0, is_extended_id=True,
                    data=b"\x00\xff", channel="can0", is_rx=False),
        can.Message(timestamp=1_700_000_000.5, arbitration_id=0x7FF, is_extended_id=False,
                    is_remote_frame=True, dlc=3),
        can.Message(timestamp=1_700_000_001.0, arbitration_id=0x4, is_error_frame=True,
                    data=bytes(8), channel=2),
        can.Message(timestamp=1_700_000_001.125, arbitration_id=0x123, is_extended_id=False,
                    is_fd=True, bitrate_switch=True, error_state_indicator=True,
                    data=bytes(range(64))),
    ]


def as_json(frames: list[can.Message]) -> list[dict[str, object]]:
    return [frame_to_json(m) for m in frames]


def test_logger_and_logreader_pick_the_mcap_plugins(tmp_path: Path) -> None:
    path = tmp_path / "capture.mcap"
    writer = can.Logger(path)
    assert isinstance(writer, McapCanWriter)
    for frame in varied_frames():
        writer(frame)
    writer.stop()
    writer.stop()  # idempotent
    reader = can.LogReader(path)
    assert isinstance(reader, McapCanReader)
    with reader:
        assert as_json(list(reader)) == as_json(varied_frames())
    assert not reader.recovered and reader.recovery_note == ""


def test_the_layout_is_that_of_a_recordings_raw_channel(tmp_path: Path) -> None:
    """A recording with samples and raw frames reads back through the plugin, and vice versa."""
    path = tmp_path / "recording.mcap"
    with RecordingWriter(path, {"source": "test"}) as writer:
        writer.add(EncoderSample(0.0, 1, 2))
        for frame in varied_frames():
            writer.add_raw(frame)
    assert as_json(list(can.LogReader(path))) == as_json(varied_frames())
    with McapCanWriter(tmp_path / "plugin.mcap") as plugin:
        for frame in varied_frames():
            plugin.on_message_received(frame)
    assert plugin.frames == 5 and plugin.file_size() > 0
    assert as_json(list(RawFrameReader(tmp_path / "plugin.mcap"))) == as_json(varied_frames())


def test_append_and_file_objects_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="appending to an MCAP file is not supported"):
        can.Logger(tmp_path / "a.mcap", append=True)
    with pytest.raises(TypeError, match="needs a file path, not BytesIO"):
        McapCanWriter(io.BytesIO())
    with pytest.raises(TypeError, match="needs a file path"):
        McapCanReader(io.BytesIO())


def test_reader_refuses_files_that_are_not_recordings(tmp_path: Path) -> None:
    run_log = tmp_path / "run.mcap"
    RunLogWriter(run_log, {}).close()
    with pytest.raises(FileFormatError, match="is a sirius run log, not a recording"):
        list(can.LogReader(run_log))
    other = tmp_path / "other.mcap"
    other.write_bytes(b"not mcap at all")
    with pytest.raises(FileFormatError, match="not an MCAP file"):
        list(can.LogReader(other))


# --------------------------------------------------------------------------- python-can's tools


def start_logger(path: Path) -> subprocess.Popen[str]:
    proc = subprocess.Popen([PY, "-m", "can.logger", *REAL_CHAIR, "-f", str(path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    assert proc.stdout is not None
    assert "Connected to SimChairBus" in proc.stdout.readline()
    return proc


@pytest.mark.slow
def test_can_logger_writes_and_can_player_replays_mcap(tmp_path: Path) -> None:
    path = tmp_path / "capture.mcap"
    proc = start_logger(path)
    time.sleep(1.5)
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=20)
    assert proc.returncode == 0
    frames = list(can.LogReader(path))
    ids = {m.arbitration_id for m in frames}
    assert ids == {CODEC.encoder_id, CODEC.status_id} and len(frames) > 100
    assert frames[-1].timestamp - frames[0].timestamp > 1.0  # real time
    played = subprocess.run([PY, "-m", "can.player", "-i", "virtual", "--ignore-timestamps",
                             "-v", str(path)], capture_output=True, text=True, timeout=60,
                            check=True)
    shown = re.findall(r"Timestamp:\s+(\S+)\s+ID:\s+(\w+)", played.stdout)
    assert [(float(t), int(i, 16)) for t, i in shown] == [
        (pytest.approx(m.timestamp, abs=1e-6), m.arbitration_id) for m in frames]


@pytest.mark.slow
def test_logconvert_turns_mcap_into_asc_and_back(tmp_path: Path) -> None:
    source = tmp_path / "source.mcap"
    with McapCanWriter(source) as writer:
        for frame in varied_frames()[:3]:
            writer.on_message_received(frame)
    for src, dst in ((source, tmp_path / "mid.asc"), (tmp_path / "mid.asc", tmp_path / "b.mcap")):
        subprocess.run([PY, "-m", "can.logconvert", str(src), str(dst)], check=True,
                       capture_output=True, timeout=60)
    back = list(can.LogReader(tmp_path / "b.mcap"))
    assert [(m.arbitration_id, m.is_extended_id, bytes(m.data)) for m in back] == [
        (m.arbitration_id, m.is_extended_id, bytes(m.data)) for m in varied_frames()[:3]]


@pytest.mark.slow
def test_killed_can_logger_leaves_a_readable_capture(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    proc = start_logger(path)
    time.sleep(2.6)
    proc.kill()
    proc.wait(timeout=20)
    reader = can.LogReader(path)
    frames = list(reader)
    assert isinstance(reader, McapCanReader) and reader.recovered
    assert "footer" in reader.recovery_note
    # flushed about once a second: at least a second's worth of the chair's 110 frames/s
    assert len(frames) > 100
    assert frames[-1].timestamp - frames[0].timestamp > 0.9
