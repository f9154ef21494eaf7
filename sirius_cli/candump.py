"""candump ``.log`` captures read at the speed ``record --from-log`` needs.

:class:`CandumpReader` is python-can's :class:`can.CanutilsLogReader` with a fast path for
the line nearly every capture is made of — a classic data frame,
``(1760000000.000000) can0 181#F0D8FFFFF0D8FFFF R`` — which it parses with one split and
``bytearray.fromhex`` instead of python-can's byte-by-byte loop (a third of the CPU of
reading an hour's capture). Every other line (CAN FD ``##``, remote ``#R``, error frames,
odd-length or unusual payloads, lines python-can refuses) goes to python-can's own parser,
so the frames, and the errors, are python-can's exactly; the tests compare the two on every
kind of line.
"""

from __future__ import annotations

import io
from collections.abc import Generator
from typing import Final

import can
from can.io.canutils import CAN_ERR_FLAG

_RX_TX: Final = (" r", " t", " R", " T")


Fields = tuple[float, int, bool, int | str, bytearray, bool]
"""A classic data frame as :meth:`CandumpReader.fields` gives it: timestamp (s), arbitration
id, extended id, channel, payload, received (the arguments of its ``can.Message``)."""


class CandumpReader(can.CanutilsLogReader):
    """The frames of a candump ``.log`` file, as :class:`can.CanutilsLogReader` gives them."""

    def __iter__(self) -> Generator[can.Message, None, None]:
        for frame in self.fields():
            yield message_of(frame) if isinstance(frame, tuple) else frame

    def fields(self) -> Generator[Fields | can.Message, None, None]:
        """Each frame of the file: a classic data frame as its :data:`Fields` (a consumer
        that needs only those skips building the ``can.Message``: a third of the time of
        ``record --from-log``), any other line as python-can's own ``can.Message``."""
        for line in self.file:
            temp = line.strip()
            if not temp:
                continue
            parts = temp.split()
            if temp[-2:] in _RX_TX:
                if len(parts) != 4:
                    yield _python_can(line)
                    continue
                is_rx = parts[3].lower() == "r"
            elif len(parts) == 3:
                is_rx = True
            else:
                yield _python_can(line)
                continue
            stamp, channel, frame = parts[0], parts[1], parts[2]
            can_id, sep, data = frame.partition("#")
            if not sep or len(data) % 2 or data[:1] in ("#", "r", "R"):
                yield _python_can(line)
                continue
            try:
                ident = int(can_id, 16)
                payload = bytearray.fromhex(data)
                timestamp = float(stamp[1:-1])
            except ValueError:
                yield _python_can(line)
                continue
            if ident & CAN_ERR_FLAG:
                yield _python_can(line)
                continue
            yield (timestamp, ident & 0x1FFFFFFF, len(can_id) > 3,
                   int(channel) if channel.isdigit() else channel, payload, is_rx)


def message_of(frame: Fields) -> can.Message:
    """The ``can.Message`` of a frame's :data:`Fields` (what iterating the reader gives)."""
    stamp, ident, extended, channel, payload, is_rx = frame
    # Positional, in can.Message's parameter order (keywords cost twice the time): timestamp,
    # arbitration_id, is_extended_id, is_remote_frame, is_error_frame, channel, dlc, data,
    # is_fd, is_rx, bitrate_switch, error_state_indicator.
    return can.Message(stamp, ident, extended, False, False, channel, len(payload), payload,
                       False, is_rx, False, False)


def _python_can(line: str) -> can.Message:
    """The frame python-can's reader makes of one line (or the error it raises)."""
    return next(iter(can.CanutilsLogReader(io.StringIO(line))))
