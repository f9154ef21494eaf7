"""``sirius replay path.mcap``: drive the chair back along a recording, in reverse.

With no bus given and no python-can configuration, the replay runs against the in-process
simulated chair (``sirius_sim``) placed at the recording's end pose (plus
``--initial-error``), in simulated time unless ``--realtime``. Any python-can bus works:
``-i socketcan -c vcan0`` with ``sirius sim`` running is the bench case.

The path must pass ``sirius check`` first; ``--force`` replays one that does not.

Exit codes: 0 the chair reached the start of the recording; 1 the safety supervisor
aborted the replay (the reason is printed); 2 bad input (file, options, a path that fails
the check, a bus that cannot be opened, an output that is an input, a run log that cannot
be written — the replay then aborts, and the old file stays); 130 interrupted by Ctrl-C or
SIGTERM. In every case the last frame sent is a zero wheel-speed command.

The run log is written off the control path, by a writer process (:mod:`sirius_cli.sink`),
atomically, and finished with signals held; the loop runs without garbage-collector pauses
and, with ``--rt-priority N`` on a bus, under ``SCHED_FIFO`` with its memory locked where
permitted (:mod:`sirius_cli.realtime`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any

import can
import typer

from sirius_cli import foxglove
from sirius_cli.bus import open_bus, python_can_configured, signals_held, sigterm_interrupts
from sirius_cli.commands.options import BusKwargs, parse_bus_kwargs
from sirius_cli.config import ChairDynamics, Gains, SiriusConfig, config_file, load_config
from sirius_cli.control import PathFollower
from sirius_cli.engine import ABORTED, COMPLETED, Recovery
from sirius_cli.errors import EXIT_INTERRUPTED, BadInputError, ViolationError
from sirius_cli.logs import Recording, RunLogWriter, file_sha256
from sirius_cli.outputs import refuse_inputs
from sirius_cli.path import PathModel
from sirius_cli.realtime import FIFO_PRIORITIES, fifo_scheduling, no_gc_pauses
from sirius_cli.records import TruthPose
from sirius_cli.replay import ReplayOutcome, ReplaySink, run_replay
from sirius_cli.sink import ProcessSink
from sirius_cli.streams import output_path
from sirius_cli.trial import TrialPlan, load_path, plan_trial, refuse_failing
from sirius_drivers.chair import ChairParams
from sirius_drivers.codec import ChairCodec
from sirius_drivers.simbus import INTERFACE_NAME, SimChairBus

Pose = tuple[float, float, float]


def _gain(flag: str, text: str, name: str) -> Any:
    """A gain option; ``--help`` shows the configuration's default."""
    return typer.Option(flag, help=text, show_default=str(getattr(Gains(), name)))


@dataclass(frozen=True)
class ReplayRequest:
    """Everything one replay needs, as parsed from the command line."""

    recording: Path
    output: Path
    config: SiriusConfig
    interface: str | None = None
    channel: str | None = None
    bitrate: int | None = None
    realtime: bool = False
    initial_error: Pose = (0.0, 0.0, 0.0)
    force: bool = False
    seed: int | None = None
    accept_truncated: bool = False
    """Replay a truncated recording on a real bus too (the chair drove on after it ended)."""
    chair: ChairParams | None = None
    """The in-process simulated chair's parameters (motor lag, slip, faults); ``None``: the
    configuration's ``[chair]`` (so a configured chair and its simulation agree)."""
    bus_kwargs: Mapping[str, object] = field(default_factory=dict)
    """More keyword arguments for the python-can bus (``--bus-kwargs``); they win."""
    rt_priority: int | None = None
    """``SCHED_FIFO`` priority of the control loop on a bus (None: normal scheduling)."""


@dataclass(frozen=True)
class ReplayReport:
    """The outcome plus what the summary shows."""

    outcome: ReplayOutcome
    output: Path
    pieces: int
    distance_to_start: float
    recovered_file: bool
    simulated: bool
    recovery_note: str = ""
    notes: tuple[str, ...] = ()
    log_failure: BadInputError | None = None
    """Why the run log could not be written (it was then given up), or None."""


def _interface(request: ReplayRequest) -> str | None:
    """The python-can interface: the in-process simulated chair when no bus is named."""
    if request.interface is None and request.channel is None and not python_can_configured():
        return INTERFACE_NAME
    return request.interface


def _open(request: ReplayRequest, plan: TrialPlan) -> tuple[can.BusABC, bool]:
    """The bus to replay on, and whether it is the in-process simulated chair."""
    interface = _interface(request)
    extra: dict[str, Any] = {}
    if interface == INTERFACE_NAME:
        chair = plan.chair  # the chair a batch trial builds too (sirius_cli.trial.plan_trial)
        extra = {
            "pose": ",".join(repr(v) for v in chair.pose),
            "clock": "real" if request.realtime else "sim",
            "geometry": chair.geometry,
            "layout": chair.layout,
            "seed": chair.seed,
            "params": chair.params,
        }
    bus = open_bus(interface, request.channel or ("sim" if extra else None), request.bitrate,
                   **{**extra, **request.bus_kwargs})
    return bus, isinstance(bus, SimChairBus)


def _meta(request: ReplayRequest) -> dict[str, Any]:
    return {
        "source_recording": str(request.recording),
        "source_sha256": file_sha256(request.recording),
        "settings": request.config.to_dict(),
        "initial_error": list(request.initial_error),
        "bus": {"interface": request.interface, "channel": request.channel},
        "forced": request.force,
    }


def replay(request: ReplayRequest) -> ReplayReport:
    """Read, check, and replay a recording; write the run log. Prints nothing."""
    loaded = load_path(request.recording, request.config)
    recording, config, model = loaded.recording, loaded.config, loaded.model
    request = replace(request, config=config)
    report = refuse_failing(model, config, str(request.recording), request.force)
    plan = plan_trial(model, config, PathFollower(config.gains), request.initial_error,
                      request.chair, request.seed, loaded.true_end, report.tubes, loaded.rest)
    codec = ChairCodec(config.can)
    on_sim = _interface(request) == INTERFACE_NAME  # the in-process chair
    # Before the bus: no frame waits while the path is written, and the writer process is
    # forked before the bus exists (it holds no copy of it).
    sink = ProcessSink(_run_log(request, model), realtime=not on_sim or request.realtime)
    outcome, note, simulated = _logged_run(request, recording, plan, codec, sink,
                                           None if on_sim else request.rt_priority)
    with signals_held():  # a second Ctrl-C never leaves the run log without its footer
        failure = sink.close(outcome.outcome, outcome.reason)
    x, y, _ = outcome.rest_truth or outcome.pose  # the true pose where the chair is simulated
    x0, y0, _ = model.start_pose
    notes = tuple(n for n in (note, _table_note(config, simulated)) if n)
    return ReplayReport(outcome, request.output, len(model.pieces), math.hypot(x - x0, y - y0),
                        recording.recovered, simulated, recording.recovery_note, notes, failure)


def _table_note(config: SiriusConfig, simulated: bool) -> str | None:
    """A reminder on a real bus whose ``[chair]`` table is still sirius's own default."""
    if simulated or config.chair != ChairDynamics():
        return None
    return ("the [chair] table is sirius's default, not this chair's: run `sirius identify` "
            "and recover with its table (the default one comes to rest further from the start:"
            " README, 'Chairs drawn at random')")


def _run_log(request: ReplayRequest, model: PathModel) -> RunLogWriter:
    """The run log, opened, with the recorded path in it."""
    writer = RunLogWriter(request.output, _meta(request))
    try:
        writer.add_path(foxglove.path_poses(model), foxglove.stop_poses(model))
    except BaseException:
        writer.discard()
        raise
    return writer


def _logged_run(request: ReplayRequest, recording: Recording, plan: TrialPlan,
                codec: ChairCodec, sink: ProcessSink, priority: int | None
                ) -> tuple[ReplayOutcome, str, bool]:
    """Open the bus and replay, without garbage-collector pauses and, when asked, under
    ``SCHED_FIFO`` with memory locked — both set up before the bus is opened, so that no
    frame waits for them; the outcome, the scheduling note, and whether the chair is the
    in-process one. The sink is discarded unless an outcome came."""
    outcome: ReplayOutcome | None = None
    try:
        with fifo_scheduling(priority) as note, no_gc_pauses():
            bus, simulated = _open(request, plan)
            try:
                _refuse_on_a_bus(request, recording, simulated)
                with sigterm_interrupts():
                    outcome = _run(bus, codec, plan.recovery, plan.start, sink)
            finally:
                bus.shutdown()
    finally:
        with signals_held():
            if outcome is None:
                sink.discard()
    return outcome, note, simulated


def _refuse_on_a_bus(request: ReplayRequest, recording: Recording, simulated: bool) -> None:
    """What may be replayed on the simulated chair only."""
    if simulated:
        return
    if any(request.initial_error):  # odometry would start off a pose the real chair is not at
        raise BadInputError("--initial-error places the simulated chair off the path; on a "
                            "real bus the chair is where it is: leave it out")
    if recording.recovered and not request.accept_truncated:
        # the chair drove on after the last sample: it is not at the end pose
        raise BadInputError(
            f"{request.recording}: truncated ({recording.recovery_note}); the chair moved on "
            "after its last sample, so it is not where the path ends: replay it on a real bus "
            "only with --accept-truncated")


def _run(
    bus: can.BusABC, codec: ChairCodec, recovery: Recovery, start: Pose, log: ReplaySink
) -> ReplayOutcome:
    if isinstance(bus, SimChairBus):
        sim = bus

        def truth() -> TruthPose:
            return sim.truth()

        return run_replay(bus, codec, recovery, start, log, truth=truth, clock=lambda: sim.now)
    return run_replay(bus, codec, recovery, start, log)


def _parse_triple(text: str, option: str) -> Pose:
    parts = text.split(",")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise BadInputError(f"{option} takes three numbers 'e_x,e_y,e_phi', not {text!r}")
    return values[0], values[1], values[2]


def _render(report: ReplayReport) -> None:
    o = report.outcome
    where = "simulated chair" if report.simulated else "bus"
    typer.echo(f"replay {o.outcome} on the {where}: {o.reason}")
    typer.echo(
        f"  {o.steps} control steps, {o.duration:.1f} s, {o.jumps} jump(s) over "
        f"{report.pieces} piece(s); max |e_y| {o.max_e_y * 100:.2f} cm; "
        f"{'came to rest' if o.rested else 'stopped'} {report.distance_to_start * 100:.1f} cm"
        f" from the start ({'true pose' if o.rest_truth else 'odometry'})"
        + ("" if o.rested or o.outcome != COMPLETED else
           "; the wheels were still turning 3 s after the end")
    )
    if report.recovered_file:
        typer.echo(f"  note: the recording is truncated: {report.recovery_note}")
    if o.malformed:
        typer.echo(f"  {o.malformed} malformed frame(s) ignored")
    for note in report.notes:
        typer.echo(f"  note: {note}")
    if not o.zero_sent:
        typer.echo("  WARNING: the final zero wheel-speed command could not be sent", err=True)
    if report.log_failure is None:
        typer.echo(f"  run log: {report.output}")


def command(
    recording: Annotated[Path, typer.Argument(help="The recording (.mcap) to recover.")],
    output: Annotated[
        Path | None, typer.Option("-o", "--output", help="Run log; - for standard output.",
                                  show_default="NAME.run.mcap beside the recording")
    ] = None,
    interface: Annotated[
        str | None, typer.Option("-i", "--interface", help="python-can interface.")
    ] = None,
    channel: Annotated[
        str | None, typer.Option("-c", "--channel", help="python-can channel.")
    ] = None,
    bitrate: Annotated[int | None, typer.Option("--bitrate", help="Bus bitrate, bit/s.")] = None,
    config: Annotated[
        Path | None, typer.Option("--config", help="sirius TOML configuration.")
    ] = None,
    kmov: Annotated[float | None, _gain("--kmov", "K_mov, m/s.", "k_mov")] = None,
    tau_xy: Annotated[float | None, _gain("--tau-xy", "τ_xy, s.", "tau_xy")] = None,
    tau_phi: Annotated[float | None, _gain("--tau-phi", "τ_φ, s.", "tau_phi")] = None,
    kphi: Annotated[float | None, _gain("--kphi", "K_φ, m.", "k_phi")] = None,
    bphi: Annotated[float | None, _gain("--bphi", "b_φ, m.", "b_phi")] = None,
    realtime: Annotated[
        bool, typer.Option("--realtime", help="Simulated chair in real time.")
    ] = False,
    initial_error: Annotated[
        str, typer.Option("--initial-error", help="Start offset e_x,e_y,e_phi (m, m, rad).")
    ] = "0,0,0",
    force: Annotated[bool, typer.Option("--force", help="Replay a path that fails check.")] = False,
    seed: Annotated[int | None, typer.Option(
        "--seed", min=0, help="Seed of the simulated chair.")] = None,
    bus_kwargs: BusKwargs = None,
    rt_priority: Annotated[int | None, typer.Option(
        "--rt-priority", min=FIFO_PRIORITIES.start, max=FIFO_PRIORITIES.stop - 1,
        help="Run the control loop under SCHED_FIFO at this priority (1-99) on a bus, "
        "where permitted.")] = None,
    accept_truncated: Annotated[bool, typer.Option(
        "--accept-truncated", help="Replay a truncated recording on a real bus.")] = False,
) -> None:
    """Recover a recorded path in reverse with the paper's path follower."""
    output = output or recording.with_name(recording.stem + ".run.mcap")
    refuse_inputs([("-o", output)],
                  [("recording", recording), ("config file", config_file(config))])
    overrides = {"gains.k_mov": kmov, "gains.tau_xy": tau_xy, "gains.tau_phi": tau_phi,
                 "gains.k_phi": kphi, "gains.b_phi": bphi}
    with output_path(output, ".mcap") as target:
        request = ReplayRequest(
            recording=recording, output=target, config=load_config(config, overrides),
            interface=interface, channel=channel, bitrate=bitrate, realtime=realtime,
            initial_error=_parse_triple(initial_error, "--initial-error"), force=force,
            seed=seed, bus_kwargs=parse_bus_kwargs(bus_kwargs), rt_priority=rt_priority,
            accept_truncated=accept_truncated,
        )
        report = replay(request)
        _render(replace(report, output=output))
    if report.log_failure is not None:  # the chair is stopped; the run log is not written
        raise report.log_failure
    if report.outcome.outcome == ABORTED:
        raise ViolationError(f"replay aborted: {report.outcome.reason}")
    if report.outcome.outcome != COMPLETED:
        raise typer.Exit(EXIT_INTERRUPTED)
