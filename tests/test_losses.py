"""Lost encoder frames are counted, warned about, and written into the summary and metadata."""

from __future__ import annotations

from pathlib import Path

import can
import pytest

from sirius_cli.logs import read_recording
from sirius_cli.recorder import PERIOD_FRAMES, LoopHooks, Recorder, record_frames
from tests.test_recorder import CODEC, counts_drive, encoder_frames


def _drive(rate: float = 100.0) -> list[can.Message]:
    return encoder_frames(*counts_drive(rate=rate))


@pytest.mark.parametrize("rate", [100.0, 50.0, 250.0])
def test_a_whole_stream_loses_nothing(tmp_path: Path, rate: float) -> None:
    rec = Recorder(tmp_path / "r.mcap")
    for msg in _drive(rate):
        rec.feed(msg)
    stats = rec.close()
    assert stats.lost_frames == 0 and stats.encoder_period == pytest.approx(1 / rate, rel=1e-4)


@pytest.mark.parametrize("dropped", [[10], [3, 4, 5], [200, 201, 300, 400, 401, 402, 403]])
def test_gaps_count_exactly_the_frames_dropped(tmp_path: Path, dropped: list[int]) -> None:
    frames = [f for i, f in enumerate(_drive()) if i not in dropped]
    warnings: list[str] = []
    out = tmp_path / "r.mcap"
    rec = Recorder(out)
    record_frames(frames, rec, hooks=LoopHooks(on_warning=warnings.append))
    stats = rec.close()
    assert stats.lost_frames == len(dropped)  # also those before the period was known
    assert any("encoder frame(s) lost" in w for w in warnings), warnings
    meta = read_recording(out).meta
    assert meta["stats"]["lost_frames"] == len(dropped)
    assert meta["stats"]["encoder_period"] == pytest.approx(0.01, rel=1e-4)


def test_early_gaps_are_counted_once_the_period_is_known(tmp_path: Path) -> None:
    frames = [f for i, f in enumerate(_drive()) if i != 2]
    rec = Recorder(tmp_path / "r.mcap")
    for msg in frames[:PERIOD_FRAMES - 5]:
        rec.feed(msg)
    assert rec.stats.lost_frames == 0  # not yet known
    for msg in frames[PERIOD_FRAMES - 5:]:
        rec.feed(msg)
    assert rec.close().lost_frames == 1


def test_socketcan_overflow_error_frames_are_overruns(tmp_path: Path) -> None:
    rec = Recorder(tmp_path / "r.mcap")
    overflow = can.Message(arbitration_id=0x4, is_error_frame=True, is_extended_id=True,
                           data=bytes([0, 0x01, 0, 0, 0, 0, 0, 0]), timestamp=1.7e9)
    other = can.Message(arbitration_id=0x8, is_error_frame=True, is_extended_id=True,
                        data=bytes(8), timestamp=1.7e9)  # a protocol error: no loss
    for msg in [overflow, other, overflow]:
        rec.feed(msg)
    stats = rec.close()
    assert stats.overruns == 2 and stats.error_frames == 3


def test_the_summary_names_the_losses(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                      ) -> None:
    capture = tmp_path / "c.log"
    frames = [f for i, f in enumerate(_drive()) if i % 97 != 50]
    with can.Logger(capture) as logger:
        for msg in frames:
            logger(msg)
    from conftest import sirius  # noqa: PLC0415
    code, out, err = sirius(["record", "--from-log", str(capture), "-o",
                             str(tmp_path / "r.mcap")], capsys)
    lost = sum(1 for i in range(len(_drive())) if i % 97 == 50)
    assert code == 0, err
    assert f"{lost} encoder frame(s) lost" in out and "warning" in err
    assert CODEC.encoder_id  # the chair's layout
