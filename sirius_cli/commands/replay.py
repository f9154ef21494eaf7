"""``sirius replay path.mcap``: drive the chair back along a recording, in reverse.

With no bus given and no python-can configuration, the replay runs against the in-process
simulated chair (``sirius_sim``) placed at the recording's end pose (plus
``--initial-error``), in simulated time unless ``--realtime``. Any python-can bus works:
``-i socketcan -c vcan0`` with ``sirius sim`` running is the bench case.

The path must pass ``sirius check`` first; ``--force`` replays one that does not.

Exit codes: 0 the chair reached the start of the recording; 1 the safety supervisor
aborted the replay (the reason is printed); 2 bad input (file, options, a path that fails
the check, a bus that cannot be opened); 130 interrupted by Ctrl-C or SIGTERM. In every case
the last frame sent is a zero wheel-speed command.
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
from sirius_cli.batch import TrialPlan, load_path, plan_trial, refuse_failing
from sirius_cli.bus import open_bus, python_can_configured, sigterm_interrupts
from sirius_cli.commands.options import BusKwargs, parse_bus_kwargs
from sirius_cli.config import Gains, SiriusConfig, load_config
from sirius_cli.control import PathFollower
from sirius_cli.engine import ABORTED, COMPLETED, Recovery
from sirius_cli.errors import EXIT_INTERRUPTED, BadInputError, ViolationError
from sirius_cli.logs import RunLogWriter, file_sha256
from sirius_cli.records import TruthPose
from sirius_cli.replay import ReplayOutcome, run_replay
from sirius_cli.streams import output_path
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
    chair: ChairParams = field(default_factory=ChairParams)
    """The in-process simulated chair's parameters (motor lag, slip, faults)."""
    bus_kwargs: Mapping[str, object] = field(default_factory=dict)
    """More keyword arguments for the python-can bus (``--bus-kwargs``); they win."""


@dataclass(frozen=True)
class ReplayReport:
    """The outcome plus what the summary shows."""

    outcome: ReplayOutcome
    output: Path
    pieces: int
    distance_to_start: float
    recovered_file: bool
    simulated: bool


def _open(request: ReplayRequest, plan: TrialPlan) -> tuple[can.BusABC, bool]:
    """The bus to replay on, and whether it is the in-process simulated chair."""
    interface = request.interface
    if interface is None and request.channel is None and not python_can_configured():
        interface = INTERFACE_NAME
    extra: dict[str, Any] = {}
    if interface == INTERFACE_NAME:
        chair = plan.chair  # the chair a batch trial builds too (sirius_cli.batch.plan_trial)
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
    refuse_failing(model, config, str(request.recording), request.force)
    plan = plan_trial(model, config, PathFollower(config.gains), request.initial_error,
                      request.chair, request.seed)
    codec = ChairCodec(config.can)
    bus, simulated = _open(request, plan)
    if not simulated and any(request.initial_error):
        bus.shutdown()  # odometry would start off a pose the real chair is not at
        raise BadInputError("--initial-error places the simulated chair off the path; on a "
                            "real bus the chair is where it is: leave it out")
    try:
        with RunLogWriter(request.output, _meta(request)) as log, sigterm_interrupts():
            log.add_path(foxglove.path_poses(model), foxglove.stop_poses(model))
            outcome = _run(bus, codec, plan.recovery, plan.start, log)
            log.set_outcome(outcome.outcome, outcome.reason)
    finally:
        bus.shutdown()
    x, y, _ = outcome.pose
    x0, y0, _ = model.start_pose
    return ReplayReport(outcome, request.output, len(model.pieces), math.hypot(x - x0, y - y0),
                        recording.recovered, simulated)


def _run(
    bus: can.BusABC, codec: ChairCodec, recovery: Recovery, start: Pose, log: RunLogWriter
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
        f"stopped {report.distance_to_start * 100:.1f} cm from the start (odometry)"
    )
    if report.recovered_file:
        typer.echo("  note: the recording was recovered from a file without a footer")
    if o.malformed:
        typer.echo(f"  {o.malformed} malformed frame(s) ignored")
    if not o.zero_sent:
        typer.echo("  WARNING: the final zero wheel-speed command could not be sent", err=True)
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
    seed: Annotated[int | None, typer.Option("--seed", help="Seed of the simulated chair.")] = None,
    bus_kwargs: BusKwargs = None,
) -> None:
    """Recover a recorded path in reverse with the paper's path follower."""
    overrides = {"gains.k_mov": kmov, "gains.tau_xy": tau_xy, "gains.tau_phi": tau_phi,
                 "gains.k_phi": kphi, "gains.b_phi": bphi}
    output = output or recording.with_name(recording.stem + ".run.mcap")
    with output_path(output, ".mcap") as target:
        request = ReplayRequest(
            recording=recording, output=target, config=load_config(config, overrides),
            interface=interface, channel=channel, bitrate=bitrate, realtime=realtime,
            initial_error=_parse_triple(initial_error, "--initial-error"), force=force,
            seed=seed, bus_kwargs=parse_bus_kwargs(bus_kwargs),
        )
        report = replay(request)
        _render(replace(report, output=output))
    if report.outcome.outcome == ABORTED:
        raise ViolationError(f"replay aborted: {report.outcome.reason}")
    if report.outcome.outcome != COMPLETED:
        raise typer.Exit(EXIT_INTERRUPTED)
