"""``sirius record -o path.mcap``: a drive, from a CAN bus, a capture or the simulated chair.

Where the frames come from (one source):

live bus
    ``-i IFACE -c CHANNEL [--bitrate N]``, else python-can's own configuration
    (``~/.canrc``, ``CAN_INTERFACE``/``CAN_CHANNEL``). The bus is filtered (python-can
    filters) to the chair's encoder and status frames; with ``--raw`` it is not filtered, so
    ``/can/raw`` holds every frame on the bus (the commands too) and the recording doubles
    as a full capture that ``can.player`` replays. Records until Ctrl-C, SIGTERM or
    ``--duration`` (wall-clock seconds); warns when no encoder frame came for 2 s.
``--from-log FILE``
    A capture in any format python-can reads (ASC, BLF, candump ``.log``, CSV, TRC, SQLite,
    ``.mcap``); the chair's frames are picked out in software. ``--duration``: the first
    seconds of the capture.
``--script S``
    With no bus (no ``-i`` and no python-can configuration) or with ``-i sirius_sim``: the
    in-process simulated chair, driven by the drive script S in simulated time (much faster
    than real time, no bus, no root) — the demo. S is a script file or the name of a
    script shipped with sirius (``corridor``, ``bathroom``). ``-i sirius_sim`` without
    ``--script`` drives the shipped ``corridor`` script; with no bus at all and no
    ``--script`` the command refuses rather than invent a drive. ``--duration``: simulated
    seconds.

While it runs, a live status line (on a terminal) shows frames seen, samples kept,
distance driven, stops and elapsed time; a summary line follows at the end.

Exit codes
    0: the recording ended normally and the file is finalised — at the end of the capture or
    script, after ``--duration``, or, on a live bus recorded without ``--duration``, by
    Ctrl-C or SIGTERM: that is how a recorder is stopped (as ``candump`` and ``can.logger``,
    which exit 0), so ``sirius record ... ; sirius check path.mcap`` scripts work.
    130: interrupted before its planned end — Ctrl-C/SIGTERM during a ``--duration``
    recording, a capture or a script; the file is still finalised with what came before.
    2: bad options, configuration, DBC, capture or script; a capture without a single
    encoder frame of the chair; an output that is one of the inputs; a live output that
    exists (without ``--overwrite``); a bus that cannot be opened or fails while in use; an
    output file that cannot be written (a full disk): one-line error. A recording from a
    capture or a script is atomic: on an error the old ``-o`` file stays (or none appears).
    A live recording (a bus, the simulated chair in real time) is written in place and
    keeps what was written before (a killed or failed recorder's file reads back as
    recovered). The file is finished with signals held: a second Ctrl-C cannot cut it.

Lost frames (gaps in the encoder stream, interface overruns) are warned about while
recording and counted in the summary and the recording's ``stats`` metadata.
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import FrameType
from typing import Annotated, Any

import can
import can.util
import typer

from sirius_cli.bus import open_bus, python_can_config, signals_held
from sirius_cli.commands.options import BusKwargs, parse_bus_kwargs
from sirius_cli.commands.rendering import live_line
from sirius_cli.config import SiriusConfig, config_file, load_config
from sirius_cli.errors import EXIT_INTERRUPTED, BadInputError, FileFormatError, SiriusError
from sirius_cli.outputs import probe, refuse_inputs
from sirius_cli.recorder import (
    END_DURATION,
    END_STOPPED,
    LoopHooks,
    Recorder,
    RecordStats,
    SimRecording,
    loss_text,
    open_log,
    record_bus,
    record_log,
    record_sim,
)
from sirius_cli.streams import output_path
from sirius_drivers.chair import ChairParams
from sirius_drivers.codec import ChairCodec
from sirius_drivers.script import DriveScript, load_script, sample_script, sample_scripts
from sirius_drivers.simbus import INTERFACE_NAME, SimChairBus

MAX_DURATION_S = 7 * 24 * 3600.0
"""Longest ``--duration``, s: a week (a longer number is a typo)."""
DEFAULT_SCRIPT = "corridor"
"""The shipped drive script ``-i sirius_sim`` drives when no ``--script`` is given."""


# --------------------------------------------------------------------------- signals


class _Stopper:
    """SIGINT and SIGTERM ask the loop to stop (a flag); a second SIGINT raises at once."""

    def __init__(self) -> None:
        self.signal: str | None = None
        self._previous: dict[int, Any] = {}

    def __call__(self) -> bool:
        return self.signal is not None

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.signal is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.signal = signal.Signals(signum).name

    @contextmanager
    def installed(self) -> Iterator[_Stopper]:
        """Install the handlers for the block (main thread only; elsewhere no handlers)."""
        try:
            for wanted in (signal.SIGINT, signal.SIGTERM):
                self._previous[wanted] = signal.signal(wanted, self._handle)
        except ValueError:  # not the main thread
            pass
        try:
            yield self
        finally:
            for sig, previous in self._previous.items():
                signal.signal(sig, previous)


# --------------------------------------------------------------------------- sources


@dataclass(frozen=True)
class _Source:
    """Where the frames come from: ``kind`` is "bus", "log" or "sim"."""

    kind: str
    interface: str | None = None
    channel: str | None = None
    bitrate: int | None = None
    log: Path | None = None
    script: str | None = None
    bus_kwargs: Mapping[str, object] = field(default_factory=dict)


def _configured_interface() -> str | None:
    interface = python_can_config().get("interface")
    return str(interface) if interface else None


def choose_source(interface: str | None, channel: str | None, bitrate: int | None,
                  from_log: Path | None, script: str | None) -> _Source:
    """Decide the source from the options and python-can's configuration (module docstring).

    Raises
    ------
    BadInputError
        Options that contradict each other, or no source at all.
    """
    if from_log is not None:
        if interface or channel or script:
            raise BadInputError("--from-log reads a capture: give no -i/-c/--script with it")
        return _Source("log", log=from_log)
    effective = interface or _configured_interface()
    if effective == INTERFACE_NAME or (effective is None and script is not None):
        return _Source("sim", INTERFACE_NAME, channel or "sim", bitrate,
                       script=script or DEFAULT_SCRIPT)
    if script is not None:
        raise BadInputError(
            f"--script drives the in-process simulated chair only (no -i, or -i {INTERFACE_NAME});"
            f" to drive a chair on {effective}, run `sirius drive SCRIPT` beside the recorder")
    if effective is None:
        raise BadInputError(
            "no CAN bus: give -i/-c (or configure python-can), --from-log FILE, or --script "
            "to record a drive of the built-in simulated chair")
    return _Source("bus", interface, channel, bitrate)


def resolve_script(name: str) -> DriveScript:
    """A drive script from a file, or a shipped sample by name (``corridor``, ``bathroom``)."""
    path = Path(name)
    if not path.exists() and name in sample_scripts():
        path = sample_script(name)
    elif not path.exists():
        raise BadInputError(f"{name}: no such drive script (shipped samples: "
                            f"{', '.join(sample_scripts())})")
    return load_script(path)


def _bus_meta(source: _Source, bus: can.BusABC) -> dict[str, Any]:
    interface, channel = source.interface, source.channel
    if interface is None or channel is None:  # from python-can's configuration
        found: Mapping[str, Any] = python_can_config()
        interface = interface or found.get("interface")
        channel = channel if channel is not None else found.get("channel")
    return {"interface": interface, "channel": None if channel is None else str(channel),
            "bitrate": source.bitrate, "channel_info": str(bus.channel_info)}


# --------------------------------------------------------------------------- running


@dataclass
class _Outcome:
    end: str
    stats: RecordStats
    sim: SimRecording | None = None
    failure: SiriusError | None = None
    live: bool = False


def _run_bus(source: _Source, settings: SiriusConfig, out: Path, raw: bool,
             duration: float | None, hooks: LoopHooks, overwrite: bool,
             ) -> tuple[Recorder, Callable[[], str]]:
    codec = ChairCodec(settings.can)
    probe(out, live=True, overwrite=overwrite)  # before the bus: an existing file is refused
    bus = open_bus(source.interface, source.channel, source.bitrate,
                   can_filters=None if raw else codec.chair_filters(), **source.bus_kwargs)
    try:
        recorder = Recorder(out, settings, raw=raw, codec=codec, live=True,
                            overwrite=overwrite, meta={
            "source": "bus", "bus": _bus_meta(source, bus),
            "bus_filter": "none (--raw)" if raw else "chair encoder and status frames"})
    except BaseException:
        bus.shutdown()
        raise

    def run() -> str:
        try:
            typer.echo(f"sirius record: recording {bus.channel_info} into {out}; "
                       + ("Ctrl-C or SIGTERM stops" if duration is None
                          else f"for {duration:g} s"))
            return record_bus(bus, recorder, duration=duration, hooks=hooks)
        finally:
            bus.shutdown()

    return recorder, run


def _run_log(source: _Source, settings: SiriusConfig, out: Path, raw: bool,
             duration: float | None, hooks: LoopHooks) -> tuple[Recorder, Callable[[], str]]:
    assert source.log is not None
    log = source.log
    reader = open_log(log)  # a missing or unknown capture fails before the output is made
    try:
        recorder = Recorder(out, settings, raw=raw, meta={
            "source": "log", "source_log": str(log),
            "bus": {"interface": None, "channel": None, "bitrate": None}})
    except BaseException:
        reader.stop()
        raise
    return recorder, lambda: record_log(log, recorder, duration=duration, hooks=hooks,
                                        reader=reader)


def _sim_run(source: _Source, settings: SiriusConfig, out: Path, raw: bool,
             duration: float | None, hooks: LoopHooks, holder: list[SimRecording],
             overwrite: bool) -> tuple[Recorder, Callable[[], str]]:
    assert source.script is not None
    script = resolve_script(source.script)
    bus = open_bus(INTERFACE_NAME, source.channel, source.bitrate,
                   **{"geometry": settings.geometry, "layout": settings.can,
                      "params": ChairParams.from_dynamics(settings.chair),
                      "receive_own_messages": raw, **source.bus_kwargs})
    assert isinstance(bus, SimChairBus)
    live = bus.options.clock == "real"  # a chair in real time: recorded as a live bus is
    try:
        if live:
            probe(out, live=True, overwrite=overwrite)
        recorder = Recorder(out, settings, raw=raw, codec=bus.node.codec, live=live,
                            overwrite=overwrite, meta={
            "source": "sim", "script": script.source,
            "bus": {**_bus_meta(source, bus), "clock": bus.options.clock}})
    except BaseException:
        bus.shutdown()
        raise

    def run() -> str:
        try:
            result = record_sim(script, recorder, bus=bus, duration=duration, hooks=hooks)
        finally:
            bus.shutdown()
        holder.append(result)
        return result.end

    return recorder, run


def _record(source: _Source, settings: SiriusConfig, out: Path, raw: bool,
            duration: float | None, hooks: LoopHooks, overwrite: bool) -> _Outcome:
    """Run the source into a recorder; the file is finished or given up however it ends.

    A live recording is finished whatever stopped it; one from a capture or a script is
    renamed into place only when the run succeeded (or was interrupted: what came before
    is a complete recording), else given up, leaving the old file.
    """
    sims: list[SimRecording] = []
    if source.kind == "bus":
        recorder, run = _run_bus(source, settings, out, raw, duration, hooks, overwrite)
    elif source.kind == "log":
        recorder, run = _run_log(source, settings, out, raw, duration, hooks)
    else:
        recorder, run = _sim_run(source, settings, out, raw, duration, hooks, sims, overwrite)
    end, failure = "error", None
    try:
        end = run()
    except SiriusError as exc:  # a bus, capture or write error: report it after the file
        failure = exc
    except BaseException:  # a second Ctrl-C: a live file is finished, another given up
        with signals_held():
            _give_up(recorder)
        raise
    if failure is None and source.kind == "log" and recorder.encoder_frames == 0:
        failure = _empty_capture(source, recorder)
    with signals_held():  # a second Ctrl-C must not leave a file without its footer
        failure = _close(recorder, end, failure) or failure
    return _Outcome(end, recorder.stats, sims[0] if sims else None, failure, recorder.live)


def _empty_capture(source: _Source, recorder: Recorder) -> FileFormatError:
    codec, frames = recorder.codec, recorder.frames
    what = f"{frames} frame(s) of other ids" if frames else "no CAN frame at all"
    return FileFormatError(
        source.log or "", f"no encoder frame of the chair ({codec.layout.encoder_message}, "
        f"0x{codec.encoder_id:X}) in the capture ({what}); nothing recorded")


def _give_up(recorder: Recorder) -> None:
    if recorder.live:
        with contextlib.suppress(SiriusError):
            recorder.close("error")
    else:
        recorder.discard()


def _close(recorder: Recorder, end: str, failure: SiriusError | None) -> SiriusError | None:
    """Finish the file (or give it up after ``failure``); the write error, if any."""
    if failure is not None and not recorder.live:
        recorder.discard()
        return None
    try:
        recorder.close(end)
    except BadInputError as exc:
        return exc
    failed = recorder.failure
    return failed if isinstance(failed, SiriusError) else None


# --------------------------------------------------------------------------- rendering


def status_line(out: Path, stats: RecordStats) -> str:
    """The live status line: frames seen, samples kept, distance, stops, elapsed."""
    extra = f" │ {stats.malformed} malformed" if stats.malformed else ""
    extra += f" │ {stats.error_frames} error frames" if stats.error_frames else ""
    return (f"● {out.name} │ {stats.frames} frames │ {stats.samples} samples │ "
            f"{stats.distance:.2f} m │ {stats.stops} stops │ {stats.elapsed:.1f} s{extra}")


_WHY = {("end", "log"): "end of the capture", ("end", "sim"): "end of the script",
        (END_DURATION, "bus"): "--duration reached", (END_DURATION, "log"): "--duration reached",
        (END_DURATION, "sim"): "--duration reached", ("error", "bus"): "stopped by the error below",
        ("error", "log"): "stopped by the error below",
        ("error", "sim"): "stopped by the error below"}


def summary(out: Path, source: _Source, outcome: _Outcome, stopped_by: str | None) -> str:
    """The one-line summary printed at the end."""
    s = outcome.stats
    why = f"stopped by {stopped_by}" if outcome.end == END_STOPPED and stopped_by else ""
    why = why or _WHY.get((outcome.end, source.kind), f"ended ({outcome.end})")
    notes = [f"{s.encoder_frames} encoder frames of {s.frames} seen"]
    for count, label in ((s.malformed, "malformed"), (s.error_frames, "error frames"),
                         (s.out_of_order, "out of order"), (s.raw_frames, "raw frames kept")):
        if count:
            notes.append(f"{count} {label}")
    if s.lost_frames or s.overruns:
        notes.append(loss_text(s.lost_frames, s.overruns, s.encoder_frames))
    line = (f"{out}: {s.samples} samples, {s.stops} stops, {s.distance:.2f} m driven in "
            f"{s.elapsed:.1f} s ({'; '.join(notes)}); {why}")
    if outcome.sim is not None:
        pose = outcome.sim.truth
        line += (f"; the simulated chair truly ended at x={pose.x:.4f} m y={pose.y:.4f} m "
                 f"phi={pose.phi:.4f} rad")
    return line


def exit_code(source: _Source, outcome: _Outcome, duration: float | None) -> int:
    """0, or 130 for a recording stopped before its planned end (module docstring)."""
    if outcome.end != END_STOPPED:
        return 0
    return 0 if source.kind == "bus" and duration is None else EXIT_INTERRUPTED


def _warn(text: str) -> None:
    typer.echo(f"sirius record: warning: {text}", err=True)


# --------------------------------------------------------------------------- the command


def command(
    output: Annotated[Path, typer.Option(
        "--output", "-o", help="The recording to write (MCAP); - for standard output.")],
    interface: Annotated[str | None, typer.Option(
        "--interface", "-i", help="python-can interface (default: python-can's config); "
        f"{INTERFACE_NAME}: the in-process simulated chair.")] = None,
    channel: Annotated[str | None, typer.Option(
        "--channel", "-c", help="python-can channel (default: python-can's config).")] = None,
    bitrate: Annotated[int | None, typer.Option("--bitrate", help="Bus bit rate, bit/s.")] = None,
    config: Annotated[Path | None, typer.Option(
        "--config", help="sirius config file (geometry, decimation, CAN layout).")] = None,
    dbc: Annotated[Path | None, typer.Option("--dbc", help="The chair's DBC file.")] = None,
    delta_max: Annotated[int | None, typer.Option(
        "--delta-max", help="Δ_max: keep a pair when ΔN_R² + ΔN_L² ≥ this, counts² "
        "(default 50000).")] = None,
    stop_time: Annotated[float | None, typer.Option(
        "--stop-time", help="Standstill that is labelled a stop, s (default 0.5).")] = None,
    duration: Annotated[float | None, typer.Option(
        "--duration", help="Record this many seconds (bus: wall clock; capture, script: "
        "their own time).")] = None,
    raw: Annotated[bool, typer.Option(
        "--raw", help="Also keep every frame in /can/raw (no bus filter).")] = False,
    from_log: Annotated[Path | None, typer.Option(
        "--from-log", help="Build the recording from a capture python-can reads "
        "(.asc .blf .log .csv .trc .db .mcap).")] = None,
    script: Annotated[str | None, typer.Option(
        "--script", help="Drive script (file, or a shipped sample: corridor, bathroom) for "
        "the in-process simulated chair.")] = None,
    bus_kwargs: BusKwargs = None,
    overwrite: Annotated[bool, typer.Option(
        "--overwrite", help="A live bus recording may replace an existing -o file.")] = False,
) -> None:
    """Record a drive's encoder counts into a recording (Δ_max rule, stop labels)."""
    refuse_inputs([("-o", output)], [
        ("capture", from_log), ("drive script", Path(script) if script else None),
        ("config file", config_file(config)), ("DBC", dbc)])
    if duration is not None and not duration > 0.0:
        raise BadInputError(f"--duration {duration} must be positive")
    if duration is not None and not duration <= MAX_DURATION_S:
        raise BadInputError(f"--duration {duration} s is more than a week ({MAX_DURATION_S:g} s)")
    settings = load_config(config, {"can.dbc": str(dbc) if dbc else None,
                                    "decimation.delta_max": delta_max,
                                    "decimation.stop_time": stop_time})
    source = choose_source(interface, channel, bitrate, from_log, script)
    kwargs = parse_bus_kwargs(bus_kwargs)
    if kwargs and source.kind == "log":
        raise BadInputError("--bus-kwargs opens a bus: --from-log reads a capture instead")
    source = replace(source, bus_kwargs=kwargs)
    stopper = _Stopper()
    with output_path(output, ".mcap") as target:
        with stopper.installed(), live_line() as update:
            hooks = LoopHooks(should_stop=stopper, on_warning=_warn,
                              on_status=lambda stats: update(status_line(output, stats)))
            outcome = _record(source, settings, target, raw, duration, hooks,
                              overwrite)
        _report(output, source, outcome, stopper.signal)
    code = exit_code(source, outcome, duration)
    if code:
        raise typer.Exit(code)


def _report(output: Path, source: _Source, outcome: _Outcome, signal_name: str | None) -> None:
    """The summary and warnings; the recorder's failure, raised."""
    if outcome.failure is not None:
        if outcome.stats.frames and outcome.live:  # the live file keeps them
            typer.echo(summary(output, source, outcome, None))
        raise outcome.failure
    typer.echo(summary(output, source, outcome, _signal_name(signal_name)))
    if outcome.stats.samples < 2:
        _warn("fewer than two samples: no path to check or replay (did the chair move?)")


def _signal_name(name: str | None) -> str | None:
    return {"SIGINT": "Ctrl-C (SIGINT)"}.get(name or "", name)
