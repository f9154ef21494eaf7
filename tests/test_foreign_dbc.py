"""The simulated chair speaks any DBC the recorder reads (issue 17 item 5): three foreign
layouts in tests/data (29-bit big-endian with a 4-bit counter; unsigned counts with offset
speeds and a 12-bit counter; big-endian counts left-first with a 3-bit counter that stops
at 6), each driven end to end: ``sirius sim`` on a bus, ``record``, ``replay``."""

from __future__ import annotations

import dataclasses
import threading
import time
import uuid
from pathlib import Path

import can
import cantools
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sirius_cli.cli import run
from sirius_cli.config import CanLayout, load_config
from sirius_cli.logs import RawFrameReader, read_recording, read_run_log, read_truth
from sirius_drivers.codec import ChairCodec, ChairStatus, signal_range

DATA = Path(__file__).parent / "data"
LAYOUTS = ("chair_ext29_motorola", "chair_unsigned_offset", "chair_left_first")

def config_file(tmp_path: Path, name: str) -> Path:
    """The layout's [can] names with its DBC, as a config file of its own."""
    text = (DATA / f"{name}.toml").read_text().replace(
        "[can]\n", f"[can]\ndbc = {str(DATA / f'{name}.dbc')!r}\n".replace("'", '"'))
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return path


def codec_of(name: str) -> ChairCodec:
    layout = load_config(DATA / f"{name}.toml").can
    return ChairCodec(dataclasses.replace(layout, dbc=str(DATA / f"{name}.dbc")))


CODECS = {name: codec_of(name) for name in LAYOUTS}


@pytest.mark.parametrize("name", LAYOUTS)
@given(right=st.integers(-(2**40), 2**40), left=st.integers(-(2**40), 2**40),
       counter=st.integers(0, 10**6), state=st.integers(0, 3))
def test_counts_and_counters_wrap_at_the_signals_width(name: str, right: int, left: int,
                                                       counter: int, state: int) -> None:
    codec = CODECS[name]
    got = codec.decode_counts(codec.encode_counts(right, left))
    assert (got[0] - right) % 2**32 == 0 and (got[1] - left) % 2**32 == 0  # what Unwrapper needs
    status = codec.decode_status(codec.encode_status(ChairStatus(state, True, counter)))
    signal = codec._sta.get_signal_by_name(codec.layout.status_counter)
    low, high = signal_range(signal)
    assert low <= status.counter <= high
    assert (status.counter - counter) % (high - low + 1) == 0
    assert (status.state, status.estop) == (state, True)


def test_the_counter_ranges_are_the_dbcs() -> None:
    spans = {n: signal_range(CODECS[n]._sta.get_signal_by_name(CODECS[n].layout.status_counter))
             for n in LAYOUTS}
    assert spans == {"chair_ext29_motorola": (0, 15), "chair_unsigned_offset": (0, 4095),
                     "chair_left_first": (0, 6)}


def test_a_29_bit_command_is_obeyed_and_an_11_bit_one_with_its_number_is_not() -> None:
    codec = CODECS["chair_ext29_motorola"]
    frame = codec.encode_command(1.0, 1.0)
    assert frame.is_extended_id and codec.is_command(frame)
    assert not codec.is_command(can.Message(arbitration_id=frame.arbitration_id & 0x7FF,
                                            is_extended_id=False, data=frame.data))


@pytest.mark.slow
@pytest.mark.parametrize("name", LAYOUTS)
def test_record_and_replay_with_a_foreign_dbc(tmp_path: Path, name: str) -> None:
    config = config_file(tmp_path, name)
    rec, log = tmp_path / "drive.mcap", tmp_path / "drive.run.mcap"
    assert run(["record", "--script", "bathroom", "--raw", "--config", str(config),
                "--dbc", str(DATA / f"{name}.dbc"), "-o", str(rec)]) == 0
    db = cantools.database.load_file(str(DATA / f"{name}.dbc"))
    codec = CODECS[name]
    recording = read_recording(rec)
    assert recording.meta["frame_ids"]["encoder"] == codec.encoder_id
    assert len(recording.samples) > 20
    extended = {m.frame_id: m.is_extended_frame for m in db.messages}
    frames = list(RawFrameReader(rec))
    assert {(f.arbitration_id, f.is_extended_id) for f in frames} == set(extended.items())
    assert run(["replay", str(rec), "--config", str(config), "-o", str(log)]) == 0
    replayed = read_run_log(log)
    assert replayed.meta["outcome"] == "completed"
    last = replayed.truth[-1]
    assert abs(last.x) < 0.05 and abs(last.y) < 0.05  # truly back at the start


@pytest.mark.slow
def test_sirius_sim_on_a_bus_speaks_the_29_bit_layout(tmp_path: Path) -> None:
    """``sirius sim`` (in a thread) obeys 29-bit commands for longer than a 4-bit counter
    lasts (it crashed after 1.6 s with ``counter % 256``); its frames, captured as ASC, make
    a recording that replays."""
    name = "chair_ext29_motorola"
    config, codec = config_file(tmp_path, name), CODECS[name]
    channel, truth = f"dbc-{uuid.uuid4().hex}", tmp_path / "truth.mcap"
    codes: list[int] = []
    sim = threading.Thread(target=lambda: codes.append(run(
        ["sim", "-i", "virtual", "-c", channel, "--config", str(config), "--duration", "2.5",
         "--truth", str(truth)])))
    capture = tmp_path / "capture.asc"
    with can.Bus(interface="virtual", channel=channel) as bus, can.Logger(capture) as log:
        sim.start()
        end = time.monotonic() + 2.4
        while time.monotonic() < end:
            bus.send(codec.encode_command(3.0 if time.monotonic() < end - 0.6 else 0.0, 3.0))
            time.sleep(0.02)
            while (msg := bus.recv(0.0)) is not None:
                log(msg)
    sim.join(10)
    assert codes == [0]
    assert read_truth(truth).truth[-1].x > 0.3  # the chair drove: commands were obeyed
    counters = [codec.decode_status(m).counter for m in can.LogReader(capture)
                if m.arbitration_id == codec.status_id]
    assert len(counters) >= 20 and 15 in counters and counters.count(0) >= 2  # wrapped
    rec, log_file = tmp_path / "capture.mcap", tmp_path / "capture.run.mcap"
    assert run(["record", "--from-log", str(capture), "--config", str(config), "-o",
                str(rec)]) == 0
    assert len(read_recording(rec).samples) >= 2
    assert run(["replay", str(rec), "--config", str(config), "-o", str(log_file)]) == 0


def test_a_layout_object_is_what_the_config_gives() -> None:
    assert CODECS["chair_left_first"].layout == CanLayout(
        dbc=CODECS["chair_left_first"].layout.dbc, encoder_message="Wheels", counts_right="R",
        counts_left="L", command_message="Speeds", speed_right="SR", speed_left="SL",
        status_message="Heart", status_state="S", status_estop="E", status_counter="C")
