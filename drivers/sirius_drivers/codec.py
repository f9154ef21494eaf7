"""Encode and decode the chair's frames by the message and signal names of a DBC file.

The names come from :class:`sirius_cli.config.CanLayout`, so a chair with its own DBC works
unchanged; the built-in layout (docs/design.md §4) is ``sirius_chair.dbc`` beside this module:

========================  =======  ======================================================
message                   id       signals
========================  =======  ======================================================
``EncoderCounts``         0x181    ``CountsRight``, ``CountsLeft``: int32, free-running
``WheelSpeedCmd``         0x201    ``SpeedRight``, ``SpeedLeft``: rad/s, int32 × 1e-4
``ChairStatus``           0x281    ``State`` (0 idle, 1 driving, 2 watchdog, 3 e-stop),
                                   ``EStop`` (bit), ``Counter`` (uint8, rolling)
========================  =======  ======================================================
"""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping
from dataclasses import dataclass
from enum import IntEnum
from importlib.resources import files
from pathlib import Path
from typing import Any

import can
import cantools
import cantools.database
import numpy as np
from numpy.typing import NDArray

from sirius_cli.config import CanLayout
from sirius_cli.errors import ConfigError, FrameError

INT32_SPAN = 2**32
INT32_MAX = 2**31 - 1


def default_dbc_path() -> Path:
    """The built-in DBC file, installed as package data."""
    return Path(str(files("sirius_drivers") / "sirius_chair.dbc"))


def wrap_int32(count: int) -> int:
    """Wrap an unbounded count into int32, as a free-running encoder register does."""
    return (count + 2**31) % INT32_SPAN - 2**31


def signal_range(signal: Any) -> tuple[int, int]:
    """The raw integers a DBC signal can carry: its bit width and signedness, narrowed by
    the signal's [minimum|maximum] where the DBC gives them (in scaled units)."""
    low = -(2 ** (signal.length - 1)) if signal.is_signed else 0
    high = low + 2**signal.length - 1
    scale, offset = signal.scale, signal.offset
    bounds = [(signal.minimum - offset) / scale if signal.minimum is not None else None,
              (signal.maximum - offset) / scale if signal.maximum is not None else None]
    if scale < 0:
        bounds.reverse()
    if bounds[0] is not None:
        low = max(low, math.ceil(bounds[0] - 1e-9))
    if bounds[1] is not None:
        high = min(high, math.floor(bounds[1] + 1e-9))
    return low, high


def wrap_to_signal(signal: Any, value: int) -> float:
    """A free-running integer (counts, a rolling counter) as the signal carries it.

    The raw value ``(value − offset) / scale`` wraps into :func:`signal_range` as a
    register of that width does (``k mod span`` above the low end), then is scaled back:
    an int32, an unsigned 32-bit register, a 4-bit alive counter or a counter the DBC
    stops at 6 all wrap where the chair's own would.
    """
    low, high = signal_range(signal)
    raw = round((value - signal.offset) / signal.scale)
    wrapped = low + (raw - low) % (high - low + 1)
    scaled = wrapped * signal.scale + signal.offset
    return int(scaled) if float(scaled).is_integer() else float(scaled)


class ChairState(IntEnum):
    """The ``State`` signal of ``ChairStatus``."""

    IDLE = 0
    DRIVING = 1
    WATCHDOG = 2
    ESTOP = 3


@dataclass(frozen=True)
class ChairStatus:
    """A decoded ``ChairStatus`` frame."""

    state: int
    estop: bool
    counter: int


class ChairCodec:
    """The chair's three messages, resolved once from a DBC file and a :class:`CanLayout`.

    Parameters
    ----------
    layout
        Which DBC file and which message and signal names to use; the default is the
        built-in layout.

    Raises
    ------
    ConfigError
        The DBC file cannot be read, or lacks a message or signal the layout names.
    """

    def __init__(self, layout: CanLayout | None = None) -> None:
        self.layout = layout or CanLayout()
        self.dbc_path = Path(self.layout.dbc) if self.layout.dbc else default_dbc_path()
        db = _load_dbc(self.dbc_path)
        lay = self.layout
        self._enc = self._message(db, lay.encoder_message, lay.counts_right, lay.counts_left)
        self._cmd = self._message(db, lay.command_message, lay.speed_right, lay.speed_left)
        self._sta = self._message(
            db, lay.status_message, lay.status_state, lay.status_estop, lay.status_counter
        )
        self._count_signals = (self._enc.get_signal_by_name(lay.counts_right),
                               self._enc.get_signal_by_name(lay.counts_left))
        self._counter_signal = self._sta.get_signal_by_name(lay.status_counter)

    def _message(self, db: Any, name: str, *signals: str) -> Any:
        try:
            message = db.get_message_by_name(name)
        except KeyError:
            raise ConfigError(f"{self.dbc_path}: no message named {name!r}") from None
        known = {s.name for s in message.signals}
        for signal in signals:
            if signal not in known:
                raise ConfigError(f"{self.dbc_path}: message {name} has no signal {signal!r}")
        return message

    @property
    def encoder_id(self) -> int:
        """Arbitration id of the encoder-counts message."""
        return int(self._enc.frame_id)

    @property
    def command_id(self) -> int:
        """Arbitration id of the wheel-speed command message."""
        return int(self._cmd.frame_id)

    def is_command(self, msg: can.Message) -> bool:
        """Whether a frame has the command message's id, 11- or 29-bit as the DBC says."""
        return (msg.arbitration_id == self._cmd.frame_id
                and bool(msg.is_extended_id) == bool(self._cmd.is_extended_frame))

    @property
    def status_id(self) -> int:
        """Arbitration id of the chair-status message."""
        return int(self._sta.frame_id)

    def chair_filters(self) -> list[dict[str, Any]]:
        """python-can filters that pass only what the chair sends (counts and status)."""
        return [_exact(self._enc), _exact(self._sta)]

    def encode_counts(self, n_right: int, n_left: int, timestamp: float = 0.0) -> can.Message:
        """An encoder-counts frame; counts wrap as the DBC's registers do (int32 built in)."""
        lay = self.layout
        data = {lay.counts_right: wrap_to_signal(self._count_signals[0], n_right),
                lay.counts_left: wrap_to_signal(self._count_signals[1], n_left)}
        return self._frame(self._enc, data, timestamp)

    def decode_counts(self, msg: can.Message) -> tuple[int, int]:
        """(N_R, N_L) of an encoder-counts frame, as the int32 values on the bus."""
        values = self._decode(self._enc, msg)
        return int(values[self.layout.counts_right]), int(values[self.layout.counts_left])

    @property
    def encoder_length(self) -> int:
        """Payload bytes of the encoder-counts message (shorter frames are malformed)."""
        return int(self._enc.length)

    def counts_struct(self) -> struct.Struct | None:
        """A :class:`struct.Struct` whose ``unpack_from(data)`` gives (N_R, N_L), or None.

        The recorder's fast path (about 15× faster than :meth:`decode_counts`): available
        when both count signals are byte-aligned little-endian signed 32-bit integers with
        scale 1 and offset 0, right before left, in a non-multiplexed message (the built-in
        layout). Otherwise None: decode with :meth:`decode_counts`.
        """
        lay = self.layout
        right = self._enc.get_signal_by_name(lay.counts_right)
        left = self._enc.get_signal_by_name(lay.counts_left)
        plain = all(
            s.length == 32 and s.byte_order == "little_endian" and s.is_signed
            and not s.is_float and s.scale == 1 and s.offset == 0 and s.start % 8 == 0
            for s in (right, left)
        )
        if not plain or self._enc.is_multiplexed() or left.start < right.start + 32:
            return None
        gap = left.start // 8 - right.start // 8 - 4
        return struct.Struct(f"<{right.start // 8}xi{gap}xi")

    def encode_command(self, right: float, left: float, timestamp: float = 0.0) -> can.Message:
        """A wheel-speed command frame; speeds in rad/s of wheel rotation."""
        lay = self.layout
        return self._frame(self._cmd, {lay.speed_right: right, lay.speed_left: left}, timestamp)

    def decode_command(self, msg: can.Message) -> tuple[float, float]:
        """(θ̇_R, θ̇_L) in rad/s of a wheel-speed command frame."""
        values = self._decode(self._cmd, msg)
        return float(values[self.layout.speed_right]), float(values[self.layout.speed_left])

    def quantise_command(self, right: float, left: float) -> tuple[float, float]:
        """What :meth:`decode_command` gives for :meth:`encode_command` ``(right, left)``.

        The signals' own cantools conversions (scaled → raw → scaled), without packing a
        frame: about 20× faster, for the batch engine's bus-free chair. Values outside a
        signal's range take the frame round trip (which raises :class:`FrameError`).
        """
        lay = self.layout
        out: list[float] = []
        for name, value in ((lay.speed_right, right), (lay.speed_left, left)):
            signal = self._cmd.get_signal_by_name(name)
            low = signal.minimum if signal.minimum is not None else -math.inf
            high = signal.maximum if signal.maximum is not None else math.inf
            if not low <= value <= high:
                return self.decode_command(self.encode_command(right, left))
            conversion = signal.conversion
            raw = conversion.numeric_scaled_to_raw(value)
            out.append(float(conversion.raw_to_scaled(raw, decode_choices=False)))
        return out[0], out[1]

    def quantise_commands(
        self, right: NDArray[np.float64], left: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
        """:meth:`quantise_command` for arrays of commands (one per chair of a batch).

        cantools' linear conversions (identity, integer and float scales) applied to arrays:
        scaled → raw (rounded half to even, as Python's ``round``) → scaled. Returns the
        quantised speeds and whether each pair is inside the signals' ranges (outside,
        :meth:`encode_command` raises; the caller decides). A speed signal with another
        conversion raises :class:`ValueError`: use :meth:`quantise_command`.
        """
        lay = self.layout
        out: list[NDArray[np.float64]] = []
        ok = np.ones(np.shape(right), dtype=bool)
        for name, value in ((lay.speed_right, right), (lay.speed_left, left)):
            signal = self._cmd.get_signal_by_name(name)
            low = signal.minimum if signal.minimum is not None else -math.inf
            high = signal.maximum if signal.maximum is not None else math.inf
            ok &= (value >= low) & (value <= high)
            out.append(_linear_round_trip(signal.conversion, name, value))
        return out[0], out[1], ok

    def encode_status(self, status: ChairStatus, timestamp: float = 0.0) -> can.Message:
        """A chair-status frame."""
        lay = self.layout
        data = {
            lay.status_state: status.state,
            lay.status_estop: int(status.estop),
            lay.status_counter: wrap_to_signal(self._counter_signal, status.counter),
        }
        return self._frame(self._sta, data, timestamp)

    def decode_status(self, msg: can.Message) -> ChairStatus:
        """The :class:`ChairStatus` of a chair-status frame."""
        values = self._decode(self._sta, msg)
        lay = self.layout
        return ChairStatus(
            state=int(values[lay.status_state]),
            estop=bool(values[lay.status_estop]),
            counter=int(values[lay.status_counter]),
        )

    @staticmethod
    def _frame(message: Any, data: Mapping[str, float], timestamp: float) -> can.Message:
        try:
            payload = message.encode(data)
        except (cantools.database.EncodeError, ValueError, KeyError) as exc:
            raise FrameError(f"cannot encode {message.name}: {exc}") from exc
        return can.Message(
            timestamp=timestamp,
            arbitration_id=message.frame_id,
            is_extended_id=message.is_extended_frame,
            data=payload,
        )

    @staticmethod
    def _decode(message: Any, msg: can.Message) -> dict[str, Any]:
        if msg.arbitration_id != message.frame_id:
            raise FrameError(
                f"frame 0x{msg.arbitration_id:X} is not {message.name} (0x{message.frame_id:X})"
            )
        if msg.dlc < message.length or len(msg.data) < message.length:
            raise FrameError(f"{message.name} frame has {msg.dlc} bytes, expected {message.length}")
        try:
            values: dict[str, Any] = message.decode(
                bytes(msg.data[: message.length]), decode_choices=False, scaling=True
            )
        except (cantools.database.DecodeError, ValueError) as exc:
            raise FrameError(f"cannot decode {message.name}: {exc}") from exc
        return values


def _exact(message: Any) -> dict[str, Any]:
    mask = 0x1FFFFFFF if message.is_extended_frame else 0x7FF
    return {"can_id": message.frame_id, "can_mask": mask, "extended": message.is_extended_frame}


def _load_dbc(path: Path) -> Any:
    try:
        return cantools.database.load_file(str(path), database_format="dbc")
    except FileNotFoundError:
        raise ConfigError(f"{path}: DBC file not found") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read DBC file: {exc.strerror or exc}") from exc
    except Exception as exc:  # cantools raises parser-specific errors
        raise ConfigError(f"{path}: not a valid DBC file: {exc}") from exc


def _linear_round_trip(conversion: Any, name: str, value: NDArray[np.float64],
                       ) -> NDArray[np.float64]:
    """``raw_to_scaled(numeric_scaled_to_raw(v))`` of a cantools linear conversion, on
    arrays, step for step as cantools computes it for one value."""
    kind = type(conversion).__name__
    if kind not in ("IdentityConversion", "LinearConversion", "LinearIntegerConversion"):
        raise ValueError(f"signal {name} has a {kind}, not a linear conversion")
    scale, offset = conversion.scale, conversion.offset
    raw = value - offset
    if kind == "LinearIntegerConversion":  # cantools keeps an exact quotient exact
        quotient, remainder = np.divmod(raw, scale)
        raw = np.where(remainder == 0, quotient, raw / scale)
    elif kind == "LinearConversion":
        raw = raw / scale
    if not conversion.is_float:
        raw = np.round(raw)
    result: NDArray[np.float64] = raw * scale + offset
    return result
