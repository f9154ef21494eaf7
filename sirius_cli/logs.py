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
    quiet calls :meth:`flush` itself. Readers read linearly and in file order (the
    non-seeking, non-sorting read measured in docs/design.md §10), accept a file without a
    footer or cut inside a record, keep what came before and say so (``recovered``,
    ``recovery_note``).
"""

from __future__ import annotations

import dataclasses
import datetime
import hashlib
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
from typing import IO, Any, Final, Self, cast

import can
import zstandard
from mcap.exceptions import EndOfFile, McapError
from mcap.records import Channel, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

from sirius_cli import __version__, foxglove
from sirius_cli.config import RobotGeometry
from sirius_cli.errors import BadInputError, ConfigError, FileFormatError
from sirius_cli.records import EVENT_KINDS, EncoderSample, Event, ReplayState, TruthPose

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

_MAGIC: Final = b"\x89MCAP0\r\n"
_NS_MAX: Final = 2**64 - 1
_NOT_CLOSED: Final = "the run log was not closed (its writer stopped before the end)"
_ENCODER: Final = json.JSONEncoder(allow_nan=False, separators=(",", ":"))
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
        _integer("n_right", "unwrapped right-wheel encoder count, counts (any size, signed)"),
        _integer("n_left", "unwrapped left-wheel encoder count, counts (any size, signed)"),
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


def _create(path: Path) -> IO[bytes]:
    if path.is_dir():
        raise BadInputError(f"{path}: cannot create the file: it is a directory")
    try:
        return path.open("wb")
    except OSError as exc:
        raise BadInputError(f"{path}: cannot create the file: {exc.strerror}") from None


class _LogWriter:
    """The one MCAP writer behind :class:`RecordingWriter`, :class:`RunLogWriter` and
    :class:`TruthWriter`: header, metadata, lazily registered channels, timed flushes.

    Parameters
    ----------
    path
        The file to create (an existing file is replaced).
    meta
        Settings stored in the metadata record (see the module docstring); may not use
        :data:`WRITER_KEYS`.
    start_time_ns
        Start of the file's clock, ns since the Unix epoch; the time of opening if None.
    flush_interval
        Seconds between time-based flushes (what a killed writer may lose).
    """

    _metadata_name: str = ""

    def __init__(
        self,
        path: str | os.PathLike[str],
        meta: Mapping[str, Any],
        *,
        start_time_ns: int | None = None,
        flush_interval: float = FLUSH_INTERVAL_S,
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
        self._stream = _create(self.path)
        self._mcap = Writer(self._stream, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        try:
            self._mcap.start(profile=PROFILE, library=f"sirius/{__version__} {LIBRARY_IDENTIFIER}")
            self._mcap.add_metadata(self._metadata_name, self._meta)
            self.flush()  # header and metadata on disk before the first sample
        except OSError as exc:
            self._stream.close()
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
            if self._dirty:
                self._mcap.add_metadata(self._metadata_name, self._meta)
            self._mcap.finish()  # type: ignore[no-untyped-call]
        except OSError as exc:
            raise self._write_error(exc) from None
        finally:
            self._stream.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def _add_record(self, channel: _Channel, record: Any) -> None:
        """Write a records.py dataclass: each field coerced to its JSON type, checked finite."""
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
        self._add(channel, obj, obj["t"])

    def _add(self, channel: _Channel, obj: dict[str, Any], t: float,
             absolute: bool | None = None) -> None:
        """Write one message; ``t`` in s since the start (or epoch s for absolute channels,
        unless ``absolute`` says otherwise)."""
        if self._closed:
            raise ValueError(f"{self.path}: the writer is closed")
        try:
            data = _ENCODER.encode(obj).encode()
        except (TypeError, ValueError) as exc:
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
        cid = self._ids.get(topic) or self._register_topic(
            topic, schema, foxglove.schema_data(schema))
        stamp = message["timestamp"]
        self._write(cid, _ENCODER.encode(message).encode(),
                    stamp["sec"] * 1_000_000_000 + stamp["nsec"])

    def add_path(self, poses: Iterable[Pose], stops: Iterable[Pose]) -> None:
        """The recorded path, for Foxglove: its poses and its stops (t = 0)."""
        ns = self._ns(0.0)
        self.add_foxglove("/foxglove/path", foxglove.POSES_IN_FRAME,
                          foxglove.poses_in_frame(ns, poses))
        self.add_foxglove("/foxglove/path/stops", foxglove.POSES_IN_FRAME,
                          foxglove.poses_in_frame(ns, stops))

    def _write_error(self, exc: OSError) -> BadInputError:
        return BadInputError(f"{self.path}: cannot write: {exc.strerror or exc}")


def _clock_meta(start_ns: int) -> dict[str, Any]:
    stamp = datetime.datetime.fromtimestamp(start_ns / 1e9, tz=datetime.UTC)
    return {
        "sirius_version": __version__,
        "start_time_ns": start_ns,
        "start_time": stamp.isoformat(),
    }


class RecordingWriter(_LogWriter):
    """Writes a recording: ``/sirius/encoders`` samples and optionally ``/can/raw`` frames.

    Metadata ``sirius.recording``; see :class:`_LogWriter` for the parameters. A context
    manager; :meth:`close` is idempotent.
    """

    _metadata_name = RECORDING_METADATA

    def add(self, sample: EncoderSample) -> None:
        """Append one kept encoder sample (``t`` in s since the start)."""
        self._add_record(ENCODERS, sample)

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
        self._add_record(EVENTS, event)
        self.add_foxglove("/foxglove/events", foxglove.LOG,
                          foxglove.log(self._ns(event.t), event.kind, event.detail))

    def add_truth(self, pose: TruthPose) -> None:
        """Append the simulated chair's true pose (and ``odom`` → ``base_link_true``)."""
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
    """A recording read back: its metadata, kept samples, and whether it was recovered."""

    meta: dict[str, Any]
    samples: tuple[EncoderSample, ...]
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

# What a file cut or damaged inside a record raises from mcap 1.6's stream reader (found by
# cutting a file at every byte and by flipping random bytes): its own errors (EndOfFile,
# RecordLengthLimitExceeded, InvalidMagic), a short read unpacked (struct.error), a cut zstd
# frame, a chunk CRC mismatch or bad UTF-8 (ValueError), and a damaged length field — a read
# of ≥ 2**63 bytes (OverflowError) or a chunk whose uncompressed size zstd cannot allocate.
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
    header profile and each known channel's encoding and schema name on the way. A read that
    stops early (no footer, a cut or damaged record) ends the iteration quietly, with
    ``complete`` False and the reason in ``note``.
    """

    def __init__(self, path: Path, kind: _FileKind, load: frozenset[str]) -> None:
        self.path = path
        self.kind = kind
        self.load = load
        self.metadata: list[Metadata] = []
        self.complete = False
        self.note = ""
        self.count = 0
        self._known = {c.topic: c for c in kind.channels}
        self._schemas: dict[int, Schema] = {}
        self._topics: dict[int, _Channel | None] = {}

    def messages(self) -> Iterator[tuple[_Channel, bytes]]:
        """The messages of the loaded channels, in file order."""
        with _open_mcap(self.path) as stream:
            reader = StreamReader(
                cast(IO[bytes], stream), validate_crcs=True, record_size_limit=len(stream)
            )
            records = reader.records
            try:
                self._check_header(next(records))
                for record in records:
                    item = self._take(record)
                    if item is not None:
                        self.count += 1
                        yield item
            except READ_ERRORS as exc:
                self.note = self._describe(exc, stream.tell())
            else:
                self.complete = True

    def collect(self) -> dict[str, list[bytes]]:
        """All messages of the loaded channels, by topic."""
        out: dict[str, list[bytes]] = {topic: [] for topic in self.load}
        for channel, data in self.messages():
            out[channel.topic].append(data)
        return out

    def meta(self) -> dict[str, Any]:
        """The merged metadata record of the file's kind (call after the pass)."""
        name = self.kind.metadata_name
        strings: dict[str, str] = {}
        for record in self.metadata:
            if record.name == name:
                strings.update(record.metadata)
        if strings:
            return _decode_meta(self.path, name, strings)
        others = sorted(_LABELS[m.name] for m in self.metadata if m.name in _LABELS)
        if others:
            raise FileFormatError(self.path, f"is a sirius {others[0]}, not a {self.kind.label}")
        cut = f": {self.note}" if self.note else ""
        raise FileFormatError(self.path, f"no {name!r} metadata record{cut}")

    def _check_header(self, record: object) -> None:
        if not isinstance(record, Header):
            raise FileFormatError(self.path, "the MCAP file does not begin with a header record")
        if record.profile != PROFILE:
            raise FileFormatError(
                self.path, f"MCAP profile is {record.profile!r}, not {PROFILE!r}: not a sirius file"
            )

    def _take(self, record: object) -> tuple[_Channel, bytes] | None:
        if isinstance(record, Message):
            try:
                channel = self._topics[record.channel_id]
            except KeyError:
                raise FileFormatError(
                    self.path, f"a message on undeclared channel id {record.channel_id}"
                ) from None
            if channel is not None and channel.topic in self.load:
                return channel, record.data
        elif isinstance(record, Schema):
            self._schemas[record.id] = record
        elif isinstance(record, Channel):
            self._topics[record.id] = self._check_channel(record)
        elif isinstance(record, Metadata):
            self.metadata.append(record)
        return None

    def _check_channel(self, record: Channel) -> _Channel | None:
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

    @staticmethod
    def _describe(exc: Exception, offset: int) -> str:
        if isinstance(exc, EndOfFile):
            return (
                "the file ends without the MCAP footer (its writer was killed or is still writing?)"
            )
        return f"the file is cut or damaged near byte {offset} ({type(exc).__name__}: {exc})"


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
    """Read a recording (not its ``/can/raw`` frames: see :class:`RawFrameReader`).

    Raises
    ------
    FileFormatError
        Missing, empty, not MCAP, cut before its metadata, not a sirius recording, a wrong
        schema, or a message with missing, mistyped or non-finite fields.
    """
    scan, meta, records = _read(path, _RECORDING)
    return Recording(
        meta, records[ENCODERS.topic], not scan.complete, scan.path, scan.recovery_note
    )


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
    digest = hashlib.sha256()
    with Path(path).open("rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
