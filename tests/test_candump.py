"""The fast candump reader gives python-can's frames, and python-can's errors, line for line."""

from __future__ import annotations

from pathlib import Path

import can
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sirius_cli.candump import CandumpReader, message_of

ATTRS = ("timestamp", "arbitration_id", "is_extended_id", "is_remote_frame", "is_error_frame",
         "is_fd", "is_rx", "bitrate_switch", "error_state_indicator", "dlc", "data", "channel")


def frames_st() -> st.SearchStrategy[can.Message]:
    def build(ts: float, ext: bool, ident: int, kind: str, data: bytes, channel: str | int,
              rx: bool, brs: bool) -> can.Message:
        ident &= 0x1FFFFFFF if ext else 0x7FF
        if kind == "error":
            return can.Message(timestamp=ts, is_error_frame=True, channel=channel)
        if kind == "remote":
            return can.Message(timestamp=ts, arbitration_id=ident, is_extended_id=ext,
                               is_remote_frame=True, dlc=len(data[:8]), channel=channel,
                               is_rx=rx)
        fd = kind == "fd"
        return can.Message(timestamp=ts, arbitration_id=ident, is_extended_id=ext, is_fd=fd,
                           bitrate_switch=fd and brs, data=data if fd else data[:8],
                           channel=channel, is_rx=rx)

    return st.builds(build, st.floats(0, 2e9), st.booleans(), st.integers(0, 2**29 - 1),
                     st.sampled_from(["data", "data", "data", "remote", "error", "fd"]),
                     st.binary(max_size=64), st.sampled_from(["can0", "vcan1", 0, 3]),
                     st.booleans(), st.booleans())


def both(path: Path) -> tuple[list[can.Message], list[can.Message]]:
    with can.CanutilsLogReader(path) as slow, CandumpReader(path) as fast:
        return list(slow), list(fast)


def same(a: can.Message, b: can.Message) -> bool:
    return all(getattr(a, k) == getattr(b, k) for k in ATTRS) and type(a.data) is type(b.data)


@pytest.mark.slow
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(frames=st.lists(frames_st(), max_size=40))
def test_frames_python_can_writes_read_back_the_same(tmp_path: Path,
                                                     frames: list[can.Message]) -> None:
    path = tmp_path / "cap.log"
    with can.Logger(str(path)) as log:
        for frame in frames:
            log(frame)
    slow, fast = both(path)
    assert len(slow) == len(fast) == len(frames)
    assert all(same(a, b) for a, b in zip(slow, fast, strict=True))


ODD_LINES = [
    "(1.5) can0 181#0102030405060708",
    "(1.5) can0 181#0102030405060708 T",
    "(1.5) can0 181#0102030405060708 r",
    "(1.5) 2 1FFFFFFF#",
    "(1.5) can0 181#010",  # odd length: python-can keeps the half byte
    "(1.5) can0 181#+1",  # int() takes a sign where fromhex does not
    "(1.5) can0 181#R",
    "(1.5) can0 181#R5",
    "(1.5) can0 181##10102",
    "(1.5) can0 200000AA#0000000000000000",  # the error-frame flag
    "",
    "   ",
]

BAD_LINES = ["(1.5) can0", "(x) can0 181#00", "(1.5) can0 181", "(1.5) can0 181#zz",
             "(1.5) can0 zz#00", "(1.5) can0 181#00 R extra", "a b c d e"]


@pytest.mark.parametrize("line", ODD_LINES)
def test_every_kind_of_line_reads_as_python_can_reads_it(tmp_path: Path, line: str) -> None:
    path = tmp_path / "cap.log"
    path.write_text(line + "\n")
    slow, fast = both(path)
    assert len(slow) == len(fast) and all(same(a, b) for a, b in zip(slow, fast, strict=True))


@pytest.mark.parametrize("line", BAD_LINES)
def test_lines_python_can_refuses_are_refused_alike(tmp_path: Path, line: str) -> None:
    path = tmp_path / "cap.log"
    path.write_text(line + "\n")
    errors = []
    for reader in (can.CanutilsLogReader, CandumpReader):
        with reader(path) as frames, pytest.raises(Exception) as info:
            list(frames)
        errors.append((type(info.value), str(info.value)))
    assert errors[0] == errors[1]


def test_fields_are_the_frames_without_their_messages(tmp_path: Path) -> None:
    """A classic data frame comes as its fields, whose message is python-can's frame; every
    other line as python-can's own message (what record --from-log feeds the recorder)."""
    path = tmp_path / "cap.log"
    path.write_text("\n".join(ODD_LINES) + "\n")
    with CandumpReader(path) as reader:
        fields = list(reader.fields())
    slow, _ = both(path)
    assert len(fields) == len(slow)
    for frame, want in zip(fields, slow, strict=True):
        if isinstance(frame, tuple):
            assert not (want.is_remote_frame or want.is_error_frame or want.is_fd)
        assert same(message_of(frame) if isinstance(frame, tuple) else frame, want)
    assert sum(isinstance(f, tuple) for f in fields) == 4  # the four plain data frames above
