"""The DBC codec: round trips, wraparound, the built-in layout, user layouts, bad frames."""

from __future__ import annotations

from pathlib import Path

import can
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sirius_cli.config import CanLayout
from sirius_cli.errors import ConfigError, FrameError
from sirius_drivers import ChairCodec, ChairStatus, default_dbc_path, wrap_int32

CODEC = ChairCodec()
INT32 = st.integers(-(2**31), 2**31 - 1)


def test_builtin_layout_ids() -> None:
    assert (CODEC.encoder_id, CODEC.command_id, CODEC.status_id) == (0x181, 0x201, 0x281)
    assert default_dbc_path().is_file()
    ids = {f["can_id"] for f in CODEC.chair_filters()}
    assert ids == {0x181, 0x281}


@given(INT32, INT32)
def test_counts_round_trip(right: int, left: int) -> None:
    msg = CODEC.encode_counts(right, left)
    assert msg.arbitration_id == 0x181 and msg.dlc == 8 and not msg.is_extended_id
    assert CODEC.decode_counts(msg) == (right, left)


@given(st.integers(-(2**40), 2**40), st.integers(-(2**40), 2**40))
def test_unbounded_counts_are_sent_wrapped(right: int, left: int) -> None:
    assert CODEC.decode_counts(CODEC.encode_counts(right, left)) == (
        wrap_int32(right),
        wrap_int32(left),
    )


def test_wrap_int32_edges() -> None:
    assert wrap_int32(2**31 - 1) == 2**31 - 1
    assert wrap_int32(2**31) == -(2**31)
    assert wrap_int32(-(2**31) - 1) == 2**31 - 1
    assert wrap_int32(2**32 + 5) == 5


@given(st.floats(-200, 200), st.floats(-200, 200))
def test_commands_round_trip_to_the_scale(right: float, left: float) -> None:
    got = CODEC.decode_command(CODEC.encode_command(right, left))
    assert got == pytest.approx((right, left), abs=0.5e-4 + 1e-12)


def test_command_out_of_range_is_an_error() -> None:
    with pytest.raises(FrameError, match="WheelSpeedCmd"):
        CODEC.encode_command(1e6, 0.0)


@given(st.sampled_from([0, 1, 2, 3]), st.booleans(), st.integers(0, 10_000))
def test_status_round_trip(state: int, estop: bool, counter: int) -> None:
    got = CODEC.decode_status(CODEC.encode_status(ChairStatus(state, estop, counter)))
    assert got == ChairStatus(state, estop, counter % 256)


def test_short_frame_is_a_frame_error() -> None:
    msg = can.Message(arbitration_id=0x181, data=b"\x01\x02\x03", is_extended_id=False)
    with pytest.raises(FrameError, match="3 bytes, expected 8"):
        CODEC.decode_counts(msg)


def test_wrong_id_is_a_frame_error() -> None:
    with pytest.raises(FrameError, match="not EncoderCounts"):
        CODEC.decode_counts(CODEC.encode_command(0.0, 0.0))


def test_user_dbc_with_other_names(tmp_path: Path) -> None:
    text = default_dbc_path().read_text()
    text = text.replace("EncoderCounts", "Odo").replace("CountsRight", "R").replace("385", "400")
    dbc = tmp_path / "mine.dbc"
    dbc.write_text(text)
    codec = ChairCodec(CanLayout(dbc=str(dbc), encoder_message="Odo", counts_right="R"))
    assert codec.encoder_id == 400
    assert codec.decode_counts(codec.encode_counts(7, -9)) == (7, -9)


@pytest.mark.parametrize(
    ("layout", "message"),
    [
        (CanLayout(encoder_message="Nope"), "no message named 'Nope'"),
        (CanLayout(speed_left="Nope"), "WheelSpeedCmd has no signal 'Nope'"),
        (CanLayout(dbc="/nonexistent/chair.dbc"), "DBC file not found"),
    ],
)
def test_bad_layouts(layout: CanLayout, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        ChairCodec(layout)


def test_not_a_dbc(tmp_path: Path) -> None:
    bad = tmp_path / "junk.dbc"
    bad.write_text("this is not a dbc file {{{")
    with pytest.raises(ConfigError, match=r"junk\.dbc: not a valid DBC file"):
        ChairCodec(CanLayout(dbc=str(bad)))


@given(st.lists(st.floats(-250.0, 250.0), min_size=1, max_size=40),
       st.lists(st.floats(-250.0, 250.0), min_size=1, max_size=40))
def test_quantise_commands_equals_quantise_command(right: list[float], left: list[float]) -> None:
    """The batch engine's array quantisation is the frame's, element by element."""
    codec = ChairCodec(CanLayout())
    n = min(len(right), len(left))
    r, lf = np.array(right[:n]), np.array(left[:n])
    qr, ql, ok = codec.quantise_commands(r, lf)
    for i in range(n):
        inside = -200.0 <= r[i] <= 200.0 and -200.0 <= lf[i] <= 200.0
        assert bool(ok[i]) == inside
        if inside:
            assert (qr[i], ql[i]) == codec.quantise_command(float(r[i]), float(lf[i]))


@pytest.mark.parametrize(("scale", "kind"), [("1,0", "Identity"), ("2,1", "LinearInteger"),
                                             ("0.01,0.5", "Linear")])
def test_quantise_commands_with_other_linear_scales(tmp_path: Path, scale: str,
                                                    kind: str) -> None:
    """A chair's own DBC may scale the speeds by 1 or by whole numbers (other cantools
    conversions): the array quantisation follows each, as the frame round trip does."""
    text = default_dbc_path().read_text().replace("(0.0001,0) [-200|200]", f"({scale}) [-99|99]")
    dbc = tmp_path / "scaled.dbc"
    dbc.write_text(text)
    codec = ChairCodec(CanLayout(dbc=str(dbc)))
    assert kind in type(codec._cmd.get_signal_by_name("SpeedRight").conversion).__name__
    values = np.linspace(-120.0, 120.0, 997)
    qr, ql, ok = codec.quantise_commands(values, -values)
    for i, v in enumerate(values):
        assert bool(ok[i]) == (abs(v) <= 99.0)
        if ok[i]:
            frame = codec.decode_command(codec.encode_command(float(v), float(-v)))
            assert (qr[i], ql[i]) == frame
