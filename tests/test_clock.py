"""One clock per file (issue 17 item 6): every channel of a recording on one time base, a
capture's own start time kept, and ``plot --truth`` taking only a truth file of the run."""

from __future__ import annotations

import datetime
from pathlib import Path

import can
import pytest
from hypothesis import given
from hypothesis import strategies as st
from mcap.reader import make_reader
from numpy.testing import assert_allclose

from sirius_cli import clock
from sirius_cli.cli import run
from sirius_cli.logs import RawFrameReader, TruthWriter, read_recording
from sirius_cli.records import TruthPose
from tests.conftest import sirius

DATED = datetime.datetime(2021, 6, 1, 9, 30, 15, 250000).timestamp()  # local, as ASC's date


def log_times(path: Path) -> dict[str, list[int]]:
    out: dict[str, list[int]] = {}
    with path.open("rb") as stream:
        for _, channel, message in make_reader(stream).iter_messages(log_time_order=False):
            out.setdefault(channel.topic, []).append(message.log_time)
    return out


@given(st.lists(st.floats(-1e3, 1e3), min_size=1, max_size=20),
       st.integers(0, 2**62), st.integers(0, 2**62))
def test_rebase_keeps_epoch_times(times: list[float], a: int, b: int) -> None:
    poses = [TruthPose(t, 0.0, 0.0, 0.0) for t in times]
    moved = clock.rebase(poses, a, b)
    assert_allclose([b / 1e9 + p.t for p in moved], [a / 1e9 + t for t in times],
                    rtol=0, atol=1e-5)


def test_overlap() -> None:
    assert clock.overlap((0.0, 2.0), (1.0, 5.0)) == 1.0
    assert clock.overlap((0.0, 2.0), (3.0, 5.0)) == -1.0
    assert clock.epoch_span(2_000_000_000, [0.5, 0.0, 1.5]) == (2.0, 3.5)
    assert clock.epoch_span(0, []) is None


@pytest.fixture(scope="module")
def raw_recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("clock") / "raw.mcap"
    assert run(["record", "--script", "bathroom", "--duration", "4", "--raw", "-o",
                str(path)]) == 0
    return path


def test_raw_frames_share_the_encoders_time_base(raw_recording: Path) -> None:
    times = log_times(raw_recording)
    start = read_recording(raw_recording).meta["start_time_ns"]
    assert start > 1.5e18  # the wall clock at recording, not 1970
    raw, enc = times["/can/raw"], times["/sirius/encoders"]
    assert raw[0] == enc[0] == start
    assert abs(raw[-1] - enc[-1]) < 20_000_000  # the last frames: within two frame periods
    frames = list(RawFrameReader(raw_recording))
    assert frames[0].timestamp < 1.0  # the message keeps the simulated frame's own stamp
    assert all(t == start + round((f.timestamp - frames[0].timestamp) * 1e9) or
               abs(t - start - (f.timestamp - frames[0].timestamp) * 1e9) < 2
               for t, f in zip(raw, frames, strict=True))


def test_a_recording_carries_the_foxglove_path(raw_recording: Path) -> None:
    times = log_times(raw_recording)
    start = read_recording(raw_recording).meta["start_time_ns"]
    assert times["/foxglove/path"] == times["/foxglove/path/stops"] == [start]


def test_a_capture_keeps_its_start_time(raw_recording: Path, tmp_path: Path) -> None:
    asc = tmp_path / "dated.asc"
    frames = list(RawFrameReader(raw_recording))
    with can.Logger(asc) as writer:
        for frame in frames:
            frame.timestamp += DATED
            writer(frame)
    out = tmp_path / "from_asc.mcap"
    assert run(["record", "--from-log", str(asc), "-o", str(out)]) == 0
    got = read_recording(out)
    assert abs(got.meta["start_time_ns"] / 1e9 - DATED) < 0.002  # ASC dates hold ms
    want = read_recording(raw_recording).samples
    assert [(s.n_right, s.n_left, s.stop) for s in got.samples] == [
        (s.n_right, s.n_left, s.stop) for s in want]
    assert_allclose([s.t for s in got.samples], [s.t for s in want], atol=1e-5)


def _truth_file(path: Path, start_ns: int, seconds: float) -> Path:
    with TruthWriter(path, {"chair": {}}, start_time_ns=start_ns) as writer:
        for k in range(int(seconds * 10) + 1):
            writer.add(TruthPose(k / 10, 0.01 * k, 0.0, 0.0))
    return path


@pytest.mark.slow
def test_plot_takes_a_truth_file_of_the_run_only(raw_recording: Path, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    from sirius_cli.logs import read_run_log  # noqa: PLC0415

    log = tmp_path / "run.mcap"
    assert run(["replay", str(raw_recording), "-o", str(log)]) == 0
    start = read_run_log(log).meta["start_time_ns"]
    other = _truth_file(tmp_path / "other.mcap", start - 3_600_000_000_000, 30.0)
    code, _, err = sirius(["plot", str(log), "--truth", str(other), "--what", "xy", "-o",
                           str(tmp_path / "xy.png")], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "other.mcap" in err and "do not overlap" in err
    assert not (tmp_path / "xy.png").exists()
    mine = _truth_file(tmp_path / "mine.mcap", start - 1_000_000_000, 30.0)
    code, _, err = sirius(["plot", str(log), "--truth", str(mine), "-o",
                             str(tmp_path / "table.csv")], capsys)
    assert code == 0, err
    assert "has its own true poses" in err  # the simulated replay's own are replaced
    code, _, err = sirius(["plot", str(raw_recording), "--truth", str(mine)], capsys)
    assert code == 2 and "is a recording" in err
