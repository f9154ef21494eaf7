"""What a file is, at a glance (``sirius info``, as ``mcap info`` or ``ros2 bag info``).

:func:`describe` reads a file once for its channels (any MCAP file, of any profile: topic,
schema, encoding, message count, first and last log time, whether it is complete) and, for a
sirius file, once more through the format's own reader for what the file means: a
recording's samples, pieces, stops and geometry; a run log's steps, outcome, reason and
source recording (name and sha256); a simulated-truth file's poses. A file that is not MCAP
is read as a python-can capture (ASC, BLF, candump, CSV, TRC, SQLite): its frames and times.
"""

from __future__ import annotations

import dataclasses
import datetime
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Final, cast

from mcap.exceptions import EndOfFile
from mcap.records import Channel, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from sirius_cli.config import RobotGeometry
from sirius_cli.errors import FileFormatError
from sirius_cli.logs import (
    PROFILE,
    READ_ERRORS,
    RECORDING_METADATA,
    REPLAY_METADATA,
    SIM_METADATA,
    read_recording,
    read_run_log,
    read_truth,
    recording_geometry,
)
from sirius_cli.path import build_path

MCAP_MAGIC: Final = b"\x89MCAP0\r\n"
KIND_RECORDING: Final = "recording"
KIND_RUN_LOG: Final = "run log"
KIND_TRUTH: Final = "simulated-truth file"
KIND_CAPTURE: Final = "capture"
KIND_MCAP: Final = "MCAP file"
_KINDS: Final = {RECORDING_METADATA: KIND_RECORDING, REPLAY_METADATA: KIND_RUN_LOG,
                 SIM_METADATA: KIND_TRUTH}


@dataclass(frozen=True)
class ChannelInfo:
    """One channel: topic, schema name, message encoding and message count."""

    topic: str
    schema: str
    encoding: str
    messages: int


@dataclass(frozen=True)
class FileInfo:
    """What :func:`describe` found; ``None`` where the kind of file has no such thing.

    Times: ``start_time`` ISO 8601 UTC, ``duration`` s from the first to the last message.
    """

    path: str
    kind: str
    profile: str | None = None
    sirius_version: str | None = None
    start_time: str | None = None
    duration: float | None = None
    samples: int | None = None
    pieces: int | None = None
    stops: int | None = None
    geometry: dict[str, float] | None = None
    outcome: str | None = None
    reason: str | None = None
    source_recording: str | None = None
    source_sha256: str | None = None
    channels: tuple[ChannelInfo, ...] = ()
    truncated: bool = False
    note: str = ""

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dictionary (``sirius info --json``)."""
        return dataclasses.asdict(self)


@dataclass
class _Pass:
    """One linear pass over an MCAP file: channels, counts, metadata, log-time span."""

    profile: str = ""
    channels: dict[int, Channel] = field(default_factory=dict)
    schemas: dict[int, Schema] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    metadata: list[str] = field(default_factory=list)
    first_ns: int | None = None
    last_ns: int | None = None
    note: str = ""

    def take(self, record: object) -> None:
        if isinstance(record, Message):
            self.counts[record.channel_id] = self.counts.get(record.channel_id, 0) + 1
            t = record.log_time
            self.first_ns = t if self.first_ns is None else min(self.first_ns, t)
            self.last_ns = t if self.last_ns is None else max(self.last_ns, t)
        elif isinstance(record, Header):
            self.profile = record.profile
        elif isinstance(record, Schema):
            self.schemas[record.id] = record
        elif isinstance(record, Channel):
            self.channels.setdefault(record.id, record)
        elif isinstance(record, Metadata):
            self.metadata.append(record.name)

    def channel_infos(self) -> tuple[ChannelInfo, ...]:
        out = []
        for cid, channel in sorted(self.channels.items()):
            schema = self.schemas.get(channel.schema_id)
            out.append(ChannelInfo(channel.topic, schema.name if schema else "",
                                   channel.message_encoding, self.counts.get(cid, 0)))
        return tuple(out)

    @property
    def duration(self) -> float | None:
        if self.first_ns is None or self.last_ns is None:
            return None
        return (self.last_ns - self.first_ns) / 1e9


def _records(stream: IO[bytes], size: int) -> Iterator[object]:
    reader = StreamReader(stream, validate_crcs=True, record_size_limit=max(size, 1))
    yield from reader.records


def scan_mcap(path: Path) -> _Pass:
    """Every record of an MCAP file in file order; a cut or damaged file ends the pass."""
    found = _Pass()
    size = path.stat().st_size
    with path.open("rb") as stream:
        try:
            for record in _records(cast(IO[bytes], stream), size):
                found.take(record)
        except EndOfFile:
            found.note = "the file ends without the MCAP footer (truncated)"
        except READ_ERRORS as exc:
            found.note = f"the file is cut or damaged near byte {stream.tell()} ({exc})"
    return found


def _iso(ns: int | None) -> str | None:
    if ns is None:
        return None
    return datetime.datetime.fromtimestamp(ns / 1e9, tz=datetime.UTC).isoformat()


def _sirius_kind(scan: _Pass) -> str | None:
    for name in scan.metadata:
        if name in _KINDS:
            return _KINDS[name]
    return None


def _geometry_dict(geometry: RobotGeometry) -> dict[str, float]:
    return {"wheel_radius": geometry.wheel_radius, "half_track": geometry.half_track,
            "counts_per_rev": geometry.counts_per_rev}


def _recording_details(path: Path, base: FileInfo) -> FileInfo:
    recording = read_recording(path)
    geometry = recording_geometry(recording, RobotGeometry())
    samples = recording.samples
    pieces = len(build_path(samples, geometry).pieces) if len(samples) >= 2 else 0
    kind = base.kind
    if recording.meta.get("source") == "python-can" and not samples:
        kind = f"{KIND_CAPTURE} (sirius MCAP, /can/raw)"
    return dataclasses.replace(
        base, kind=kind, samples=len(samples), pieces=pieces,
        stops=sum(1 for s in samples if s.stop), geometry=_geometry_dict(geometry),
        **_common(recording.meta))


def _common(meta: Mapping[str, Any]) -> dict[str, Any]:
    version = meta.get("sirius_version")
    start = meta.get("start_time")
    return {"sirius_version": version if isinstance(version, str) else None,
            "start_time": start if isinstance(start, str) else None}


def _run_log_details(path: Path, base: FileInfo) -> FileInfo:
    log = read_run_log(path)
    meta = log.meta
    settings = meta.get("settings")
    geometry = settings.get("geometry") if isinstance(settings, Mapping) else None

    def text(key: str) -> str | None:
        value = meta.get(key)
        return value if isinstance(value, str) else None

    return dataclasses.replace(
        base, samples=len(log.states), outcome=text("outcome"), reason=text("reason"),
        source_recording=text("source_recording"), source_sha256=text("source_sha256"),
        geometry=dict(geometry) if isinstance(geometry, Mapping) else None,
        **_common(meta))


def _truth_details(path: Path, base: FileInfo) -> FileInfo:
    truth = read_truth(path)
    return dataclasses.replace(base, samples=len(truth.truth), **_common(truth.meta))


_DETAILS: Final = {KIND_RECORDING: _recording_details, KIND_RUN_LOG: _run_log_details,
                   KIND_TRUTH: _truth_details}


def describe_mcap(path: Path) -> FileInfo:
    """An MCAP file's channels, and for a sirius file what it holds (module docstring)."""
    scan = scan_mcap(path)
    kind = _sirius_kind(scan) if scan.profile == PROFILE else None
    base = FileInfo(
        str(path), kind or (f"{KIND_MCAP} (profile {scan.profile or 'none'})"),
        profile=scan.profile, start_time=_iso(scan.first_ns), duration=scan.duration,
        channels=scan.channel_infos(), truncated=bool(scan.note), note=scan.note)
    if kind is None:
        return base
    return _DETAILS[kind](path, base)


def describe_capture(path: Path) -> FileInfo:
    """A python-can capture's frame count and times (``can.LogReader``)."""
    from sirius_cli.recorder import open_log  # noqa: PLC0415  (python-can only for captures)

    reader = open_log(path)
    count, first, last = 0, None, None
    try:
        for msg in reader:
            count += 1
            first = msg.timestamp if first is None else first
            last = msg.timestamp
    finally:
        reader.stop()
    start = None if first is None else round(first * 1e9)
    return FileInfo(str(path), KIND_CAPTURE, start_time=_iso(start), samples=count,
                    duration=None if first is None or last is None else last - first,
                    channels=(ChannelInfo("(CAN frames)", "", path.suffix.lstrip("."), count),))


def describe(path: Path) -> FileInfo:
    """What the file is and holds.

    Raises
    ------
    FileFormatError
        Missing, a directory, empty, or neither MCAP nor a capture python-can reads.
    """
    if not path.exists():
        raise FileFormatError(path, "no such file")
    if not path.is_file():
        raise FileFormatError(path, "is not a regular file")
    with path.open("rb") as file:
        magic = file.read(len(MCAP_MAGIC))
    if not magic:
        raise FileFormatError(path, "empty file (0 bytes)")
    if magic == MCAP_MAGIC:
        return describe_mcap(path)
    return describe_capture(path)
