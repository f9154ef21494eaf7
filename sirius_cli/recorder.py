"""The recorder: CAN frames in, a recording out (paper section 6, docs/design.md §2 and §10).

A :class:`Recorder` is fed one :class:`can.Message` at a time, from any source:

* :func:`record_bus` — a live python-can bus (socketcan, udp_multicast, virtual, …), in wall
  time, with a ``--duration``, a stop request, a live status callback, a warning when no
  encoder frame came for 2 s, and bus errors reported;
* :func:`record_log` — a bus capture in any format python-can reads (``can.LogReader``:
  ASC, BLF, candump ``.log``, CSV, TRC, SQLite ``.db``, and ``.mcap`` through
  :mod:`sirius_cli.canio`);
* :func:`record_sim` — a drive script driving the in-process simulated chair
  (``sirius_sim``) in simulated time, with :func:`~sirius_drivers.driving.drive_frames`.

For each frame the recorder decodes the encoder counts with the chair's
:class:`~sirius_drivers.codec.ChairCodec` (a ``struct`` fast path for the built-in layout),
pushes them through the streaming :class:`~sirius_cli.decimate.Decimator` (Δ_max rule, stop
labels, int32 unwrapping) and writes the kept samples with
:class:`~sirius_cli.logs.RecordingWriter`; with ``raw`` it also writes every frame it is fed
to ``/can/raw``.

Choices
    * **Time.** A sample's ``t`` is its frame's timestamp minus the first frame's (any
      frame), so the encoder and ``/can/raw`` log times line up: the writer is opened at
      the first frame with ``start_time_ns`` = that frame's timestamp when it is an epoch
      time (after 1973), else the wall time (simulated time and relative log timestamps
      start near 0); ``/can/raw`` frames are logged on that same clock. A capture keeps its
      own start time where the format holds one (ASC's ``Begin Triggerblock`` date; BLF,
      TRC, candump and SQLite stamp frames in epoch time already). The Foxglove path
      (``/foxglove/path``, ``/foxglove/path/stops``) is written when the recorder closes.
      The output path is probed for writing when the recorder is made
      (nothing existing is touched), so an unwritable path fails before any bus is
      opened; a recorder that saw no frame still leaves a complete recording with no
      samples (``sirius record`` refuses that for a capture).
    * **Atomicity**: a recording from a capture or a script is written beside its target
      and renamed into place at :meth:`Recorder.close`; a failure leaves the old file. A
      live recording (``live``) is written in place, so a SIGKILLed recorder leaves a file
      that reads back up to its last flush, and never over an existing file without
      ``overwrite``.
    * **Filtering** is the bus's (python-can filters, set by whoever opens it:
      ``sirius record`` passes :meth:`~sirius_drivers.codec.ChairCodec.chair_filters`
      unless ``--raw``); the recorder itself picks the chair's ids out of whatever it is
      fed, so an unfiltered bus or a capture works the same.
    * **Malformed frames** — an encoder frame shorter than its DBC length, a remote frame,
      a payload the DBC cannot decode — are counted (``malformed``, with the last problem
      in ``last_problem``) and skipped, never fatal. Error frames are counted apart.
    * **Out-of-order frames**: an encoder frame older than the last one used is counted
      (``out_of_order``) and skipped, so kept samples never go back in time.
    * **Durability**: the writer flushes on a one-second timer checked on each write;
      :meth:`Recorder.poll`, called by the loops, flushes what is pending when the stream
      goes quiet (a chair at rest keeps no samples), so a killed recorder loses about the
      last second. Write errors (unwritable file, full disk) raise
      :class:`~sirius_cli.errors.BadInputError`; what was flushed before stays readable.

The module prints nothing.
"""

from __future__ import annotations

import contextlib
import gzip
import itertools
import math
import sqlite3
import struct
import time
import zlib
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Final, Self, TypeVar

import can
from can.io.blf import BLFParseError

from sirius_cli import foxglove
from sirius_cli.candump import CandumpReader, Fields, message_of
from sirius_cli.config import SiriusConfig
from sirius_cli.decimate import Decimator
from sirius_cli.errors import BadInputError, BusError, FileFormatError, FrameError, SiriusError
from sirius_cli.logs import FLUSH_INTERVAL_S, RecordingWriter
from sirius_cli.outputs import probe
from sirius_cli.path import build_path
from sirius_cli.records import REST_COUNTS, SIM_END_POSE, EncoderSample, TruthPose
from sirius_drivers.codec import ChairCodec, ChairStatus
from sirius_drivers.driving import drive_frames
from sirius_drivers.script import CommandSeries, DriveScript, script_commands
from sirius_drivers.simbus import SimChairBus

_F = TypeVar("_F")
NO_ENCODER_WARNING_S: Final = 2.0
"""Seconds without an encoder frame on a live bus before :func:`record_bus` warns."""
_EPOCH_MIN: Final = 1e8  # s: a timestamp after 1973 is taken as Unix time
_BATCH: Final = 256  # frames between two housekeeping passes of a saturated bus
_MORE: Final = range(_BATCH - 1)
_STREAM_BATCH: Final = 32  # the same for a stream, which may be slow (a real-time chair)
_POLL_S: Final = 0.1  # s: longest wait on a quiet bus (stop and duration latency)
_SETTLE_S: Final = 1.0  # s of zero commands after a script: the chair comes to rest
_STATUS_MEMO: Final = 4096  # status payloads remembered (a rolling counter makes ~256 × states)

PERIOD_FRAMES: Final = 64
"""Encoder intervals whose median is taken as the stream's period (lost-frame counting)."""
GAP_PERIODS: Final = 1.5
"""An encoder interval longer than this many periods is a gap: frames were lost."""
_CAN_ERR_CRTL: Final = 0x00000004  # SocketCAN error class: controller problems (data[1])
_CAN_ERR_CRTL_OVERFLOW: Final = 0x01 | 0x02  # RX and TX buffer overflow

END_STREAM: Final = "end"
END_DURATION: Final = "duration"
END_STOPPED: Final = "stopped"


def _never() -> bool:
    return False


# --------------------------------------------------------------------------- statistics


@dataclass(frozen=True, slots=True)
class RecordStats:
    """What a recorder has done so far (a snapshot).

    Attributes
    ----------
    frames
        Frames fed to the recorder (after the bus filter).
    encoder_frames
        Encoder-count frames decoded and pushed to the decimator.
    status_frames, other_frames, error_frames
        Chair-status frames, frames of other ids, CAN error frames.
    malformed
        Encoder or status frames that did not decode (wrong DLC, remote, bad payload).
    out_of_order
        Encoder frames older than the previous one, skipped.
    samples, stops
        Samples kept (written) and stops labelled among them.
    raw_frames
        Frames written to ``/can/raw``.
    lost_frames
        Encoder frames missing from the stream: each gap longer than 1.5 periods counts
        round(gap / period) − 1, the period being the stream's own (the median of its first
        :data:`PERIOD_FRAMES` intervals; 10 ms for the chair's 100 Hz).
    overruns
        Receive overruns the interface reported (SocketCAN controller error frames with
        ``CAN_ERR_CRTL_RX_OVERFLOW``/``TX_OVERFLOW``): frames lost before sirius saw them.
    encoder_period
        The encoder stream's period as measured, s (0 until measured).
    distance
        Distance driven by the wheel-axle midpoint, summed over the kept samples,
        Σ R/(2c) |ΔN_R + ΔN_L|, m.
    elapsed
        Time from the first to the last frame, s (bus or log time).
    """

    frames: int = 0
    encoder_frames: int = 0
    status_frames: int = 0
    other_frames: int = 0
    error_frames: int = 0
    malformed: int = 0
    out_of_order: int = 0
    samples: int = 0
    stops: int = 0
    raw_frames: int = 0
    distance: float = 0.0
    elapsed: float = 0.0
    lost_frames: int = 0
    overruns: int = 0
    encoder_period: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """The stats as a plain dict (stored in the recording's metadata at close)."""
        return asdict(self)


def recording_meta(config: SiriusConfig, codec: ChairCodec, raw: bool) -> dict[str, Any]:
    """The metadata every recording carries: geometry, decimation, DBC and signal names.

    ``geometry`` is exactly ``{wheel_radius, half_track, counts_per_rev}`` (what ``sirius
    check`` reads); ``decimation`` every :class:`~sirius_cli.config.Decimation` setting
    (``delta_max``, ``stop_time``, ``still_counts``); ``dbc`` is the DBC path or
    ``"built-in"``; ``signals`` the :class:`~sirius_cli.config.CanLayout` names;
    ``frame_ids`` the resolved ids.
    """
    geometry = config.geometry
    layout = asdict(config.can)
    dbc = layout.pop("dbc")
    return {
        "recorder": "sirius record",
        "geometry": {
            "wheel_radius": geometry.wheel_radius,
            "half_track": geometry.half_track,
            "counts_per_rev": geometry.counts_per_rev,
        },
        "decimation": asdict(config.decimation),
        "dbc": str(dbc) if dbc else "built-in",
        "signals": layout,
        "frame_ids": {"encoder": codec.encoder_id, "status": codec.status_id,
                      "command": codec.command_id},
        "raw": raw,
    }


# --------------------------------------------------------------------------- the recorder


def _no_fast_path(data: bytes | bytearray) -> tuple[int, int]:
    """The layout has no struct form: send every frame to cantools."""
    raise struct.error("no struct layout")


class Recorder:
    """Decode, decimate and write a stream of CAN frames, one :meth:`feed` at a time.

    Parameters
    ----------
    path
        The recording to write, from the first frame: in place when ``live`` (a bus
        recording, which must survive SIGKILL), else atomically (the target appears, or is
        replaced, only at :meth:`close`; :meth:`discard` leaves it untouched).
    config
        Geometry, decimation (Δ_max, stop time) and CAN layout; the defaults if None.
    meta
        More metadata for the recording (``bus``, ``source_log``, ``script``, …); merged
        over :func:`recording_meta`.
    raw
        Also write every frame fed to ``/can/raw``.
    codec
        The frame layout; built from ``config.can`` if None.
    flush_interval
        Seconds between timed flushes (what a killed recorder may lose).
    clock
        Monotonic wall clock of the flush timer, s.
    live
        Write the file in place (see ``path``).
    overwrite
        A live recording may replace an existing file (False refuses it at once).

    Raises
    ------
    BadInputError
        The output path cannot be created (probed at once, nothing existing is touched).
    """

    def __init__(
        self,
        path: str | Path,
        config: SiriusConfig | None = None,
        *,
        meta: Mapping[str, Any] | None = None,
        raw: bool = False,
        codec: ChairCodec | None = None,
        flush_interval: float = FLUSH_INTERVAL_S,
        clock: Callable[[], float] = time.monotonic,
        live: bool = False,
        overwrite: bool = True,
    ) -> None:
        self.path = Path(path)
        self.live, self.overwrite = live, overwrite
        self.config = config or SiriusConfig()
        self.codec = codec or ChairCodec(self.config.can)
        self.raw = raw
        self.meta = {**recording_meta(self.config, self.codec, raw), **(meta or {})}
        probe(self.path, live=live, overwrite=overwrite)
        self._decimator = Decimator(self.config.decimation)
        self._push = self._decimator.push
        self._writer: RecordingWriter | None = None
        self._extra = True  # feed's slow entry: open the writer, write raw frames
        self._enc_id = self.codec.encoder_id
        self._enc_ext = self.codec.encode_counts(0, 0).is_extended_id
        self._status_key = (self.codec.status_id,
                            self.codec.encode_status(ChairStatus(0, False, 0)).is_extended_id)
        self._enc_len = self.codec.encoder_length
        fast = self.codec.counts_struct()
        self._fast = fast
        self._unpack = fast.unpack_from if fast is not None else _no_fast_path
        self._interval, self._clock = flush_interval, clock
        self._due = clock() + flush_interval
        self._written = self._flushed = 0
        self._t0 = self._first_ts = self._last_ts = 0.0
        self._last_enc_ts = -math.inf
        self._gap_s = -math.inf  # learning the period: every interval goes to _gap
        self._intervals: list[float] = []
        self._period = 0.0
        self.lost_frames = self.overruns = 0
        self._prev: EncoderSample | None = None
        self._distance_counts = 0
        self._closed = False
        self._late_meta: dict[str, Any] = {}
        self.failure: BaseException | None = None
        """The write error that stopped the recorder, if any."""
        self.last_problem = ""
        """What was wrong with the last malformed frame."""
        self.last_status: int | None = None
        """The chair state of the last status frame (:class:`ChairState` value)."""
        self.status_frames = self.other_frames = 0
        self._status_states: dict[tuple[int, bytes], int] = {}  # payload → state (cantools is slow)
        self.error_frames = self.malformed = self.out_of_order = self.raw_frames = 0

    # -- the hot path ----------------------------------------------------------------------

    def feed(self, msg: can.Message) -> None:
        """Take one frame: decode it if it is the chair's, decimate, write what is kept.

        The hot path of ``sirius record`` (kept inline: a few hundred nanoseconds).

        Raises
        ------
        BadInputError
            The recording cannot be written (the recorder is then failed; close it).
        """
        if self._extra:  # the first frame, or --raw
            self._first_or_raw(msg)
        if (msg.arbitration_id != self._enc_id or msg.is_extended_id != self._enc_ext
                or msg.is_error_frame):  # an error frame's id is its error class
            self._other(msg)
            return
        try:
            if msg.dlc < self._enc_len:
                raise struct.error
            right, left = self._unpack(msg.data)
        except struct.error:  # short data, or no struct layout: cantools decides
            counts = self._slow_counts(msg)
            if counts is None:
                return
            right, left = counts
        self._counts(msg.timestamp, right, left)

    def feed_fields(self, frames: Sequence[Fields | can.Message]) -> None:
        """:meth:`feed` of each of some frames as :meth:`CandumpReader.fields` gives them.

        An encoder frame's counts go to the decimator, and a status frame whose payload was
        decoded before is counted, without a ``can.Message`` being built (a third of the
        time of ``record --from-log``); the first frame, other ids, short, odd or new ones go
        through :meth:`feed` as their message. The same counters and recording as feeding
        the messages (tests compare).
        """
        todo = iter(frames)
        while self._extra:  # the first frame opens the writer (with --raw: every frame)
            frame = next(todo, None)
            if frame is None:
                return
            self.feed(message_of(frame) if isinstance(frame, tuple) else frame)
        encoder, status = (self._enc_id, self._enc_ext), self._status_key
        size, fast, counts = self._enc_len, self._fast, self._counts
        known, count_status = self._status_states, self._count_status
        for frame in todo:
            if not isinstance(frame, tuple):
                self.feed(frame)
                continue
            stamp, ident, extended, _, payload, _ = frame
            key = (ident, extended)
            if key == encoder and len(payload) >= size and fast is not None:
                right, left = fast.unpack_from(payload)
                counts(stamp, right, left)
            elif key == status and (state := known.get((len(payload), bytes(payload)))) is not None:
                count_status(state)
            else:
                self.feed(message_of(frame))

    def _counts(self, ts: float, right: int, left: int) -> None:
        """An encoder frame's counts at its time ``ts``: order and gap checks, decimation."""
        if ts < self._last_enc_ts:
            self.out_of_order += 1
            return
        if ts - self._last_enc_ts > self._gap_s:
            self._gap(ts - self._last_enc_ts)
        self._last_enc_ts = ts
        sample = self._push(ts - self._t0, right, left)
        if sample is not None:
            self._keep(sample)

    def _first_or_raw(self, msg: can.Message) -> None:
        if self._writer is None:
            self._begin(msg.timestamp)
            self._extra = self.raw
        if self.raw:
            self._write_raw(msg)

    def _slow_counts(self, msg: can.Message) -> tuple[int, int] | None:
        """Counts through cantools (another layout, or a frame too short for struct)."""
        try:
            return self.codec.decode_counts(msg)
        except FrameError as exc:
            self._bad("a remote encoder frame" if msg.is_remote_frame else str(exc))
            return None

    def _gap(self, interval: float) -> None:
        """An encoder interval while the period is learnt, or a gap after (frames lost)."""
        if not math.isfinite(interval):  # the first encoder frame
            return
        if self._period > 0.0:
            self.lost_frames += max(round(interval / self._period) - 1, 0)
            return
        self._intervals.append(interval)
        if len(self._intervals) < PERIOD_FRAMES:
            return
        period = sorted(self._intervals)[PERIOD_FRAMES // 2]
        if not period > 0.0:  # timestamps too coarse to tell a gap: do not count
            self._gap_s = math.inf
            return
        self._period, self._gap_s = period, GAP_PERIODS * period
        for earlier in self._intervals:
            if earlier > self._gap_s:
                self.lost_frames += max(round(earlier / period) - 1, 0)
        self._intervals.clear()

    def _other(self, msg: can.Message) -> None:
        if msg.is_error_frame:
            self.error_frames += 1
            if (msg.arbitration_id & _CAN_ERR_CRTL and len(msg.data) > 1
                    and msg.data[1] & _CAN_ERR_CRTL_OVERFLOW):
                self.overruns += 1
        elif (msg.arbitration_id, msg.is_extended_id) == self._status_key:
            self._status(msg)
        else:
            self.other_frames += 1

    def _status(self, msg: can.Message) -> None:
        key = (msg.dlc, bytes(msg.data))  # all a status decode depends on, once the id matched
        state = self._status_states.get(key)
        if state is None:
            try:
                state = self.codec.decode_status(msg).state
            except FrameError as exc:
                self._bad(str(exc))
                return
            if len(self._status_states) < _STATUS_MEMO:
                self._status_states[key] = state
        self._count_status(state)

    def _count_status(self, state: int) -> None:
        self.last_status = state
        self.status_frames += 1

    def _bad(self, problem: str) -> None:
        self.malformed += 1
        self.last_problem = problem

    # -- writing ---------------------------------------------------------------------------

    def _begin(self, ts: float) -> None:
        """Open the writer at the first frame; its time is the recording's t = 0."""
        self._t0 = self._first_ts = ts
        self._open(round(ts * 1e9) if math.isfinite(ts) and ts > _EPOCH_MIN else None)

    def _open(self, start_ns: int | None) -> None:
        self._writer = self._guard(lambda: RecordingWriter(
            self.path, self.meta, start_time_ns=start_ns, live=self.live,
            overwrite=self.overwrite))

    def _write_raw(self, msg: can.Message) -> None:
        writer = self._writer
        assert writer is not None
        try:
            writer.add_raw(msg, msg.timestamp - self._t0)  # the encoders' time base
        except BadInputError as exc:
            self.failure = exc
            raise
        self.raw_frames += 1
        self._written += 1

    def _keep(self, sample: EncoderSample) -> None:
        prev = self._prev
        if prev is not None:
            self._distance_counts += abs(sample.n_right - prev.n_right
                                         + sample.n_left - prev.n_left)
        self._prev = sample
        self._last_ts = sample.t + self._t0
        writer = self._writer
        assert writer is not None
        try:
            writer.add(sample)
        except BadInputError as exc:  # as _guard does, without a closure per sample
            self.failure = exc
            raise
        self._written += 1

    def _guard(self, action: Callable[[], Any]) -> Any:
        """Run a write; a write error fails the recorder and propagates."""
        try:
            return action()
        except BadInputError as exc:
            self.failure = exc
            raise

    def poll(self) -> None:
        """Flush what was written since the last flush, once a second (call it often)."""
        now = self._clock()
        if now < self._due:
            return
        self._due = now + self._interval
        if self._writer is not None and self._written != self._flushed:
            self._flushed = self._written
            self._guard(self._writer.flush)

    # -- results ---------------------------------------------------------------------------

    @property
    def frames(self) -> int:
        """Frames fed so far: each is counted in exactly one of the categories."""
        return (self._decimator.pushed + self.malformed + self.out_of_order
                + self.error_frames + self.status_frames + self.other_frames)

    @property
    def encoder_frames(self) -> int:
        """Encoder frames decoded so far (cheap: the live loops watch it)."""
        return self._decimator.pushed

    @property
    def elapsed(self) -> float:
        """Time from the first frame to the last encoder frame used, s."""
        last = max(self._last_enc_ts, self._last_ts)
        return max(0.0, last - self._first_ts) if math.isfinite(last) else 0.0

    @property
    def stats(self) -> RecordStats:
        """A snapshot of the counters."""
        geometry = self.config.geometry
        return RecordStats(
            frames=self.frames, encoder_frames=self._decimator.pushed,
            status_frames=self.status_frames, other_frames=self.other_frames,
            error_frames=self.error_frames, malformed=self.malformed,
            out_of_order=self.out_of_order, samples=self._decimator.kept,
            stops=self._decimator.stops, raw_frames=self.raw_frames,
            distance=self._distance_counts * geometry.wheel_radius
            / (2.0 * geometry.counts_per_rad),
            elapsed=self.elapsed, lost_frames=self.lost_frames, overruns=self.overruns,
            encoder_period=self._period,
        )

    def update_meta(self, meta: Mapping[str, Any]) -> None:
        """More metadata, written into the recording when it closes."""
        self._late_meta.update(meta)

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has run."""
        return self._closed

    def close(self, end: str = END_STREAM) -> RecordStats:
        """Store the last sample and the stats, finish the file; idempotent.

        ``end`` (why the recording ended) goes into the metadata. After a write error the
        file is finished as far as it can be and the original error is kept in
        :attr:`failure`; otherwise a write error here raises :class:`BadInputError`.
        """
        if self._closed:
            return self.stats
        self._closed = True
        if self.failure is not None:
            self._abandon()
            return self.stats
        try:
            self._finish(end)
        except BadInputError as exc:
            self.failure = exc
            self._abandon()
            raise
        return self.stats

    def _finish(self, end: str) -> None:
        if self._writer is None:
            self._open(None)  # no frame came: a complete recording without samples
        writer = self._writer
        assert writer is not None
        last = self._decimator.finish()
        if last is not None:
            self._keep(last)
        rest = self._decimator.last_reading
        at_rest = {} if rest is None else {REST_COUNTS: [rest[1], rest[2]]}
        writer.update_meta({**self._late_meta, **at_rest, "stats": self.stats.to_dict(),
                            "end": end})
        _add_foxglove_path(writer, self.config)
        writer.close()

    def _abandon(self) -> None:
        """After a write error: release the file (a live one keeps what reached the disk)."""
        if self._writer is not None:
            with contextlib.suppress(BadInputError, OSError, ValueError):
                if self.live:
                    self._writer.close()
                else:
                    self._writer.discard()

    def discard(self) -> None:
        """Give the recording up (a bad capture, a bad script): an atomic one leaves the
        old file or none; a live one is finished as far as it can be. Idempotent."""
        if self._closed:
            return
        self._closed = True
        if self._writer is not None and not self.live:
            self._writer.discard()
            return
        self._abandon()

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc is None:
            self.close()
        elif self.live:
            with contextlib.suppress(BadInputError):
                self.close("error")
        else:
            self.discard()


def _add_foxglove_path(writer: RecordingWriter, config: SiriusConfig) -> None:
    """The recorded path and its stops in Foxglove's schemas, as run logs carry them; none
    for a recording with no path (fewer than two samples, wheels that never moved). The
    path model is built once, from the columns the writer keeps for its samples block."""
    try:
        model = build_path(writer.columns(), config.geometry, source=str(writer.path))
    except BadInputError:
        return
    writer.add_path(foxglove.path_pose_array(model), foxglove.stop_poses(model))


# --------------------------------------------------------------------------- the loops


@dataclass(frozen=True)
class LoopHooks:
    """What a recording loop reports and obeys while it runs (all optional).

    Attributes
    ----------
    should_stop
        Polled several times a second; True ends the loop (``"stopped"``).
    on_status
        Called with a :class:`RecordStats` snapshot every ``status_interval`` seconds
        (wall clock).
    on_warning
        Called with a one-line warning (no encoder frame for 2 s, first malformed frame,
        first error frame).
    status_interval
        Seconds between status calls.
    quiet_warning
        Seconds without an encoder frame on a live bus before the warning.
    clock
        Monotonic wall clock, s.
    """

    should_stop: Callable[[], bool] = _never
    on_status: Callable[[RecordStats], None] | None = None
    on_warning: Callable[[str], None] | None = None
    status_interval: float = 0.25
    quiet_warning: float = NO_ENCODER_WARNING_S
    clock: Callable[[], float] = time.monotonic


_NO_HOOKS: Final = LoopHooks()


class _Housekeeper:
    """Status calls, flush polling and warnings of one loop, run between batches."""

    def __init__(self, recorder: Recorder, hooks: LoopHooks) -> None:
        self.recorder, self.hooks = recorder, hooks
        now = hooks.clock()
        self._next_status = now
        self._encoders = recorder.encoder_frames
        self._quiet_since = now
        self._quiet_warned = False
        self._malformed = self._errors = self._lost = 0
        self._next_loss_warning = now

    def __call__(self, live: bool) -> bool:
        """One pass; True when the loop should stop."""
        rec, hooks = self.recorder, self.hooks
        rec.poll()
        now = hooks.clock()
        if hooks.on_warning is not None:
            self._warn(now, live, hooks.on_warning)
        if hooks.on_status is not None and now >= self._next_status:
            self._next_status = now + hooks.status_interval
            hooks.on_status(rec.stats)
        return hooks.should_stop()

    def _warn(self, now: float, live: bool, warn: Callable[[str], None]) -> None:
        rec = self.recorder
        if rec.encoder_frames != self._encoders:
            self._encoders, self._quiet_since, self._quiet_warned = rec.encoder_frames, now, False
        elif (live and not self._quiet_warned
              and now - self._quiet_since >= self.hooks.quiet_warning):
            self._quiet_warned = True
            warn(_quiet_message(rec, now - self._quiet_since))
        if rec.malformed and not self._malformed:
            warn(f"malformed frame(s), counted and skipped: {rec.last_problem}")
        if rec.error_frames and not self._errors:
            warn("CAN error frames on the bus (counted; see the summary)")
        self._malformed, self._errors = rec.malformed, rec.error_frames
        self._warn_losses(now, warn)

    def _warn_losses(self, now: float, warn: Callable[[str], None]) -> None:
        """Warn when frames are lost: at the first loss, then at most every 10 s."""
        rec = self.recorder
        lost = rec.lost_frames + rec.overruns
        if lost == self._lost or now < self._next_loss_warning:
            return
        self._lost, self._next_loss_warning = lost, now + LOSS_WARNING_S
        warn(loss_text(rec.lost_frames, rec.overruns, rec.encoder_frames) + " so far")


LOSS_WARNING_S: Final = 10.0
"""Seconds between two lost-frame warnings while frames keep being lost."""


def loss_text(lost: int, overruns: int, encoder_frames: int) -> str:
    """``"N encoder frames lost (P %)[, M receive overruns]"`` — warnings and the summary."""
    parts = []
    if lost:
        share = 100.0 * lost / max(lost + encoder_frames, 1)
        parts.append(f"{lost} encoder frame(s) lost ({share:.2g} % of the stream)")
    if overruns:
        parts.append(f"{overruns} receive overrun(s) reported by the interface")
    return "; ".join(parts)


def _quiet_message(rec: Recorder, quiet: float) -> str:
    codec = rec.codec
    what = (f"{rec.frames} frame(s) of other ids so far" if rec.frames else "no frame at all")
    return (f"no encoder frame ({codec.layout.encoder_message}, 0x{codec.encoder_id:X}) for "
            f"{quiet:.0f} s — {what}; is the chair on, the bus and DBC right?")


def record_frames(
    frames: Iterable[can.Message] | Iterable[Fields | can.Message],
    recorder: Recorder,
    *,
    duration: float | None = None,
    hooks: LoopHooks = _NO_HOOKS,
    batch: int = _STREAM_BATCH,
    feed_many: Callable[[list[Any]], None] | None = None,
) -> str:
    """Feed a finite stream of frames (a log, a simulated drive) to ``recorder``.

    Parameters
    ----------
    frames
        The frames, in order.
    recorder
        Where they go (not closed here).
    duration
        Stop after the frames of this many seconds of stream time (from the first frame).
    hooks
        Stop request and status callbacks, looked at every ``batch`` frames.
    batch
        Frames between two looks: 32 for a stream that may be slow (a real-time chair),
        more for a file, read as fast as it can be.
    feed_many
        What takes each batch of frames: ``recorder.feed`` of each (default), or
        ``recorder.feed_fields`` for the frames of :meth:`CandumpReader.fields`.

    Returns
    -------
    str
        Why it ended: ``"end"`` (no more frames), ``"duration"`` or ``"stopped"``.
    """
    within = _Within(iter(frames), duration) if duration is not None else None
    stream = iter(within) if within is not None else iter(frames)
    house = _Housekeeper(recorder, hooks)
    feed = recorder.feed
    while True:
        frames_now = list(itertools.islice(stream, batch))
        if feed_many is not None:
            feed_many(frames_now)
        else:
            for msg in frames_now:
                feed(msg)
        if len(frames_now) < batch:
            house(live=False)
            return END_DURATION if within is not None and within.cut else END_STREAM
        if house(live=False):
            return END_STOPPED


class _Within:
    """Frames until ``duration`` seconds after the first; remembers whether it cut."""

    def __init__(self, stream: Iterator[Any], duration: float) -> None:
        self.stream, self.duration, self.cut = stream, duration, False

    def __iter__(self) -> Iterator[Any]:
        first = next(self.stream, None)
        if first is None:
            return
        yield first
        end = _stamp(first) + self.duration
        for msg in self.stream:
            if _stamp(msg) > end:
                self.cut = True
                return
            yield msg


def _stamp(frame: Fields | can.Message) -> float:
    """A frame's timestamp, s: a ``can.Message``'s, or the first of its :data:`Fields`."""
    return frame[0] if isinstance(frame, tuple) else frame.timestamp


def record_bus(
    bus: can.BusABC,
    recorder: Recorder,
    *,
    duration: float | None = None,
    hooks: LoopHooks = _NO_HOOKS,
    poll: float = _POLL_S,
) -> str:
    """Record from a live bus until stopped or for ``duration`` wall-clock seconds.

    Frames waiting on the bus are drained in batches of up to 256 without blocking;
    between batches the recorder flushes (once a second), the hooks are called, and a
    warning is given when no encoder frame came for 2 s.

    Parameters
    ----------
    bus
        An open python-can bus (its filters already set); not shut down here.
    recorder
        Where the frames go (not closed here).
    duration
        Seconds of wall-clock time to record; None: until ``hooks.should_stop()``.
    hooks
        Stop request, status and warning callbacks.
    poll
        Longest single wait on a quiet bus, s.

    Returns
    -------
    str
        ``"duration"`` or ``"stopped"``.

    Raises
    ------
    BusError
        Reading the bus failed (the recording so far is intact; close it).
    """
    clock = hooks.clock
    end = math.inf if duration is None else clock() + duration
    house = _Housekeeper(recorder, hooks)
    while True:
        left = end - clock()
        if left <= 0.0:
            return END_DURATION
        _drain(bus, recorder.feed, min(poll, left))
        if house(live=True):
            return END_STOPPED


def _drain(bus: can.BusABC, feed: Callable[[can.Message], None], timeout: float) -> None:
    """Wait up to ``timeout`` s for a frame, then feed it and up to 255 more already waiting."""
    recv = bus.recv
    try:
        msg = recv(timeout)
        if msg is None:
            return
        feed(msg)
        for _ in _MORE:
            msg = recv(0.0)
            if msg is None:
                return
            feed(msg)
    except can.CanError as exc:
        raise BusError(f"reading {bus.channel_info} failed: {exc}") from None


# --------------------------------------------------------------------------- logs


def _capture_problem(exc: BaseException) -> str:
    """What a python-can reader's exception says about the capture, in a few words.

    python-can's readers fail on a damaged or foreign file in many ways (``ValueError``,
    ``struct.error``, ``BLFParseError``, ``sqlite3.DatabaseError``, ``gzip.BadGzipFile``,
    ``EOFError``, ``UnicodeDecodeError`` …); each is a problem of the file, never a bug.
    """
    if isinstance(exc, UnicodeDecodeError):
        return f"not a text capture (byte {exc.start} is not UTF-8)"
    if isinstance(exc, gzip.BadGzipFile | zlib.error | EOFError):
        return f"not a complete gzip file ({exc})"
    if isinstance(exc, sqlite3.Error):
        return f"not a python-can SQLite capture ({exc})"
    if isinstance(exc, struct.error):
        return f"too short or damaged ({exc})"
    text = str(exc) or type(exc).__name__
    return text if isinstance(exc, BLFParseError | ValueError) else f"{type(exc).__name__}: {text}"


def _log_frames(reader: Iterable[_F], path: Path) -> Iterator[_F]:
    """The reader's frames; any reader failure becomes a FileFormatError naming the file."""
    count = 0
    try:  # around the loop, not each frame: the consumer's errors never come in here
        for count, msg in enumerate(reader, 1):  # noqa: B007  (count names the bad frame)
            yield msg
    except SiriusError:
        raise
    except Exception as exc:  # a third-party parser on a bad file: the file's problem
        raise FileFormatError(
            path, f"cannot read frame {count + 1} of the capture: "
            f"{_capture_problem(exc)}") from None


def _dated(path: Path) -> dict[str, Any]:
    """Reader options that keep a capture's own start time where python-can drops it.

    BLF, TRC, candump ``.log`` and SQLite give epoch timestamps already; an ASC capture's
    timestamps are relative unless asked, its date is in the ``Begin Triggerblock`` line.
    """
    return {"relative_timestamp": False} if ".asc" in path.suffixes[-2:] else {}


def open_log(path: str | Path) -> can.io.generic.MessageReader:
    """``can.LogReader`` of a capture; :class:`FileFormatError` for a missing, unknown or
    unreadable file (python-can may read the header at once: a bad one fails here)."""
    path = Path(path)
    if not path.is_file():
        raise FileFormatError(path, "no such capture file" if not path.exists()
                              else "not a regular file")
    try:
        if path.suffix.lower() == ".log":  # candump: python-can's frames, read faster
            return CandumpReader(path)
        return can.LogReader(path, **_dated(path))
    except SiriusError:
        raise
    except NotImplementedError as exc:  # e.g. .mf4 without the asammdf package
        raise FileFormatError(path, f"python-can cannot read this format here: {exc}") from None
    except ValueError as exc:
        if "unknown log format" in str(exc).lower():
            raise FileFormatError(path, f"{exc} (python-can reads {_FORMATS})") from None
        raise FileFormatError(path, f"not a readable capture: {_capture_problem(exc)}") from None
    except OSError as exc:
        if isinstance(exc, gzip.BadGzipFile):
            raise FileFormatError(path, f"not a readable capture: {_capture_problem(exc)}"
                                  ) from None
        raise FileFormatError(path, f"cannot read: {exc.strerror or exc}") from None
    except Exception as exc:  # a parser that reads the header at once
        raise FileFormatError(path, f"not a readable capture: {_capture_problem(exc)}") from None


_FORMATS: Final = ".asc, .blf, .csv, .db, .log, .trc, .mf4 (with asammdf), .mcap, and their .gz"


def record_log(
    path: str | Path,
    recorder: Recorder,
    *,
    duration: float | None = None,
    hooks: LoopHooks = _NO_HOOKS,
    reader: can.io.generic.MessageReader | None = None,
) -> str:
    """Record from a bus capture in any format python-can reads (``can.LogReader``).

    The frames go through the recorder exactly as from a live bus (the chair's ids are
    picked out in software, since a capture is not filtered at a bus). ``reader``: the
    capture already opened with :func:`open_log` (so a bad capture fails before the
    recording is created); it is closed here. Returns as :func:`record_frames`.

    Raises
    ------
    FileFormatError
        The capture is missing, of an unknown format, or cannot be parsed.
    """
    path = Path(path)
    with reader if reader is not None else open_log(path) as frames:
        if isinstance(frames, CandumpReader) and not recorder.raw:  # no can.Message a frame
            return record_frames(_log_frames(frames.fields(), path), recorder,
                                 duration=duration, hooks=hooks, batch=_BATCH,
                                 feed_many=recorder.feed_fields)
        return record_frames(_log_frames(frames, path), recorder, duration=duration,
                             hooks=hooks, batch=_BATCH)


# --------------------------------------------------------------------------- simulated chair


@dataclass(frozen=True)
class SimRecording:
    """What :func:`record_sim` did: why it ended, the commands, and the true end pose."""

    end: str
    series: CommandSeries
    truth: TruthPose


def record_sim(
    script: DriveScript | CommandSeries,
    recorder: Recorder,
    *,
    bus: SimChairBus | None = None,
    settle: float = _SETTLE_S,
    duration: float | None = None,
    hooks: LoopHooks = _NO_HOOKS,
    on_frame: Callable[[can.Message], None] | None = None,
    **bus_kwargs: object,
) -> SimRecording:
    """Drive the in-process simulated chair with a script, in simulated time, and record it.

    Parameters
    ----------
    script
        A parsed drive script (turned into commands with the chair's geometry) or commands.
    recorder
        Where the chair's frames go (not closed here).
    bus
        The chair; when None a :class:`SimChairBus` is made from ``bus_kwargs`` (``seed``,
        ``slip``, ``geometry``, ``layout``, ``receive_own_messages`` …) and shut down after.
    settle
        Seconds of zero commands after the script, while the chair comes to rest.
    duration
        Stop after this many simulated seconds.
    hooks
        Stop request and status callbacks.
    on_frame
        Called with each frame after the recorder took it (the chair's true pose is then
        that of the frame's time: tests compare the path with it).
    """
    chair = SimChairBus(**bus_kwargs) if bus is None else bus
    try:
        series = script if isinstance(script, CommandSeries) else script_commands(
            script, chair.chair.geometry)
        frames: Iterable[can.Message] = drive_frames(chair, series, chair.node.codec, settle)
        if on_frame is not None:
            frames = _tap(frames, on_frame)
        end = record_frames(frames, recorder, duration=duration, hooks=hooks)
        truth = chair.truth()
        # where the chair truly stands: a simulated replay starts it there (trial.true_end)
        recorder.update_meta({SIM_END_POSE: [truth.x, truth.y, truth.phi]})
        return SimRecording(end, series, truth)
    finally:
        if bus is None:
            chair.shutdown()


def _tap(frames: Iterable[can.Message], see: Callable[[can.Message], None],
         ) -> Iterator[can.Message]:
    for msg in frames:
        yield msg
        see(msg)


__all__ = [
    "END_DURATION",
    "END_STOPPED",
    "END_STREAM",
    "NO_ENCODER_WARNING_S",
    "LoopHooks",
    "RecordStats",
    "Recorder",
    "SimRecording",
    "loss_text",
    "open_log",
    "record_bus",
    "record_frames",
    "record_log",
    "record_sim",
    "recording_meta",
]
