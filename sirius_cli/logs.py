"""MCAP recordings, run logs and simulated-truth files (docs/design.md §10).

The file format is a contract users script against; this docstring states the choices the
design leaves open.

Layout
    MCAP profile ``sirius``. Every channel has message encoding ``json`` and a JSON Schema
    (schema encoding ``jsonschema``) named ``sirius.<Record>``; the schema documents each
    field's type and unit. Unknown extra fields in a message are ignored on read.

    - ``/sirius/encoders``, ``sirius.EncoderSample``: recording
    - ``/can/raw``, ``sirius.CanFrame``: recording, optional (every frame seen)
    - ``/sirius/replay/state``, ``sirius.ReplayState``: run log
    - ``/sirius/replay/events``, ``sirius.Event``: run log
    - ``/sim/truth``, ``sirius.TruthPose``: run log (simulated chair) and truth file

``/can/raw`` frames
    ``{"timestamp": s, "arbitration_id": int, "is_extended_id": bool, "is_remote_frame": bool,
    "is_error_frame": bool, "is_fd": bool, "bitrate_switch": bool, "error_state_indicator":
    bool, "dlc": int, "data": lowercase hex string, "channel": string | int | null, "is_rx":
    bool}`` — every attribute of a python-can :class:`can.Message`, so a frame round-trips
    exactly (:func:`frame_to_json`, :func:`frame_from_json`). Hex, not base64: it reads in
    Foxglove and ``bytes.fromhex`` decodes it.

Metadata
    Each file has a record named ``sirius.recording``, ``sirius.replay`` or ``sirius.sim``. MCAP
    metadata values are strings; here *every* value is a JSON text (a string setting is stored
    with its quotes, a nested setting as a JSON object), so ``json.loads`` of each value gives
    back exactly what the writer was given. Writers add ``sirius_version``, ``start_time_ns``
    (int, ns since the Unix epoch) and ``start_time`` (ISO 8601, UTC). A writer whose metadata
    changes after it opened the file (a run log's ``outcome`` and ``reason``) writes the
    record again, complete, when it closes; readers merge records of one name in file order,
    so the last one wins. A run log that was never closed reads with outcome ``"unknown"``.

Times
    ``log_time = publish_time = start_time_ns + round(t · 1e9)`` ns, ``t`` the record's time
    since the start (s). ``/can/raw`` frames are logged at ``start_time_ns`` + their time since
    the recorder's first frame, so every channel of a file shares one time base (a simulated
    chair's frames are stamped from 0); the message keeps the frame's own timestamp. Each
    channel's log times are clamped to be non-decreasing and within uint64, so any reader's
    log-time order is the file order. The recorder passes ``start_time_ns`` = its first
    frame's timestamp when that is an epoch time (a live bus, a dated capture).

Durability
    zstd-compressed chunks. ``Writer.flush()`` (mcap ≥ 1.6) ends the open chunk, writes it and
    flushes the stream (no fsync); writers call it when a second has passed, checked on each
    add, so a SIGKILLed writer loses about the last second. A caller whose stream can go
    quiet calls :meth:`flush` itself.

Reading
    Readers read linearly and in file order (the non-seeking, non-sorting read measured in
    docs/design.md §10) with :mod:`sirius_cli.mcapfile`, which decompresses every chunk and
    checks its CRC. A file cut at its end — no footer, or cut inside a record — is read up to
    the cut and says so (``recovered``, ``recovery_note``); a damaged chunk or record
    anywhere (a CRC or decompression failure, a record overrunning its chunk or an intact
    file) is a :class:`FileFormatError` naming its byte offset.

The samples block
    :class:`RecordingWriter` also stores the kept samples once, when it is closed, as the
    attachment ``sirius.samples`` (layout in :mod:`sirius_cli.samples`);
    :func:`read_recording` returns columns from it when its checksums agree, else from the
    per-sample messages (all of them decoded by one msgspec call).
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import functools
import json
import math
import mmap
import operator
import os
import stat
import struct
import time
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, Final, Self

import numpy as np
import zstandard
from mcap.exceptions import McapError
from numpy.typing import NDArray

import sirius_cli
from sirius_cli import mcapfile
from sirius_cli.config import RobotGeometry
from sirius_cli.errors import BadInputError, ConfigError, FileFormatError
from sirius_cli.outputs import Output, write_error
from sirius_cli.records import EVENT_KINDS, EncoderSample, Event, ReplayState, TruthPose
from sirius_cli.samples import (
    BLOCK_MEDIA_TYPE,
    BLOCK_NAME,
    SampleColumns,
    decode_block,
    encode_block,
)

if TYPE_CHECKING:
    import can

Pose = tuple[float, float, float]

PROFILE: Final = "sirius"
SCHEMA_ENCODING: Final = "jsonschema"
MESSAGE_ENCODING: Final = "json"
RECORDING_METADATA: Final = "sirius.recording"
REPLAY_METADATA: Final = "sirius.replay"
SIM_METADATA: Final = "sirius.sim"
FLUSH_INTERVAL_S: Final = 1.0
"""Seconds between time-based flushes: what a SIGKILLed writer can lose."""
CHUNK_SIZE: Final = 4 * 1024 * 1024
"""Uncompressed bytes at which a chunk ends early; the time-based flush normally comes first."""
UNKNOWN_OUTCOME: Final = "unknown"
WRITER_KEYS: Final = frozenset({"sirius_version", "start_time_ns", "start_time"})
"""Metadata keys the writers set themselves; callers may not pass them."""

_MAGIC: Final = mcapfile.MAGIC
_NS_MAX: Final = 2**64 - 1
_INT64_MIN: Final = -(2**63)
_INT64_MAX: Final = 2**63 - 1
_NOT_CLOSED: Final = "the run log was not closed (its writer stopped before the end)"
_DECODER: Final = json.JSONDecoder()  # decode(str): no per-message encoding detection


# --------------------------------------------------------------------------- fields, schemas


def _read_number(value: object) -> object:
    if type(value) is float:
        if math.isfinite(value):
            return value
        raise ValueError("is not finite")
    if type(value) is int:
        return float(value)
    raise ValueError(f"is {_json_type(value)}, expected a number")


def _read_integer(value: object) -> object:
    if type(value) is int:
        return value
    raise ValueError(f"is {_json_type(value)}, expected an integer")


def _read_boolean(value: object) -> object:
    if type(value) is bool:
        return value
    raise ValueError(f"is {_json_type(value)}, expected a boolean")


def _read_string(value: object) -> object:
    if type(value) is str:
        return value
    raise ValueError(f"is {_json_type(value)}, expected a string")


def _read_can_channel(value: object) -> object:
    if value is None or type(value) in (str, int):
        return value
    raise ValueError(f"is {_json_type(value)}, expected a string, an integer or null")


def _read_hex(value: object) -> object:
    if type(value) is not str:
        raise ValueError(f"is {_json_type(value)}, expected a hex string")
    try:
        return bytes.fromhex(value)
    except ValueError:
        raise ValueError("is not a hex string") from None


def _write_number(value: Any) -> float:
    number = float(value)
    if math.isfinite(number):
        return number
    raise ValueError(f"is {number}, not finite")


def _write_integer(value: Any) -> int:
    try:
        return operator.index(value)
    except TypeError:
        raise TypeError(f"is {value!r}, expected an integer") from None


def _write_boolean(value: Any) -> bool:
    if value is True or value is False or value in (0, 1):
        return bool(value)
    raise TypeError(f"is {value!r}, expected a boolean")


def _write_string(value: Any) -> str:
    if isinstance(value, str):
        return value
    raise TypeError(f"is {type(value).__name__}, expected a string")


def _json_type(value: object) -> str:
    """The JSON type name of a decoded JSON value, for error messages."""
    names = {bool: "a boolean", int: "an integer", float: "a number", str: "a string"}
    if value is None:
        return "null"
    return names.get(type(value), "an array" if isinstance(value, list) else "an object")


@dataclass(frozen=True)
class _Field:
    """One message field: its JSON Schema type, how it is checked on read and coerced on write."""

    name: str
    json_type: str | list[str]
    doc: str
    read: Callable[[object], object]
    write: Callable[[Any], Any]
    enum: tuple[str, ...] = ()
    pattern: str = ""
    optional: bool = False
    """Absent from files written before it existed; only the channel's last fields may be."""

    def schema(self) -> dict[str, Any]:
        """This field's JSON Schema property."""
        prop: dict[str, Any] = {"type": self.json_type, "description": self.doc}
        if self.enum:
            prop["enum"] = list(self.enum)
        if self.pattern:
            prop["pattern"] = self.pattern
        return prop


def _number(name: str, doc: str) -> _Field:
    return _Field(name, "number", doc, _read_number, _write_number)


def _optional_number(name: str, doc: str) -> _Field:
    return _Field(name, "number", doc, _read_number, _write_number, optional=True)


def _integer(name: str, doc: str) -> _Field:
    return _Field(name, "integer", doc, _read_integer, _write_integer)


def _boolean(name: str, doc: str) -> _Field:
    return _Field(name, "boolean", doc, _read_boolean, _write_boolean)


def _string(name: str, doc: str, enum: tuple[str, ...] = ()) -> _Field:
    return _Field(name, "string", doc, _read_string, _write_string, enum=enum)


@dataclass(frozen=True)
class _Channel:
    """A channel of the format: topic, schema name and document, fields, record type.

    ``make`` builds the record from the checked field values in field order; ``absolute``
    channels carry epoch timestamps (s) rather than times since the start.
    """

    topic: str
    schema_name: str
    doc: str
    fields: tuple[_Field, ...]
    make: Callable[..., Any]
    absolute: bool = False
    names: tuple[str, ...] = field(init=False)
    schema_data: bytes = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "names", tuple(f.name for f in self.fields))
        object.__setattr__(self, "schema_data", json.dumps(self.schema(), indent=1).encode())

    def schema(self) -> dict[str, Any]:
        """The JSON Schema document registered for this channel."""
        return {
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": self.schema_name,
            "description": self.doc,
            "type": "object",
            "properties": {f.name: f.schema() for f in self.fields},
            "required": [f.name for f in self.fields if not f.optional],
        }


_T_DOC = "time since the start, s (log_time = start_time_ns + t·1e9 ns)"


def _pose_fields(suffix: str, what: str) -> tuple[_Field, ...]:
    return (
        _number(f"x{suffix}", f"{what} x, m (world frame)"),
        _number(f"y{suffix}", f"{what} y, m (world frame)"),
        _number(f"phi{suffix}", f"{what} heading φ, rad"),
    )


ENCODERS: Final = _Channel(
    "/sirius/encoders",
    "sirius.EncoderSample",
    "A kept encoder pair: unwrapped counts, the first and last sample always, stops labelled.",
    (
        _number("t", _T_DOC),
        _integer("n_right", "unwrapped right-wheel encoder count, counts (signed 64-bit)"),
        _integer("n_left", "unwrapped left-wheel encoder count, counts (signed 64-bit)"),
        _boolean("stop", "true on the one sample that labels a stop"),
    ),
    EncoderSample,
)


def _frame_from_values(
    timestamp: float,
    arbitration_id: int,
    is_extended_id: bool,
    is_remote_frame: bool,
    is_error_frame: bool,
    is_fd: bool,
    bitrate_switch: bool,
    error_state_indicator: bool,
    dlc: int,
    data: bytes,
    channel: str | int | None,
    is_rx: bool,
) -> can.Message:
    import can  # noqa: PLC0415  (python-can only for /can/raw)

    return can.Message(
        timestamp=timestamp,
        arbitration_id=arbitration_id,
        is_extended_id=is_extended_id,
        is_remote_frame=is_remote_frame,
        is_error_frame=is_error_frame,
        channel=channel,
        dlc=dlc,
        data=data,
        is_fd=is_fd,
        is_rx=is_rx,
        bitrate_switch=bitrate_switch,
        error_state_indicator=error_state_indicator,
        check=False,
    )


CAN_RAW: Final = _Channel(
    "/can/raw",
    "sirius.CanFrame",
    "A CAN frame as python-can saw it (every attribute of can.Message).",
    (
        _number("timestamp", "frame timestamp, s (python-can's clock, usually the Unix epoch)"),
        _integer("arbitration_id", "CAN identifier"),
        _boolean("is_extended_id", "29-bit identifier"),
        _boolean("is_remote_frame", "remote transmission request"),
        _boolean("is_error_frame", "error frame"),
        _boolean("is_fd", "CAN FD frame"),
        _boolean("bitrate_switch", "CAN FD bit-rate switch"),
        _boolean("error_state_indicator", "CAN FD error state indicator"),
        _integer("dlc", "data length, bytes"),
        _Field(
            "data",
            "string",
            "payload, lowercase hex, two digits per byte",
            _read_hex,
            bytes.hex,
            pattern="^([0-9a-f]{2})*$",
        ),
        _Field(
            "channel",
            ["string", "integer", "null"],
            "python-can channel the frame came from",
            _read_can_channel,
            _read_can_channel,
        ),
        _boolean("is_rx", "received (true) or sent (false)"),
    ),
    _frame_from_values,
    absolute=True,
)

STATES: Final = _Channel(
    "/sirius/replay/state",
    "sirius.ReplayState",
    "One control step of a replay; errors in the path frame (paper eq. 2).",
    (
        _number("t", _T_DOC),
        _integer("piece", "index of the piece being followed (recording order)"),
        _number("r", "path parameter: sample index within the piece"),
        _number("e_x", "along-path error, m (paper eq. 2)"),
        _number("e_y", "cross-path error, m (paper eq. 2)"),
        _number("e_phi", "heading error, rad (paper eq. 2)"),
        _number("d_q", "distance to the path in (x, y, K_φ·φ), m (paper eq. 6)"),
        _number("nu", "the control law's linear speed ν (eq. 14 on the ellipse 5), m/s"),
        _number("omega", "the control law's angular speed ω, rad/s"),
        _number("k_mov", "motion exigency K_mov, m/s"),
        *_pose_fields("", "odometry pose"),
        *_pose_fields("_des", "projected path pose"),
        _number("wheel_right", "right wheel speed the law asks for, (ν + d ω)/R, rad/s"),
        _number("wheel_left", "left wheel speed the law asks for, (ν − d ω)/R, rad/s"),
        _optional_number("command_right", "right wheel-speed command sent (the law's speed"
                         " led by the inner loop for the chair's lag and delay), rad/s"),
        _optional_number("command_left", "left wheel-speed command sent, rad/s"),
    ),
    ReplayState,
)

EVENTS: Final = _Channel(
    "/sirius/replay/events",
    "sirius.Event",
    "A replay event.",
    (
        _number("t", _T_DOC),
        _string("kind", "what happened", enum=EVENT_KINDS),
        _string("detail", "human-readable detail"),
    ),
    Event,
)

TRUTH: Final = _Channel(
    "/sim/truth",
    "sirius.TruthPose",
    "The simulated chair's true pose (differs from odometry by slippage).",
    (_number("t", _T_DOC), *_pose_fields("", "true pose")),
    TruthPose,
)


# --------------------------------------------------------------------------- CAN frames


def frame_to_json(msg: can.Message) -> dict[str, Any]:
    """The ``/can/raw`` JSON object of a python-can frame (see the module docstring).

    Parameters
    ----------
    msg
        Any :class:`can.Message`; a channel that is not a string, an integer or None is
        stored as its ``str``.
    """
    channel = msg.channel
    if channel is not None and type(channel) not in (str, int):
        channel = str(channel)
    return {
        "timestamp": float(msg.timestamp),
        "arbitration_id": int(msg.arbitration_id),
        "is_extended_id": bool(msg.is_extended_id),
        "is_remote_frame": bool(msg.is_remote_frame),
        "is_error_frame": bool(msg.is_error_frame),
        "is_fd": bool(msg.is_fd),
        "bitrate_switch": bool(msg.bitrate_switch),
        "error_state_indicator": bool(msg.error_state_indicator),
        "dlc": int(msg.dlc),
        "data": bytes(msg.data).hex(),
        "channel": channel,
        "is_rx": bool(msg.is_rx),
    }


def frame_from_json(obj: Mapping[str, object]) -> can.Message:
    """The python-can frame of a ``/can/raw`` JSON object; inverse of :func:`frame_to_json`.

    Raises
    ------
    ValueError
        A field is missing or has the wrong type; the message names it.
    """
    frame: can.Message = CAN_RAW.make(*_checked_values(CAN_RAW, obj))
    return frame


def _checked_values(channel: _Channel, obj: Mapping[str, object]) -> list[object]:
    """The channel's field values of a decoded message, checked, in field order."""
    values = []
    for f in channel.fields:
        try:
            value = obj[f.name]
        except KeyError:
            if f.optional:  # a file from before the field: the record's default stands
                break
            raise ValueError(f"field {f.name!r} is missing") from None
        try:
            values.append(f.read(value))
        except ValueError as exc:
            raise ValueError(f"field {f.name!r} {exc}") from None
        if f.enum and value not in f.enum:
            raise ValueError(f"field {f.name!r} is {value!r}, not one of {', '.join(f.enum)}")
    return values


# --------------------------------------------------------------------------- metadata


def _jsonable(value: object) -> object:
    """JSON form of the metadata values json cannot take as they are."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return dataclasses.asdict(value)
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    item = getattr(value, "item", None)  # numpy scalars
    if callable(item):
        return item()
    raise TypeError(f"{type(value).__name__} is not JSON-serialisable")


def _encode_meta(path: Path, meta: Mapping[str, Any]) -> dict[str, str]:
    """MCAP metadata strings of a settings mapping: every value as a JSON text."""
    out = {}
    for key, value in meta.items():
        if not isinstance(key, str):
            raise BadInputError(f"{path}: metadata key {key!r} is not a string")
        try:
            out[key] = json.dumps(value, allow_nan=False, default=_jsonable, sort_keys=True)
        except (TypeError, ValueError) as exc:
            raise BadInputError(f"{path}: metadata {key!r} cannot be stored: {exc}") from None
    return out


def _decode_meta(path: Path, name: str, strings: Mapping[str, str]) -> dict[str, Any]:
    """The settings of merged MCAP metadata strings; inverse of :func:`_encode_meta`."""
    meta = {}
    for key, text in strings.items():
        try:
            meta[key] = json.loads(text)
        except ValueError:
            raise FileFormatError(
                path, f"metadata {name!r} key {key!r} is not a JSON value: {text[:40]!r}"
            ) from None
    if "sirius_version" not in meta:
        raise FileFormatError(path, f"metadata {name!r} lacks 'sirius_version'")
    return meta


# --------------------------------------------------------------------------- writing


class _LogWriter:
    """The one MCAP writer behind :class:`RecordingWriter`, :class:`RunLogWriter` and
    :class:`TruthWriter`: header, metadata, lazily registered channels, timed flushes.

    Parameters
    ----------
    path
        The file to create (an existing file is replaced, only when this one is complete).
    meta
        Settings stored in the metadata record (see the module docstring); may not use
        :data:`WRITER_KEYS`.
    start_time_ns
        Start of the file's clock, ns since the Unix epoch; the time of opening if None.
    flush_interval
        Seconds between time-based flushes (what a killed writer may lose).
    live
        Write the file in place (a live recording, readable up to its last flush after a
        SIGKILL) instead of atomically (:class:`sirius_cli.outputs.Output`).
    overwrite
        For a live file: replace an existing one (False refuses it).
    """

    _metadata_name: str = ""

    def __init__(
        self,
        path: str | os.PathLike[str],
        meta: Mapping[str, Any],
        *,
        start_time_ns: int | None = None,
        flush_interval: float = FLUSH_INTERVAL_S,
        live: bool = False,
        overwrite: bool = True,
    ) -> None:
        self.path = Path(path)
        if WRITER_KEYS & set(meta):
            raise ValueError(f"metadata keys {sorted(WRITER_KEYS & set(meta))} are the writer's")
        if not flush_interval > 0:
            raise ValueError(f"flush_interval must be > 0 s, not {flush_interval}")
        start = time.time_ns() if start_time_ns is None else operator.index(start_time_ns)
        self._start_ns = start
        self._meta = _encode_meta(self.path, {**meta, **_clock_meta(start)})
        self._dirty = False
        self._interval = flush_interval
        self._ids: dict[str, int] = {}
        self._last_ns: dict[int, int] = {}
        self._closed = False
        self._due = 0.0
        from sirius_cli.messagejson import ENCODER  # noqa: PLC0415  (writers only)

        self._encode = ENCODER.encode
        from mcap.writer import (  # noqa: PLC0415  (the readers do not need it)
            LIBRARY_IDENTIFIER,
            CompressionType,
            Writer,
        )

        self._output = Output(self.path, atomic=not live, overwrite=overwrite)
        self._stream = self._output.stream
        self._mcap = Writer(self._stream, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD,
                            enable_data_crcs=True)
        try:
            library = f"sirius/{sirius_cli.__version__} {LIBRARY_IDENTIFIER}"
            self._mcap.start(profile=PROFILE, library=library)
            self._mcap.add_metadata(self._metadata_name, self._meta)
            self.flush()  # header and metadata on disk before the first sample
        except OSError as exc:
            self._output.discard()
            raise self._write_error(exc) from None

    def update_meta(self, meta: Mapping[str, Any]) -> None:
        """Add or change metadata; the complete record is written again at :meth:`close`."""
        if self._closed:
            raise ValueError(f"{self.path}: the writer is closed")
        if WRITER_KEYS & set(meta):
            raise ValueError(f"metadata keys {sorted(WRITER_KEYS & set(meta))} are the writer's")
        self._meta.update(_encode_meta(self.path, meta))
        self._dirty = True

    def flush(self) -> None:
        """Write the open chunk and flush the file now (the writer also does it every second)."""
        try:
            self._mcap.flush()  # type: ignore[no-untyped-call]
        except OSError as exc:
            raise self._write_error(exc) from None
        self._due = time.monotonic() + self._interval

    def close(self) -> None:
        """Finish the file (metadata if changed, summary, footer); idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            self._finish_data()
            if self._dirty:
                self._mcap.add_metadata(self._metadata_name, self._meta)
            self._mcap.finish()  # type: ignore[no-untyped-call]
        except OSError as exc:
            self._output.discard()
            raise self._write_error(exc) from None
        except BaseException:
            self._output.discard()
            raise
        self._output.commit()

    def discard(self) -> None:
        """Give the file up: an atomic file leaves nothing (the old file stays), a live one
        keeps what it flushed; idempotent."""
        self._closed = True
        self._output.discard()

    def _finish_data(self) -> None:
        """What a writer adds to the data section when it is finished (nothing here)."""

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc is not None and self._output.atomic:
            self.discard()
        else:
            self.close()

    def _add_record(self, channel: _Channel, record: Any) -> None:
        """Write a records.py dataclass: each field coerced to its JSON type, checked finite."""
        obj = self._coerced(channel, record)
        self._add(channel, obj, obj["t"])

    def _coerced(self, channel: _Channel, record: Any) -> dict[str, Any]:
        """A records.py dataclass's fields, each coerced to its JSON type and checked."""
        obj = {}
        for f, name in zip(channel.fields, channel.names, strict=True):
            value = getattr(record, name)
            if f.optional and math.isnan(value):  # not known: left out (read back as NaN)
                continue
            try:
                obj[name] = f.write(value)
            except (TypeError, ValueError) as exc:
                raise BadInputError(
                    f"{self.path}: cannot write a {channel.topic} message: field {name!r} {exc}"
                ) from None
        return obj

    def _add(self, channel: _Channel, obj: dict[str, Any], t: float,
             absolute: bool | None = None) -> None:
        """Write one message; ``t`` in s since the start (or epoch s for absolute channels,
        unless ``absolute`` says otherwise)."""
        if self._closed:
            raise ValueError(f"{self.path}: the writer is closed")
        try:
            if not math.isfinite(t):
                raise ValueError(f"time {t} is not finite")
            data = self._encode(obj)
        except (TypeError, ValueError, OverflowError) as exc:
            raise BadInputError(
                f"{self.path}: cannot write a {channel.topic} message: {exc}"
            ) from None
        cid = self._ids.get(channel.topic) or self._register(channel)
        self._write(cid, data, self._ns(t, channel.absolute if absolute is None else absolute))

    def _ns(self, t: float, absolute: bool = False) -> int:
        """Log time of ``t`` s since the start (or since the epoch, ``absolute``), ns."""
        base = 0 if absolute else self._start_ns
        return base + int(min(max(t * 1e9, -1e20), 1e20))

    def _write(self, cid: int, data: bytes, ns: int) -> None:
        ns = min(max(ns, self._last_ns[cid]), _NS_MAX)
        self._last_ns[cid] = ns
        try:
            self._mcap.add_message(cid, ns, data, ns)
            if time.monotonic() >= self._due:
                self.flush()
        except OSError as exc:
            raise self._write_error(exc) from None

    def _register(self, channel: _Channel) -> int:
        return self._register_topic(channel.topic, channel.schema_name, channel.schema_data)

    def _register_topic(self, topic: str, schema_name: str, schema_data: bytes) -> int:
        schema_id = self._mcap.register_schema(schema_name, SCHEMA_ENCODING, schema_data)
        cid: int = self._mcap.register_channel(topic, MESSAGE_ENCODING, schema_id)
        self._ids[topic] = cid
        self._last_ns[cid] = 0
        return cid

    def add_foxglove(self, topic: str, schema: str, message: Mapping[str, Any]) -> None:
        """Write one message in a Foxglove schema (:mod:`sirius_cli.foxglove`); log time is
        its own ``timestamp``."""
        if self._closed:
            raise ValueError(f"{self.path}: the writer is closed")
        cid = self._ids.get(topic) or self._register_foxglove(topic, schema)
        stamp = message["timestamp"]
        self._write(cid, self._encode(message),
                    stamp["sec"] * 1_000_000_000 + stamp["nsec"])

    def _register_foxglove(self, topic: str, schema: str) -> int:
        from sirius_cli import foxglove  # noqa: PLC0415  (writers only)

        return self._register_topic(topic, schema, foxglove.schema_data(schema))

    def add_path(self, poses: Iterable[Pose] | NDArray[np.float64],
                 stops: Iterable[Pose]) -> None:
        """The recorded path, for Foxglove: its poses and its stops (t = 0)."""
        from sirius_cli import foxglove  # noqa: PLC0415  (writers only)

        ns = self._ns(0.0)
        self.add_foxglove("/foxglove/path", foxglove.POSES_IN_FRAME,
                          foxglove.poses_in_frame(ns, poses))
        self.add_foxglove("/foxglove/path/stops", foxglove.POSES_IN_FRAME,
                          foxglove.poses_in_frame(ns, stops))

    def _write_error(self, exc: OSError) -> BadInputError:
        return write_error(self.path, exc)


def _clock_meta(start_ns: int) -> dict[str, Any]:
    stamp = datetime.datetime.fromtimestamp(start_ns / 1e9, tz=datetime.UTC)
    return {
        "sirius_version": sirius_cli.__version__,
        "start_time_ns": start_ns,
        "start_time": stamp.isoformat(),
    }


class RecordingWriter(_LogWriter):
    """Writes a recording: ``/sirius/encoders`` samples and optionally ``/can/raw`` frames.

    Metadata ``sirius.recording``; see :class:`_LogWriter` for the parameters. A context
    manager; :meth:`close` is idempotent.
    """

    _metadata_name = RECORDING_METADATA

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self._kept: tuple[list[float], list[int], list[int], list[bool]] = ([], [], [], [])
        self._columns: SampleColumns | None = None
        self._samples_written = 0  # of the samples kept, those written as messages
        super().__init__(*args, **kwargs)  # (flushes: the fields above must exist)

    def add(self, sample: EncoderSample) -> None:
        """Append one kept encoder sample (``t`` in s since the start)."""
        t, right, left, stop = sample.t, sample.n_right, sample.n_left, sample.stop
        if not (type(t) is float and type(right) is int and type(left) is int
                and type(stop) is bool and t - t == 0.0):  # not the decimator's: coerce, check
            obj = self._coerced(ENCODERS, sample)  # (or refuse, naming the field)
            t, right, left, stop = obj["t"], obj["n_right"], obj["n_left"], obj["stop"]
        if not (_INT64_MIN <= right <= _INT64_MAX and _INT64_MIN <= left <= _INT64_MAX):
            raise BadInputError(f"{self.path}: cannot write a {ENCODERS.topic} message: an "
                                f"encoder count ({right}, {left}) does not fit in 64 bits")
        if self._closed:
            raise ValueError(f"{self.path}: the writer is closed")
        kept = self._kept
        kept[0].append(t)
        kept[1].append(right)
        kept[2].append(left)
        kept[3].append(stop)
        if time.monotonic() >= self._due:  # the messages are written in batches, at least
            self.flush()  # once a second (a killed recorder loses at most that)

    def _write_samples(self) -> None:
        """The ``/sirius/encoders`` messages of the samples added since the last call: one
        JSON encoding each, appended to the chunk in one batch (:func:`mcapfile.add_messages`);
        the same bytes as one ``add_message`` a sample."""
        t, right, left, stop = self._kept
        first, end = self._samples_written, len(t)
        if first == end:
            return
        self._samples_written = end
        cid = self._ids.get(ENCODERS.topic) or self._register(ENCODERS)
        stamps = self._stamps(cid, t[first:end])
        from sirius_cli.messagejson import Sample  # noqa: PLC0415  (writers only)

        encode = self._encode
        datas = [encode(Sample(*values)) for values in zip(
            t[first:end], right[first:end], left[first:end], stop[first:end], strict=True)]
        try:
            mcapfile.add_messages(self._mcap, cid, stamps, datas)
        except OSError as exc:
            raise self._write_error(exc) from None

    def _stamps(self, cid: int, times: list[float]) -> list[int]:
        """Log times (ns) of messages at ``times`` (s since the start) on channel ``cid``, as
        :meth:`_write` gives them one by one: :meth:`_ns` of each, never before the one
        before. Vectorised where the times fit in int64 nanoseconds (always, but for a
        recording of centuries), else one by one."""
        last = self._last_ns[cid]
        with np.errstate(over="ignore"):  # a huge t: inf, and the loop below clamps it
            scaled = np.asarray(times, dtype=np.float64) * 1e9
        if np.all(np.abs(scaled) < 2.0**62) and self._start_ns + 2**62 < 2**63 and last < 2**62:
            stamps: list[int] = np.maximum.accumulate(np.concatenate((
                [last], self._start_ns + scaled.astype(np.int64)))).tolist()[1:]
        else:
            stamps = []
            for t in times:
                last = min(max(self._ns(t), last), _NS_MAX)
                stamps.append(last)
        if stamps:
            self._last_ns[cid] = stamps[-1]
        return stamps

    def _write(self, cid: int, data: bytes, ns: int) -> None:
        self._write_samples()  # the file keeps the order the messages were added in
        super()._write(cid, data, ns)

    def flush(self) -> None:
        """Write the samples added so far, the open chunk, and flush the file."""
        self._write_samples()
        super().flush()

    def columns(self) -> SampleColumns:
        """The samples added so far, as columns (what the samples block will hold)."""
        count = len(self._kept[0])
        if self._columns is None or len(self._columns) != count:
            self._columns = SampleColumns.of(*self._kept)
        return self._columns

    def _finish_data(self) -> None:
        """The kept samples once more, as the ``sirius.samples`` block (README, File formats)."""
        self._write_samples()
        columns = self.columns()
        self._mcap.add_attachment(self._start_ns, self._start_ns, BLOCK_NAME,
                                  BLOCK_MEDIA_TYPE, encode_block(columns))

    def add_raw(self, msg: can.Message, t: float | None = None) -> None:
        """Append one CAN frame to ``/can/raw``.

        Log time: ``t`` s since the start on the file's clock (the recorder passes the
        frame's time since its first frame, so a simulated chair's frames, stamped from 0,
        share the encoders' time base), else the frame's own timestamp. The message keeps
        the frame's timestamp either way.
        """
        if t is None:
            self._add(CAN_RAW, frame_to_json(msg), msg.timestamp)
        else:
            self._add(CAN_RAW, frame_to_json(msg), t, absolute=False)


class RunLogWriter(_LogWriter):
    """Writes a run log: replay states, events and (simulated chair) true poses.

    Metadata ``sirius.replay``, written at open and again at close with the outcome.
    """

    _metadata_name = REPLAY_METADATA

    def add_state(self, state: ReplayState) -> None:
        """Append one control step (and its Foxglove poses and ``odom`` → ``base_link``)."""
        from sirius_cli import foxglove  # noqa: PLC0415  (writers only)

        self._add_record(STATES, state)
        ns = self._ns(state.t)
        odom = (state.x, state.y, state.phi)
        self.add_foxglove("/foxglove/odom", foxglove.POSE_IN_FRAME,
                          foxglove.pose_in_frame(ns, odom))
        self.add_foxglove("/foxglove/desired", foxglove.POSE_IN_FRAME,
                          foxglove.pose_in_frame(ns, (state.x_des, state.y_des, state.phi_des)))
        self.add_foxglove("/tf", foxglove.FRAME_TRANSFORM, foxglove.frame_transform(ns, odom))

    def add_event(self, event: Event) -> None:
        """Append one event; its kind must be one of :data:`~sirius_cli.records.EVENT_KINDS`."""
        if event.kind not in EVENT_KINDS:
            raise ValueError(f"event kind {event.kind!r} is not one of {', '.join(EVENT_KINDS)}")
        from sirius_cli import foxglove  # noqa: PLC0415  (writers only)

        self._add_record(EVENTS, event)
        self.add_foxglove("/foxglove/events", foxglove.LOG,
                          foxglove.log(self._ns(event.t), event.kind, event.detail))

    def add_truth(self, pose: TruthPose) -> None:
        """Append the simulated chair's true pose (and ``odom`` → ``base_link_true``)."""
        from sirius_cli import foxglove  # noqa: PLC0415  (writers only)

        self._add_record(TRUTH, pose)
        ns, xyphi = self._ns(pose.t), (pose.x, pose.y, pose.phi)
        self.add_foxglove("/foxglove/truth", foxglove.POSE_IN_FRAME,
                          foxglove.pose_in_frame(ns, xyphi))
        self.add_foxglove("/tf", foxglove.FRAME_TRANSFORM,
                          foxglove.frame_transform(ns, xyphi, foxglove.BASE_LINK_TRUE))

    def set_outcome(self, outcome: str, reason: str) -> None:
        """Record how the replay ended; stored in the metadata when the log closes."""
        self.update_meta({"outcome": outcome, "reason": reason})


class TruthWriter(_LogWriter):
    """Writes a simulated-truth file (``sirius sim --truth``): ``/sim/truth`` poses.

    Metadata ``sirius.sim``.
    """

    _metadata_name = SIM_METADATA

    def add(self, pose: TruthPose) -> None:
        """Append the simulated chair's true pose."""
        self._add_record(TRUTH, pose)


# --------------------------------------------------------------------------- reading


@dataclass(frozen=True)
class Recording:
    """A recording read back: its metadata, kept samples (columns), whether it was recovered."""

    meta: dict[str, Any]
    samples: SampleColumns
    recovered: bool
    path: Path
    recovery_note: str = ""


@dataclass(frozen=True)
class RunLog:
    """A run log read back; ``meta['outcome']`` is ``"unknown"`` if it was never closed."""

    meta: dict[str, Any]
    states: tuple[ReplayState, ...]
    events: tuple[Event, ...]
    truth: tuple[TruthPose, ...]
    recovered: bool
    path: Path
    recovery_note: str = ""


@dataclass(frozen=True)
class TruthLog:
    """A simulated-truth file read back."""

    meta: dict[str, Any]
    truth: tuple[TruthPose, ...]
    recovered: bool
    path: Path
    recovery_note: str = ""


@dataclass(frozen=True)
class _FileKind:
    label: str
    metadata_name: str
    channels: tuple[_Channel, ...]


_RECORDING: Final = _FileKind("recording", RECORDING_METADATA, (ENCODERS, CAN_RAW))
_RUN_LOG: Final = _FileKind("run log", REPLAY_METADATA, (STATES, EVENTS, TRUTH))
_TRUTH: Final = _FileKind("simulated-truth file", SIM_METADATA, (TRUTH,))
_LABELS: Final = {k.metadata_name: k.label for k in (_RECORDING, _RUN_LOG, _TRUTH)}

# What mcap 1.6's own stream reader raises on a file cut or damaged inside a record (found by
# cutting a file at every byte and by flipping random bytes), for the scans that use it
# (``sirius info``): its own errors (EndOfFile, RecordLengthLimitExceeded, InvalidMagic), a
# short read unpacked (struct.error), a cut zstd frame, a chunk CRC mismatch or bad UTF-8
# (ValueError), and a damaged length field — a read of ≥ 2**63 bytes (OverflowError) or a
# chunk whose uncompressed size zstd cannot allocate. The readers here use mcapfile instead.
READ_ERRORS: Final = (
    McapError,
    struct.error,
    zstandard.ZstdError,
    ValueError,
    OverflowError,
    MemoryError,
)


def _open_mcap(path: Path) -> mmap.mmap:
    """The file mapped for reading, after the checks that need no MCAP parsing.

    A map, not a buffered file: ``mmap.read(n)`` returns at most what exists, where
    ``BufferedReader.read(n)`` first allocates ``n`` bytes for a damaged length field.
    """
    try:
        info = path.stat()
    except FileNotFoundError:
        raise FileFormatError(path, "no such file") from None
    except OSError as exc:
        raise FileFormatError(path, f"cannot read: {exc.strerror}") from None
    if stat.S_ISDIR(info.st_mode):
        raise FileFormatError(path, "is a directory, not an MCAP file")
    if not stat.S_ISREG(info.st_mode):
        raise FileFormatError(path, "is not a regular file")
    if info.st_size == 0:
        raise FileFormatError(path, "empty file (0 bytes), not an MCAP file")
    try:
        with path.open("rb") as file:
            data = mmap.mmap(file.fileno(), 0, access=mmap.ACCESS_READ)
    except OSError as exc:
        raise FileFormatError(path, f"cannot read: {exc.strerror}") from None
    magic = data[: len(_MAGIC)]
    if magic != _MAGIC:
        data.close()
        if _MAGIC.startswith(magic):
            raise FileFormatError(path, f"truncated: {len(magic)} bytes, inside the MCAP magic")
        raise FileFormatError(path, "not an MCAP file (it does not start with the MCAP magic)")
    return data


class _Scan:
    """One linear, file-order pass over a sirius MCAP file of a given kind.

    :meth:`messages` yields ``(channel, data)`` for the channels in ``load``, checking the
    header profile and each known channel's encoding and schema name on the way;
    :meth:`encoder_columns` reads a recording's samples. A file cut short (no footer, cut
    inside a record) ends the read quietly, with ``complete`` False and the reason in
    ``note``; a damaged chunk or record anywhere is a :class:`FileFormatError` naming its
    byte offset (:mod:`sirius_cli.mcapfile`).
    """

    def __init__(self, path: Path, kind: _FileKind, load: frozenset[str]) -> None:
        self.path = path
        self.kind = kind
        self.load = load
        self.metadata: list[tuple[str, dict[str, str]]] = []
        self.block: mcapfile.Attachment | None = None
        self.complete = False
        self.note = ""
        self.count = 0
        self._known = {c.topic: c for c in kind.channels}
        self._schemas: dict[int, mcapfile.Schema] = {}
        self._topics: dict[int, _Channel | None] = {}
        self._wanted: set[int] = set()

    def messages(self) -> Iterator[tuple[_Channel, bytes]]:
        """The messages of the loaded channels, in file order (chunks expanded as met)."""
        with _open_mcap(self.path) as buf, self._reading():
            for op, offset, body in self._top(buf):
                if op == mcapfile.OP_CHUNK:
                    data = mcapfile.chunk_records(body, offset)
                    for inner_op, inner in mcapfile.inner_records(data, offset):
                        item = self._take(inner_op, inner, offset)
                        if item is not None:
                            self.count += 1
                            yield item
                else:
                    item = self._take(op, body, offset)
                    if item is not None:
                        self.count += 1
                        yield item

    def collect(self) -> dict[str, list[bytes]]:
        """All messages of the loaded channels, by topic."""
        out: dict[str, list[bytes]] = {topic: [] for topic in self.load}
        for channel, data in self.messages():
            out[channel.topic].append(data)
        return out

    def encoder_columns(self) -> SampleColumns:
        """A recording's samples: from its block if intact, else from its messages.

        Every chunk is checked either way. The block comes last, so the chunks wait for the
        end of the walk: with an intact block they are only checked, by the file's
        data-section CRC where it has one that agrees (:func:`sirius_cli.mcapfile.
        data_crc_agrees`: sirius writes one), else each decompressed and CRC-checked
        (:func:`sirius_cli.mcapfile.check_chunk`: none kept); without one they are walked
        for the messages.
        """
        units: list[tuple[int, int, bytes]] = []  # (opcode, offset, body) in file order
        checked = False
        with _open_mcap(self.path) as buf, self._reading():
            for op, offset, body in self._top(buf):
                if op in (mcapfile.OP_CHUNK, mcapfile.OP_MESSAGE):
                    units.append((op, offset, body))
                elif op == mcapfile.OP_ATTACHMENT:
                    self._attachment(body, offset)
                elif op == mcapfile.OP_DATA_END:
                    checked = mcapfile.data_crc_agrees(buf, offset, body)
                else:
                    self._take(op, body, offset)
        columns = self._block_columns()
        if columns is not None:
            with self._damage():  # a damaged chunk is an error, as in the walk
                for op, offset, body in units:
                    if op == mcapfile.OP_CHUNK and not checked:
                        mcapfile.check_chunk(body, offset)
            self.count = len(columns)
            return columns
        datas: list[bytes] = []
        self._expand(units, datas)
        self.count = len(datas)
        return _encoder_columns(self.path, datas)

    def _expand(self, units: list[tuple[int, int, bytes]], out: list[bytes]) -> None:
        """The loaded channels' payloads of chunks and top-level messages, in file order."""
        with self._damage():  # a damaged record inside a chunk is an error, as above
            for op, offset, body in units:
                if op == mcapfile.OP_CHUNK:
                    mcapfile.chunk_messages(mcapfile.chunk_records(body, offset), offset,
                                            self._wanted, self._topics, out,
                                            functools.partial(self._take_at, offset))
                else:
                    item = self._take(op, body, offset)
                    if item is not None:
                        out.append(item[1])

    def _take_at(self, offset: int, op: int, body: bytes) -> None:
        self._take(op, body, offset)

    def _attachment(self, body: bytes, offset: int) -> None:
        found = mcapfile.attachment(body, offset)
        if found.name == BLOCK_NAME and found.media_type == BLOCK_MEDIA_TYPE:
            self.block = found

    def _block_columns(self) -> SampleColumns | None:
        block = self.block
        if block is None or not block.intact:
            return None
        return decode_block(block.data)

    @contextlib.contextmanager
    def _reading(self) -> Iterator[None]:
        """Around the walk of the file: a cut ends it with a note, damage is an error."""
        try:
            with self._damage():
                yield
        except mcapfile.CutError as exc:
            self.note = exc.problem
        else:
            self.complete = True

    @contextlib.contextmanager
    def _damage(self) -> Iterator[None]:
        """Damage anywhere is a FileFormatError naming its byte offset."""
        try:
            yield
        except mcapfile.DamageError as exc:
            raise FileFormatError(
                self.path, f"damaged at byte {exc.offset}: {exc.problem}; not read"
            ) from None

    def _top(self, buf: mcapfile.Buffer) -> Iterator[tuple[int, int, bytes]]:
        """The top-level records after the header, whose profile is checked first."""
        records = mcapfile.records(buf)
        first = next(records)
        if first[0] != mcapfile.OP_HEADER:
            raise FileFormatError(self.path, "the MCAP file does not begin with a header record")
        profile = mcapfile.header_profile(first[2], first[1])
        if profile != PROFILE:
            raise FileFormatError(
                self.path, f"MCAP profile is {profile!r}, not {PROFILE!r}: not a sirius file"
            )
        yield from records

    def meta(self) -> dict[str, Any]:
        """The merged metadata record of the file's kind (call after the pass)."""
        name = self.kind.metadata_name
        strings: dict[str, str] = {}
        for record_name, pairs in self.metadata:
            if record_name == name:
                strings.update(pairs)
        if strings:
            return _decode_meta(self.path, name, strings)
        others = sorted(_LABELS[m] for m, _ in self.metadata if m in _LABELS)
        if others:
            raise FileFormatError(self.path, f"is a sirius {others[0]}, not a {self.kind.label}")
        cut = f": {self.note}" if self.note else ""
        raise FileFormatError(self.path, f"no {name!r} metadata record{cut}")

    def _take(self, op: int, body: bytes, offset: int) -> tuple[_Channel, bytes] | None:
        if op == mcapfile.OP_MESSAGE:
            cid, data = mcapfile.message_channel(body, offset)
            try:
                channel = self._topics[cid]
            except KeyError:
                raise mcapfile.DamageError(
                    offset, f"a message on undeclared channel id {cid}"
                ) from None
            if channel is not None and channel.topic in self.load:
                return channel, data
        elif op == mcapfile.OP_SCHEMA:
            found = mcapfile.schema(body, offset)
            self._schemas[found.id] = found
        elif op == mcapfile.OP_CHANNEL:
            record = mcapfile.channel(body, offset)
            known = self._check_channel(record)
            self._topics[record.id] = known
            if known is not None and known.topic in self.load:
                self._wanted.add(record.id)
        elif op == mcapfile.OP_METADATA:
            self.metadata.append(mcapfile.metadata(body, offset))
        return None

    def _check_channel(self, record: mcapfile.Channel) -> _Channel | None:
        known = self._known.get(record.topic)
        if known is None:
            return None
        schema = self._schemas.get(record.schema_id)
        found = (schema.name, schema.encoding) if schema else ("(none)", "")
        if found != (known.schema_name, SCHEMA_ENCODING):
            raise FileFormatError(
                self.path,
                f"channel {record.topic} has schema {found[0]!r} ({found[1] or 'no'} encoding),"
                f" expected {known.schema_name!r} ({SCHEMA_ENCODING})",
            )
        if record.message_encoding != MESSAGE_ENCODING:
            raise FileFormatError(
                self.path,
                f"channel {record.topic} has message encoding {record.message_encoding!r},"
                f" expected {MESSAGE_ENCODING!r}",
            )
        return known

    @property
    def recovery_note(self) -> str:
        """What a reader tells its user about a file read only in part ("" if complete)."""
        return f"{self.note}; kept the {self.count} messages before it" if self.note else ""


def _encoder_columns(path: Path, datas: list[bytes]) -> SampleColumns:
    """The columns of ``/sirius/encoders`` payloads: one msgspec decode of them all.

    Where that fails, or lets through what the field checks refuse (a non-finite time,
    invalid UTF-8), the messages are decoded one by one so the error names the first bad
    message and field exactly as for every other channel.
    """
    from sirius_cli.messagejson import ENCODER_MESSAGES, DecodeError  # noqa: PLC0415

    try:
        # str, not bytes: the per-message check refuses invalid UTF-8 even where unused
        items = ENCODER_MESSAGES.decode("[" + b",".join(datas).decode() + "]")
        columns = SampleColumns(
            np.array([m.t for m in items], dtype=np.float64),
            np.array([m.n_right for m in items], dtype=np.int64),
            np.array([m.n_left for m in items], dtype=np.int64),
            np.array([m.stop for m in items], dtype=np.bool_),
        )
        if np.all(np.isfinite(columns.t)):
            return columns
    except (DecodeError, UnicodeDecodeError, OverflowError):
        pass
    samples = [_decode_one(path, ENCODERS, i, d) for i, d in enumerate(datas)]
    try:
        return SampleColumns.from_samples(samples)
    except ValueError as exc:
        raise FileFormatError(path, f"{ENCODERS.topic}: {exc}") from None


def _decode_one(path: Path, channel: _Channel, index: int, data: bytes) -> Any:
    """The record of message ``index`` of a channel; FileFormatError names message and field."""
    try:
        obj = _DECODER.decode(data.decode())
    except ValueError as exc:  # also bad UTF-8
        raise FileFormatError(
            path, f"{channel.topic} message {index}: not valid JSON ({exc})"
        ) from None
    if not isinstance(obj, dict):
        raise FileFormatError(
            path, f"{channel.topic} message {index}: {_json_type(obj)}, not a JSON object"
        )
    try:
        return channel.make(*_checked_values(channel, obj))
    except ValueError as exc:
        raise FileFormatError(path, f"{channel.topic} message {index}: {exc}") from None


_Records = dict[str, tuple[Any, ...]]


def _read(path: str | os.PathLike[str], kind: _FileKind) -> tuple[_Scan, dict[str, Any], _Records]:
    """Scan a file of a kind (all channels but ``/can/raw``); scan, metadata, records by topic."""
    load = [c for c in kind.channels if c is not CAN_RAW]
    scan = _Scan(Path(path), kind, frozenset(c.topic for c in load))
    datas = scan.collect()
    meta = scan.meta()
    records = {
        c.topic: tuple(_decode_one(scan.path, c, i, d) for i, d in enumerate(datas[c.topic]))
        for c in load
    }
    return scan, meta, records


def read_recording(path: str | os.PathLike[str]) -> Recording:
    """Read a recording's samples as columns (not its ``/can/raw`` frames: see
    :class:`RawFrameReader`), from its ``sirius.samples`` block if that is intact, else from
    its ``/sirius/encoders`` messages.

    Raises
    ------
    FileFormatError
        Missing, empty, not MCAP, damaged (a chunk failing its CRC or decompression, a
        malformed record), cut before its metadata, not a sirius recording, a wrong schema,
        or a message with missing, mistyped or non-finite fields.
    """
    scan = _Scan(Path(path), _RECORDING, frozenset({ENCODERS.topic}))
    columns = scan.encoder_columns()
    meta = scan.meta()
    return Recording(meta, columns, not scan.complete, scan.path, scan.recovery_note)


def read_run_log(path: str | os.PathLike[str]) -> RunLog:
    """Read a run log (outcome ``"unknown"`` if never closed); raises as :func:`read_recording`."""
    scan, meta, records = _read(path, _RUN_LOG)
    meta.setdefault("outcome", UNKNOWN_OUTCOME)
    meta.setdefault("reason", _NOT_CLOSED)
    return RunLog(
        meta,
        records[STATES.topic],
        records[EVENTS.topic],
        records[TRUTH.topic],
        not scan.complete,
        scan.path,
        scan.recovery_note,
    )


def read_truth(path: str | os.PathLike[str]) -> TruthLog:
    """Read a simulated-truth file. Raises as :func:`read_recording`."""
    scan, meta, records = _read(path, _TRUTH)
    return TruthLog(meta, records[TRUTH.topic], not scan.complete, scan.path, scan.recovery_note)


class RawFrameReader:
    """The ``/can/raw`` frames of a recording as python-can messages, streamed in file order.

    Iterate once; afterwards ``recovered`` and ``recovery_note`` say whether the file was
    cut. Raises :class:`FileFormatError` as :func:`read_recording` does (the metadata check
    comes after the last frame).
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.recovered = False
        self.recovery_note = ""

    def __iter__(self) -> Iterator[can.Message]:
        scan = _Scan(self.path, _RECORDING, frozenset({CAN_RAW.topic}))
        for index, (_, data) in enumerate(scan.messages()):
            yield _decode_one(self.path, CAN_RAW, index, data)
        scan.meta()
        self.recovered = not scan.complete
        self.recovery_note = scan.recovery_note


__all__ = [
    "CAN_RAW",
    "ENCODERS",
    "EVENTS",
    "FLUSH_INTERVAL_S",
    "PROFILE",
    "RECORDING_METADATA",
    "REPLAY_METADATA",
    "SIM_METADATA",
    "STATES",
    "TRUTH",
    "RawFrameReader",
    "Recording",
    "RecordingWriter",
    "RunLog",
    "RunLogWriter",
    "TruthLog",
    "TruthWriter",
    "frame_from_json",
    "frame_to_json",
    "read_recording",
    "read_run_log",
    "read_truth",
]


def recording_geometry(recording: Recording, fallback: RobotGeometry) -> RobotGeometry:
    """The geometry stored in the recording's metadata (``geometry`` table), else ``fallback``.

    Raises
    ------
    FileFormatError
        The metadata has a ``geometry`` entry that is not a valid geometry.
    """
    stored = recording.meta.get("geometry")
    if stored is None:
        return fallback
    if not isinstance(stored, Mapping):
        raise FileFormatError(recording.path, "metadata 'geometry' is not a table")
    known = {"wheel_radius", "half_track", "counts_per_rev"}
    try:
        return RobotGeometry.from_mapping({k: v for k, v in stored.items() if k in known})
    except (ConfigError, TypeError) as exc:
        raise FileFormatError(recording.path, f"metadata geometry: {exc}") from None


def file_sha256(path: str | os.PathLike[str]) -> str:
    """Hex SHA-256 of a file's bytes (run logs name their source recording by it)."""
    import hashlib  # noqa: PLC0415  (OpenSSL's start-up: only for the run logs that name one)

    digest = hashlib.sha256()
    with Path(path).open("rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
