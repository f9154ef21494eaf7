"""The recorder core (issue 4): frames in, the decimator's samples out, exactly.

A scripted drive of the in-process chair must give a path model within 1 cm of the chair's
true path all along; malformed frames are counted, never fatal; captures in python-can's
own formats give the same recording as the live bus; write errors keep what was written.
"""

from __future__ import annotations

import itertools
import math
import subprocess
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import can
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from sirius_cli.config import CanLayout, Decimation, RobotGeometry, SiriusConfig
from sirius_cli.decimate import decimate
from sirius_cli.errors import BadInputError, BusError, FileFormatError
from sirius_cli.kinematics import wrap_angle
from sirius_cli.logs import RawFrameReader, frame_to_json, read_recording
from sirius_cli.path import PathModel, build_path
from sirius_cli.recorder import (
    END_DURATION,
    END_STOPPED,
    END_STREAM,
    LoopHooks,
    Recorder,
    record_bus,
    record_frames,
    record_log,
    record_sim,
)
from sirius_cli.records import REST_COUNTS, EncoderSample, TruthPose
from sirius_cli.samples import SampleColumns
from sirius_drivers.codec import ChairCodec, ChairStatus, default_dbc_path, wrap_int32
from sirius_drivers.script import load_script, parse_script, sample_script
from sirius_drivers.simbus import SimChairBus

CODEC = ChairCodec()
FAST = settings(max_examples=30, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
NEAR_WRAP = 2**31 - 3000  # start counts: the drive crosses the int32 wraparound


def counts_drive(rate: float = 100.0, start: int = NEAR_WRAP) -> tuple[list[float], list[int],
                                                                        list[int]]:
    """Times and unbounded counts of a drive: ramp, cruise, a stop, an in-place turn, rest."""
    legs = [(1.0, 8000.0, 8000.0), (1.0, 0.0, 0.0), (1.5, 4000.0, -4000.0), (0.7, 0.0, 0.0),
            (1.0, 9000.0, 5000.0)]
    t, right, left = [0.0], [start], [start]
    for duration, v_right, v_left in legs:
        for _ in range(round(duration * rate)):
            t.append(t[-1] + 1.0 / rate)
            right.append(right[-1] + round(v_right / rate))
            left.append(left[-1] + round(v_left / rate))
    return t, right, left


def encoder_frames(t: list[float], right: list[int], left: list[int],
                   epoch: float = 1.7e9) -> list[can.Message]:
    return [CODEC.encode_counts(r, lf, epoch + ti) for ti, r, lf in zip(t, right, left,
                                                                       strict=True)]


def expected(frames: list[can.Message]) -> list[EncoderSample]:
    """What the recorder must keep: the offline decimator over the same frames."""
    t0 = frames[0].timestamp
    pairs = [CODEC.decode_counts(f) for f in frames]
    return decimate([f.timestamp - t0 for f in frames], [p[0] for p in pairs],
                    [p[1] for p in pairs], Decimation())


def record(path: Path, frames: list[can.Message], **kwargs: Any) -> Recorder:
    recorder = Recorder(path, **kwargs)
    for frame in frames:
        recorder.feed(frame)
    recorder.close()
    return recorder


# --------------------------------------------------------------------------- exact samples


def test_recorder_keeps_exactly_what_the_decimator_keeps(tmp_path: Path) -> None:
    frames = encoder_frames(*counts_drive())
    recorder = record(tmp_path / "r.mcap", frames)
    got = read_recording(tmp_path / "r.mcap")
    assert list(got.samples.records()) == expected(frames)
    assert not got.recovered
    stats = recorder.stats
    assert (stats.frames, stats.encoder_frames, stats.malformed) == (len(frames), len(frames), 0)
    assert stats.samples == len(got.samples) and stats.stops == 2
    assert got.samples.n_right[0] == wrap_int32(NEAR_WRAP) and got.samples.n_right[-1] > 2**31
    assert stats.elapsed == pytest.approx(5.2)


def test_metadata_is_what_check_and_later_readers_need(tmp_path: Path) -> None:
    config = SiriusConfig(geometry=RobotGeometry(0.2, 0.3, 4096),
                          decimation=Decimation(delta_max=900, stop_time=0.3))
    record(tmp_path / "r.mcap", encoder_frames(*counts_drive()), config=config,
           meta={"bus": {"interface": "virtual", "channel": "x", "bitrate": None}})
    meta = read_recording(tmp_path / "r.mcap").meta
    assert meta["geometry"] == {"wheel_radius": 0.2, "half_track": 0.3, "counts_per_rev": 4096}
    assert meta["decimation"] == {"delta_max": 900, "stop_time": 0.3,
                                  "still_counts": Decimation().still_counts}
    assert meta["dbc"] == "built-in" and meta["signals"]["counts_right"] == "CountsRight"
    assert meta["bus"]["interface"] == "virtual" and meta["end"] == END_STREAM
    assert meta["stats"]["samples"] > 10 and meta["start_time"].startswith("2023-11-14")
    assert meta["start_time_ns"] == 1_700_000_000_000_000_000


def test_the_counts_the_chair_rests_at_are_stored_when_the_stream_ends_in_a_stop(
        tmp_path: Path) -> None:
    """A stream that ends inside a labelled stop ends on the stop; the creep after the label
    (here 20 and 5 counts, within the still tolerance) is not a sample, but its counts are
    the recording's rest (unwrapped, as the samples are)."""
    t, right, left = counts_drive()
    for k in range(1, 91):  # 0.6 s still (the stop is labelled), 0.2 s of creep, 0.1 s still
        t.append(t[-1] + 0.01)
        creeping = 60 < k <= 80
        right.append(right[-1] + (1 if creeping else 0))
        left.append(left[-1] + (1 if creeping and k <= 65 else 0))
    record(tmp_path / "r.mcap", encoder_frames(t, right, left))
    got = read_recording(tmp_path / "r.mcap")
    assert got.meta[REST_COUNTS] == [right[-1], left[-1]]
    last = (int(got.samples.n_right[-1]), int(got.samples.n_left[-1]))
    assert last != (right[-1], left[-1]) and bool(got.samples.stop[-1])


def test_the_rest_of_a_stream_that_ends_moving_is_its_last_sample(tmp_path: Path) -> None:
    t, right, left = counts_drive()
    record(tmp_path / "r.mcap", encoder_frames(t, right, left))
    got = read_recording(tmp_path / "r.mcap")
    assert got.meta[REST_COUNTS] == [int(got.samples.n_right[-1]), int(got.samples.n_left[-1])]


def test_distance_is_the_path_length(tmp_path: Path) -> None:
    frames = encoder_frames(*counts_drive())
    recorder = record(tmp_path / "r.mcap", frames)
    model = build_path(read_recording(tmp_path / "r.mcap").samples, RobotGeometry())
    # the path model's length integrates |ν| along the splines: a hair longer than chords
    assert_allclose(recorder.stats.distance, model.length, rtol=2e-3)
    line = 1.0 * 8000 * RobotGeometry().wheel_radius / RobotGeometry().counts_per_rad
    assert recorder.stats.distance > line  # the first leg alone


# --------------------------------------------------------------------------- bad frames


KINDS = st.sampled_from(["enc", "enc", "enc", "enc", "status", "other", "short", "remote",
                         "error", "late", "ext", "bad_status"])


def mixed_stream(kinds: list[str], steps: list[int]) -> tuple[list[can.Message], dict[str, int]]:
    """A stream of the given kinds; returns the frames and the count of each kind."""
    frames: list[can.Message] = []
    n, t = NEAR_WRAP, 1.7e9
    for kind, step in zip(kinds, steps, strict=True):
        t += 0.01
        if kind == "enc":
            n += step
            frames.append(CODEC.encode_counts(n, -n, t))
        else:
            frames.append(odd_frame(kind, t))
    return frames, {k: kinds.count(k) for k in set(kinds)}


def odd_frame(kind: str, t: float) -> can.Message:
    if kind == "status":
        return CODEC.encode_status(ChairStatus(1, False, 3), t)
    if kind == "late":
        return CODEC.encode_counts(0, 0, t - 1.0)
    make = {"other": dict(arbitration_id=0x123, data=b"\x01"),
            "short": dict(arbitration_id=CODEC.encoder_id, data=b"\x01\x02\x03"),
            "remote": dict(arbitration_id=CODEC.encoder_id, is_remote_frame=True, dlc=8),
            "error": dict(arbitration_id=CODEC.encoder_id, is_error_frame=True,
                          data=bytes(8)),  # an error class that happens to be 0x181
            "ext": dict(arbitration_id=CODEC.encoder_id, is_extended_id=True, data=bytes(8)),
            "bad_status": dict(arbitration_id=CODEC.status_id, data=b"\x01")}[kind]
    return can.Message(timestamp=t, is_extended_id=bool(make.pop("is_extended_id", False)),
                       **make)  # type: ignore[arg-type]


@FAST
@given(st.lists(st.tuples(KINDS, st.integers(0, 400)), min_size=1, max_size=120))
def test_malformed_and_foreign_frames_are_counted_never_fatal(
        tmp_path: Path, drawn: list[tuple[str, int]]) -> None:
    kinds, steps = [k for k, _ in drawn], [s for _, s in drawn]
    frames, count = mixed_stream(kinds, steps)
    recorder = record(tmp_path / "m.mcap", frames)
    stats = recorder.stats
    used, late = in_time_order([f for f, k in zip(frames, kinds, strict=True)
                                if k in ("enc", "late")])
    assert stats.frames == len(frames)
    assert stats.malformed == count.get("short", 0) + count.get("remote", 0) + count.get(
        "bad_status", 0)
    assert stats.error_frames == count.get("error", 0)
    assert stats.status_frames == count.get("status", 0)
    assert stats.other_frames == count.get("other", 0) + count.get("ext", 0)
    assert (stats.out_of_order, stats.encoder_frames) == (late, len(used))
    if used:
        samples = read_recording(tmp_path / "m.mcap").samples.records()
        shift = used[0].timestamp - frames[0].timestamp
        assert [(s.n_right, s.n_left, s.stop) for s in samples] == [
            (s.n_right, s.n_left, s.stop) for s in expected(used)]
        assert_allclose([s.t for s in samples], [s.t + shift for s in expected(used)],
                        atol=1e-6)


def in_time_order(frames: list[can.Message]) -> tuple[list[can.Message], int]:
    """The encoder frames the rule uses (none older than the last used) and the others' count."""
    used: list[can.Message] = []
    for frame in frames:
        if not used or frame.timestamp >= used[-1].timestamp:
            used.append(frame)
    return used, len(frames) - len(used)


def test_last_problem_names_the_malformed_frame(tmp_path: Path) -> None:
    recorder = record(tmp_path / "m.mcap", [odd_frame("short", 1.0), odd_frame("remote", 2.0)])
    assert recorder.stats.malformed == 2
    assert recorder.last_problem == "a remote encoder frame"
    recorder = record(tmp_path / "n.mcap", [odd_frame("short", 1.0)])
    assert "EncoderCounts frame has 3 bytes, expected 8" in recorder.last_problem


@settings(max_examples=200, deadline=None)
@given(st.integers(-(2**31), 2**31 - 1), st.integers(-(2**31), 2**31 - 1))
def test_fast_path_decodes_as_cantools(right: int, left: int) -> None:
    fast = CODEC.counts_struct()
    assert fast is not None
    msg = CODEC.encode_counts(right, left)
    assert fast.unpack_from(msg.data) == CODEC.decode_counts(msg) == (right, left)


def test_another_layout_falls_back_to_cantools(tmp_path: Path) -> None:
    """Big-endian counts in a user's DBC: no struct fast path, the same recording."""
    text = default_dbc_path().read_text()
    text = text.replace("CountsRight : 0|32@1-", "CountsRight : 7|32@0-").replace(
        "CountsLeft : 32|32@1-", "CountsLeft : 39|32@0-")
    dbc = tmp_path / "motorola.dbc"
    dbc.write_text(text)
    codec = ChairCodec(CanLayout(dbc=str(dbc)))
    assert codec.counts_struct() is None
    t, right, left = counts_drive()
    frames = [codec.encode_counts(r, lf, 1.7e9 + ti) for ti, r, lf in zip(t, right, left,
                                                                          strict=True)]
    assert frames[5].data != encoder_frames(t, right, left)[5].data  # a different layout
    config = SiriusConfig(can=CanLayout(dbc=str(dbc)))
    record(tmp_path / "r.mcap", frames, config=config)
    got = read_recording(tmp_path / "r.mcap")
    assert list(got.samples.records()) == expected(encoder_frames(t, right, left))
    assert got.meta["dbc"] == str(dbc)


# --------------------------------------------------------------------------- the drive


def true_path_error(model: PathModel, samples: SampleColumns,
                    truth: dict[float, TruthPose]) -> tuple[float, float, float]:
    """Largest position and heading error at the samples, and of the truth off the path."""
    worst_xy = worst_phi = 0.0
    for piece in model.pieces:
        for index in range(piece.first_sample, piece.first_sample + piece.n_samples):
            x, y, phi = piece.pose(piece.r_at_sample(index))
            true = truth[float(samples.t[index])]
            worst_xy = max(worst_xy, math.hypot(x - true.x, y - true.y))
            worst_phi = max(worst_phi, abs(wrap_angle(phi - true.phi)))
    dense = np.concatenate([np.column_stack(p.dense(8)[1][:2]) for p in model.pieces])
    poses = np.array([(p.x, p.y) for p in truth.values()])
    off = np.sqrt(((poses[:, None, :] - dense[None, :, :]) ** 2).sum(-1)).min(axis=1)
    return worst_xy, worst_phi, float(off.max())


REVERSING = """
[[segment]]
linear = 0.5
distance = 1.2
[[segment]]
stop = 2.5
[[segment]]
linear = -0.3
angular = 0.4
angle = 1.0
[[segment]]
stop = 2.5
[[segment]]
turn_deg = -120
[[segment]]
linear = 0.4
angular = -0.2
duration = 3.0
"""


@pytest.mark.slow
@pytest.mark.parametrize("script", ["bathroom", "corridor", "reversing"])
def test_scripted_drive_matches_the_true_path_within_1_cm(tmp_path: Path, script: str) -> None:
    bus = SimChairBus(seed=3)
    truth: dict[float, TruthPose] = {}

    def seen(msg: can.Message) -> None:
        if msg.arbitration_id == CODEC.encoder_id:
            truth[msg.timestamp] = bus.truth()

    drive = (parse_script(REVERSING, "reversing") if script == "reversing"
             else load_script(sample_script(script)))
    recorder = Recorder(tmp_path / "drive.mcap")
    result = record_sim(drive, recorder, bus=bus, on_frame=seen)
    recorder.close(result.end)
    bus.shutdown()
    got = read_recording(tmp_path / "drive.mcap")
    assert result.end == END_STREAM and len(got.samples) > 200
    model = build_path(got.samples, RobotGeometry())
    xy, phi, off = true_path_error(model, got.samples, truth)
    assert xy < 0.01 and off < 0.01 and phi < 0.01, (xy, off, phi)
    end = result.truth
    assert math.hypot(model.end_pose[0] - end.x, model.end_pose[1] - end.y) < 0.01
    stops = [s for s in got.samples.records() if s.stop]
    assert len(stops) == recorder.stats.stops
    if script == "reversing":
        assert len(stops) >= 2  # its two 2.5 s stops
    geometry = RobotGeometry()  # a wheel creeps at most still_counts in a stop's window
    creep = Decimation().still_counts / geometry.counts_per_rad * geometry.wheel_radius
    for stop in stops:  # each label marks a real standstill of the chair
        window = [p for t, p in truth.items() if stop.t - 0.5 <= t <= stop.t]
        moved = max(math.hypot(p.x - window[-1].x, p.y - window[-1].y) for p in window)
        assert moved <= creep, (stop, moved)


def test_sim_duration_stops_in_simulated_time(tmp_path: Path) -> None:
    recorder = Recorder(tmp_path / "d.mcap")
    result = record_sim(load_script(sample_script("corridor")), recorder, duration=2.0)
    recorder.close(result.end)
    assert result.end == END_DURATION
    assert recorder.stats.elapsed == pytest.approx(2.0, abs=0.011)


# --------------------------------------------------------------------------- captures


def sim_frames() -> list[can.Message]:
    """A drive's frames as a bus capture would have them: the chair's and the commands."""
    bus = SimChairBus(receive_own_messages=True)
    frames: list[can.Message] = []
    recorder = Recorder("/dev/null")
    record_sim(load_script(sample_script("bathroom")), recorder, bus=bus,
               on_frame=frames.append)
    bus.shutdown()
    extra = [can.Message(timestamp=3.005, arbitration_id=CODEC.encoder_id, is_extended_id=True,
                         data=bytes(8)),
             can.Message(timestamp=3.006, arbitration_id=0x7FF, is_remote_frame=True,
                         is_extended_id=False, dlc=2)]
    return sorted(frames + extra, key=lambda m: m.timestamp)


def write_capture(path: Path, frames: list[can.Message]) -> None:
    writer = can.Logger(path)
    for frame in frames:
        writer(frame)
    if isinstance(writer, can.SqliteWriter):  # it drops what is queued at stop
        while not writer.buffer.empty():
            pass
    writer.stop()


@pytest.fixture(scope="module")
def capture_frames() -> list[can.Message]:
    return sim_frames()


@pytest.mark.slow
@pytest.mark.parametrize("suffix", [".asc", ".blf", ".log", ".csv", ".trc", ".db", ".mcap",
                                    ".log.gz"])
def test_capture_gives_the_recording_of_the_live_bus(
        tmp_path: Path, capture_frames: list[can.Message], suffix: str) -> None:
    live = record(tmp_path / "live.mcap", capture_frames)
    write_capture(tmp_path / f"cap{suffix}", capture_frames)
    recorder = Recorder(tmp_path / "from_log.mcap")
    end = record_log(tmp_path / f"cap{suffix}", recorder)
    recorder.close(end)
    want = read_recording(tmp_path / "live.mcap").samples.records()
    got = read_recording(tmp_path / "from_log.mcap").samples.records()
    assert end == END_STREAM and len(got) == len(want) > 200
    assert [(s.n_right, s.n_left, s.stop) for s in got] == [
        (s.n_right, s.n_left, s.stop) for s in want]
    # BLF stores whole nanoseconds (it truncates), the text formats microseconds: exact here
    assert_allclose([s.t for s in got], [s.t for s in want], rtol=0, atol=2e-9)
    dropped = 1 if suffix == ".trc" else 0  # python-can's TRC writer skips remote frames
    assert recorder.stats.other_frames == live.stats.other_frames - dropped


def test_raw_channel_holds_every_frame_fed(tmp_path: Path,
                                           capture_frames: list[can.Message]) -> None:
    record(tmp_path / "raw.mcap", capture_frames, raw=True)
    back = list(RawFrameReader(tmp_path / "raw.mcap"))
    assert [frame_to_json(m) for m in back] == [frame_to_json(m) for m in capture_frames]
    again = Recorder(tmp_path / "again.mcap")
    record_frames(back, again)
    again.close()
    assert read_recording(tmp_path / "again.mcap").samples == read_recording(
        tmp_path / "raw.mcap").samples


@pytest.mark.parametrize(("content", "problem"), [
    (None, "no such capture file"),
    (b"hello", r"No read support for unknown log format \".txt\""),
])
def test_bad_capture_is_a_file_format_error(tmp_path: Path, content: bytes | None,
                                            problem: str) -> None:
    path = tmp_path / ("missing.asc" if content is None else "notes.txt")
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(FileFormatError, match=problem):
        record_log(path, Recorder(tmp_path / "x.mcap"))


def test_unparsable_capture_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "broken.blf"
    path.write_bytes(b"LOGG" + bytes(200))
    with pytest.raises(FileFormatError, match=r"broken\.blf: "):
        record_log(path, Recorder(tmp_path / "x.mcap"))


def test_capture_duration_takes_the_first_seconds(tmp_path: Path,
                                                  capture_frames: list[can.Message]) -> None:
    recorder = Recorder(tmp_path / "d.mcap")
    assert record_frames(capture_frames, recorder, duration=3.0) == END_DURATION
    recorder.close()
    assert recorder.stats.elapsed <= 3.0 and recorder.stats.elapsed > 2.95


# --------------------------------------------------------------------------- live bus


@pytest.fixture
def channel() -> Iterator[tuple[can.BusABC, can.BusABC]]:
    """A sender and a receiver on a fresh python-can virtual channel."""
    name = f"rec-{id(object())}"
    rx = can.Bus(interface="virtual", channel=name, can_filters=CODEC.chair_filters())
    tx = can.Bus(interface="virtual", channel=name, preserve_timestamps=True)
    yield tx, rx
    tx.shutdown()
    rx.shutdown()


def test_bus_loop_records_what_was_sent_and_filters_at_the_bus(
        tmp_path: Path, channel: tuple[can.BusABC, can.BusABC]) -> None:
    tx, rx = channel
    frames = encoder_frames(*counts_drive())
    for frame in frames:
        tx.send(frame)
        tx.send(can.Message(timestamp=frame.timestamp, arbitration_id=0x201, data=bytes(8),
                            is_extended_id=False))
    recorder = Recorder(tmp_path / "bus.mcap")
    assert record_bus(rx, recorder, duration=0.3) == END_DURATION
    recorder.close()
    assert recorder.stats.frames == len(frames)  # the commands never reached the recorder
    assert list(read_recording(tmp_path / "bus.mcap").samples.records()) == expected(frames)


def test_bus_loop_warns_when_no_encoder_frame_comes(
        tmp_path: Path, channel: tuple[can.BusABC, can.BusABC]) -> None:
    tx, rx = channel
    warnings: list[str] = []
    tx.send(CODEC.encode_status(ChairStatus(0, False, 0), 1.0))
    tx.send(odd_frame("short", 1.1))
    recorder = Recorder(tmp_path / "quiet.mcap")
    hooks = LoopHooks(on_warning=warnings.append, quiet_warning=0.2)
    record_bus(rx, recorder, duration=0.5, hooks=hooks)
    recorder.close()
    assert any(w.startswith("malformed frame") for w in warnings), warnings
    assert any("no encoder frame (EncoderCounts, 0x181) for 0 s — 2 frame(s) of other ids" in w
               for w in warnings), warnings
    assert len(warnings) == 2  # each warning once
    assert len(read_recording(tmp_path / "quiet.mcap").samples) == 0


def test_bus_loop_stops_on_request_and_reports_status(
        tmp_path: Path, channel: tuple[can.BusABC, can.BusABC]) -> None:
    _, rx = channel
    calls = itertools.count()
    statuses: list[int] = []
    hooks = LoopHooks(should_stop=lambda: next(calls) >= 3,
                      on_status=lambda s: statuses.append(s.frames), status_interval=0.0)
    recorder = Recorder(tmp_path / "s.mcap")
    assert record_bus(rx, recorder, hooks=hooks, poll=0.01) == END_STOPPED
    recorder.close(END_STOPPED)
    assert statuses == [0, 0, 0, 0]
    assert read_recording(tmp_path / "s.mcap").meta["end"] == END_STOPPED


def test_a_failing_bus_is_a_bus_error_and_the_file_survives(
        tmp_path: Path, channel: tuple[can.BusABC, can.BusABC]) -> None:
    tx, rx = channel
    for frame in encoder_frames(*counts_drive()):
        tx.send(frame)
    recorder = Recorder(tmp_path / "b.mcap")
    hooks = LoopHooks(on_status=lambda s: rx.shutdown(), status_interval=0.0)
    with pytest.raises(BusError, match=r"reading .* failed"):
        record_bus(rx, recorder, hooks=hooks)
    recorder.close("error")
    got = read_recording(tmp_path / "b.mcap")
    assert len(got.samples) > 10 and got.meta["end"] == "error"


# --------------------------------------------------------------------------- durability


def test_poll_flushes_so_an_open_recording_reads_back(tmp_path: Path) -> None:
    now = [0.0]
    recorder = Recorder(tmp_path / "open.mcap", clock=lambda: now[0], live=True)
    frames = encoder_frames(*counts_drive())
    for frame in frames[:300]:
        recorder.feed(frame)
    kept = recorder.stats.samples
    now[0] = 1.5
    recorder.poll()
    early = read_recording(tmp_path / "open.mcap")
    assert early.recovered and len(early.samples) == kept > 10
    assert "footer" in early.recovery_note
    recorder.close()


def test_no_frames_still_gives_a_complete_recording(tmp_path: Path) -> None:
    recorder = Recorder(tmp_path / "empty.mcap")
    assert recorder.close().frames == 0
    got = read_recording(tmp_path / "empty.mcap")
    assert len(got.samples) == 0 and not got.recovered and got.meta["stats"]["frames"] == 0


@pytest.mark.parametrize(("where", "problem"), [
    ("dir", "cannot create the file: it is a directory"),
    ("missing/x.mcap", "cannot create the file: No such file or directory"),
])
def test_unwritable_path_fails_at_once(tmp_path: Path, where: str, problem: str) -> None:
    path = tmp_path if where == "dir" else tmp_path / where
    with pytest.raises(BadInputError, match=problem):
        Recorder(path)


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="no /dev/full here")
def test_full_disk_is_a_bad_input_error_and_close_keeps_quiet() -> None:
    recorder = Recorder("/dev/full")
    with pytest.raises(BadInputError, match="/dev/full: cannot write: No space left"):
        recorder.feed(encoder_frames([0.0], [1], [1])[0])
    assert recorder.failure is not None
    recorder.close()  # releases the file; the failure stays the error to report


FILLED = textwrap.dedent("""
    import resource, sys
    from sirius_cli.errors import BadInputError
    from sirius_cli.recorder import Recorder, record_frames
    from tests.test_recorder import encoder_frames, counts_drive
    frames = encoder_frames(*counts_drive(rate=2000.0)) * 1
    resource.setrlimit(resource.RLIMIT_FSIZE, (40_000, 40_000))
    tick = iter(range(10**9))
    recorder = Recorder(sys.argv[1], raw=True, clock=lambda: float(next(tick)),
                        live=sys.argv[2] == "live")
    try:
        record_frames(frames, recorder)
    except BadInputError as exc:
        print(exc)
    recorder.close()
    print(recorder.stats.samples, recorder.stats.raw_frames)
""")


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["live", "atomic"])
def test_a_disk_that_fills_up_keeps_what_was_flushed(tmp_path: Path, mode: str) -> None:
    path = tmp_path / "full.mcap"
    done = subprocess.run([sys.executable, "-c", FILLED, str(path), mode], capture_output=True,
                          text=True, timeout=60, check=False, cwd=Path(__file__).parent.parent)
    assert done.returncode == 0, done.stderr
    message, counts = done.stdout.strip().splitlines()
    assert message == f"{path}: cannot write: File too large"
    if mode == "atomic":  # no file, and no half-written leftover beside it
        assert list(tmp_path.iterdir()) == []
        return
    got = read_recording(path)
    assert got.recovered and 0 < len(got.samples) <= int(counts.split()[0])
    assert path.stat().st_size <= 40_000


def test_status_frames_give_their_state_and_bad_ones_count_every_time(tmp_path: Path) -> None:
    recorder = Recorder(tmp_path / "s.mcap")
    seen = []
    for state in (1, 2, 1, 3, 3, 1):  # repeated payloads come from the memo, new ones decode
        recorder.feed(CODEC.encode_status(ChairStatus(state, state == 3, 7), 0.1))
        seen.append(recorder.last_status)
    short = can.Message(arbitration_id=CODEC.status_id, data=b"\x01", is_extended_id=False)
    recorder.feed(short)
    recorder.feed(short)
    recorder.close()
    assert seen == [1, 2, 1, 3, 3, 1]
    assert (recorder.status_frames, recorder.malformed, recorder.last_status) == (6, 2, 1)


# ------------------------------------------- a candump capture without can.Message (issue 18)


@pytest.mark.slow
@FAST
@given(st.lists(st.tuples(KINDS, st.integers(0, 400)), min_size=1, max_size=120),
       st.booleans(), st.sampled_from([None, 0.3]))
def test_candump_fields_record_as_the_frames_do(
        tmp_path: Path, drawn: list[tuple[str, int]], raw: bool, duration: float | None) -> None:
    """record --from-log of a candump capture (its frames' fields, no can.Message each) makes
    the recording python-can's frames of the same capture make, fed one by one."""
    frames, _ = mixed_stream([k for k, _ in drawn], [s for _, s in drawn])
    capture = tmp_path / "cap.log"
    write_capture(capture, frames)
    fast = Recorder(tmp_path / "fast.mcap", raw=raw)
    end_fast = record_log(capture, fast, duration=duration)
    fast.close(end_fast)
    slow = Recorder(tmp_path / "slow.mcap", raw=raw)
    with can.CanutilsLogReader(capture) as reader:
        end_slow = record_frames(reader, slow, duration=duration)
    slow.close(end_slow)
    assert end_fast == end_slow
    assert fast.stats == slow.stats
    assert (read_recording(tmp_path / "fast.mcap").samples.records()
            == read_recording(tmp_path / "slow.mcap").samples.records())
