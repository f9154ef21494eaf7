"""``sirius identify``: estimate the chair's ``[chair]`` dynamics (issue 15).

Sources (one):

``SOURCE`` file
    A run log (its commands and odometry), a recording made with ``--raw`` (its
    ``/can/raw`` frames), or any capture python-can reads that holds ``WheelSpeedCmd`` and
    ``EncoderCounts`` frames (ASC, BLF, candump ``.log``, …), decoded with the configured DBC.
live bus
    ``-i IFACE -c CHANNEL`` (or python-can's configuration): drives the identification
    manoeuvre (:func:`sirius_cli.identify.manoeuvre`: wheel-speed steps, the chair stays
    within a few centimetres and degrees) under replay's guards; it moves the chair, so it
    asks first unless ``--yes``.
the in-process simulated chair
    With no source, no ``-i`` and no python-can configuration (or ``-i sirius_sim``): the
    manoeuvre on the built-in simulated chair (its ``[chair]`` from ``--config``), as
    ``record --script`` does; nothing real moves, so nothing is asked.

Prints the estimates (symmetric and per wheel) with 1σ uncertainties and fit quality;
``-o chair.toml`` writes the symmetric model as a ``[chair]`` table ``--config`` accepts.
Exit 0 for a trustworthy fit, 1 for a fit too poor to trust (nothing is written), 2 for bad
input, 130 when interrupted.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Annotated

import can
import typer

from sirius_cli.bus import open_bus, python_can_configured
from sirius_cli.config import RobotGeometry, SiriusConfig, load_config
from sirius_cli.errors import EXIT_INTERRUPTED, BadInputError, FileFormatError, ViolationError
from sirius_cli.identify import (
    Estimate,
    Excitation,
    Identification,
    LiveRun,
    drive_manoeuvre,
    excitation_from_frames,
    excitation_from_states,
    fit_chair,
    manoeuvre,
)
from sirius_cli.logs import RawFrameReader, read_run_log
from sirius_cli.recorder import open_log
from sirius_drivers.codec import ChairCodec
from sirius_drivers.simbus import INTERFACE_NAME, SimChairBus


def _run_log_geometry(meta: dict[str, object], fallback: RobotGeometry) -> RobotGeometry:
    settings = meta.get("settings")
    stored = settings.get("geometry") if isinstance(settings, dict) else None
    return RobotGeometry.from_mapping(stored) if isinstance(stored, dict) else fallback


def load_excitation(path: Path, settings: SiriusConfig) -> tuple[Excitation, str]:
    """The fit data of a file, and what it was: a run log, a raw recording or a capture."""
    codec = ChairCodec(settings.can)
    if path.suffix.lower() != ".mcap":
        return excitation_from_frames(open_log(path), codec, settings.geometry), "capture"
    try:
        log = read_run_log(path)
    except FileFormatError as first:
        try:
            return excitation_from_frames(RawFrameReader(path), codec,
                                          settings.geometry), "raw frames"
        except FileFormatError:
            raise first from None
    geometry = _run_log_geometry(log.meta, settings.geometry)
    return excitation_from_states(log.states, geometry), "run log"


def _live(interface: str | None, channel: str | None, bitrate: int | None,
          settings: SiriusConfig, config: Path | None, seed: int | None,
          yes: bool) -> tuple[LiveRun, str]:
    simulated = interface == INTERFACE_NAME or (interface is None and channel is None
                                                 and not python_can_configured())
    plan = manoeuvre(settings.chair)
    if not simulated and not yes:
        typer.confirm(f"sirius identify drives the chair for {plan.duration:.0f} s (steps of "
                      f"up to {max(abs(s) for s, _ in plan.steps):g} rad/s, within "
                      f"{plan.max_travel * 100:.0f} cm and {plan.max_turn * 57.3:.0f}°). "
                      "Is the chair clear to move?", abort=True)
    extra: dict[str, object] = {}
    if simulated:
        extra = {"geometry": settings.geometry, "layout": settings.can, "seed": seed,
                 **({"config": str(config)} if config else {})}
        interface, channel = INTERFACE_NAME, channel or "sim"
    bus = open_bus(interface, channel, bitrate, **extra)
    try:
        codec = ChairCodec(settings.can)
        sim = bus if isinstance(bus, SimChairBus) else None
        if sim is not None:
            run = drive_manoeuvre(bus, codec, plan, settings.geometry, settings.recovery,
                                  clock=lambda: sim.now)
        else:
            run = drive_manoeuvre(bus, codec, plan, settings.geometry, settings.recovery)
    finally:
        bus.shutdown()
    where = "the simulated chair" if simulated else str(bus.channel_info)
    return run, f"live manoeuvre on {where}: {run.reason}"


def _row(est: Estimate) -> str:
    accel = (f"{est.max_wheel_accel:7.3f} ± {est.sigma_accel:.3f}" if est.accel_reached
             else f"≥ {est.max_wheel_accel:.3f} (never reached)")
    return (f"  {est.wheels:<12} {est.motor_lag:.3f} ± {est.sigma_lag:.3f} s   "
            f"{est.delay * 1e3:5.1f} ± {est.sigma_delay * 1e3:.1f} ms   {accel} rad/s²   "
            f"R² {est.r2:.4f}, rms {est.rms:.3f} rad/s")


def render(ident: Identification, data: Excitation, what: str) -> str:
    """The report: data, the three estimates, the speed limit."""
    span = float(data.sample_t[-1] - data.sample_t[0])
    speed = (f"exceeded by the commands (largest {ident.largest_command:.2f} rad/s): kept "
             if ident.max_speed_exercised else
             f"not reached (largest command {ident.largest_command:.2f} rad/s): kept ")
    lines = [f"sirius identify: {data.sample_t.size} encoder readings, {data.command_t.size} "
             f"commands over {span:.1f} s ({what})",
             "  model        motor lag           delay             acceleration limit",
             *(_row(e) for e in (ident.both, ident.right, ident.left)),
             f"  max_wheel_speed {speed}{ident.max_wheel_speed:g} rad/s (the configured value)"]
    return "\n".join(lines)


def chair_table(ident: Identification) -> str:
    """The ``[chair]`` TOML table of the fit (:meth:`Identification.dynamics`): the
    symmetric model, with the left wheel's own lag or limit where the wheels differ."""
    d = ident.dynamics()
    own = [f"{name} = {value:.4f}\n" for name, value in
           (("motor_lag_left", d.motor_lag_left), ("max_wheel_accel_left", d.max_wheel_accel_left))
           if value]
    alike = "the right wheel's, the left's below" if own else "both wheels alike"
    return (f"# sirius identify: the chair's drive ({alike})\n[chair]\n"
            f"motor_lag = {d.motor_lag:.4f}\ndelay = {d.delay:.4f}\n"
            f"max_wheel_accel = {d.max_wheel_accel:.4f}\nmax_wheel_speed = {d.max_wheel_speed:g}\n"
            + "".join(own))


def _check_output(path: Path | None, inputs: list[Path]) -> None:
    """BadInputError when the output would overwrite an input."""
    if path is not None and any(p.exists() and path.exists() and path.samefile(p)
                                for p in inputs):
        raise BadInputError(f"{path}: is an input of this run; give another -o")


def _write(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (it appears only when complete)."""
    try:
        fd, temp = tempfile.mkstemp(dir=path.parent or ".", prefix=f".{path.name}.")
        with os.fdopen(fd, "w", encoding="utf-8") as stream:
            stream.write(text)
        os.replace(temp, path)
    except OSError as exc:
        raise BadInputError(f"{path}: cannot write: {exc.strerror or exc}") from None


def command(
    source: Annotated[Path | None, typer.Argument(
        help="Run log, --raw recording or capture (default: drive the manoeuvre live).")]
    = None,
    output: Annotated[Path | None, typer.Option(
        "--output", "-o", help="Write the chair table here (TOML, for --config).")] = None,
    interface: Annotated[str | None, typer.Option(
        "--interface", "-i", help="python-can interface for the live manoeuvre; "
        f"{INTERFACE_NAME}: the in-process simulated chair.")] = None,
    channel: Annotated[str | None, typer.Option(
        "--channel", "-c", help="python-can channel.")] = None,
    bitrate: Annotated[int | None, typer.Option("--bitrate", help="Bus bit rate, bit/s.")] = None,
    config: Annotated[Path | None, typer.Option(
        "--config", help="sirius config file (geometry, CAN layout, chair).")] = None,
    dbc: Annotated[Path | None, typer.Option("--dbc", help="The chair's DBC file.")] = None,
    seed: Annotated[int | None, typer.Option(
        "--seed", help="Seed of the in-process simulated chair.")] = None,
    yes: Annotated[bool, typer.Option(
        "--yes", "-y", help="Drive the live manoeuvre without asking.")] = False,
) -> None:
    """Estimate the chair's motor lag, delay and limits; -o writes them for --config."""
    settings = load_config(config, {"can.dbc": str(dbc) if dbc else None})
    _check_output(output, [p for p in (source, config) if p is not None])
    if source is not None:
        if interface or channel:
            raise BadInputError("identify reads SOURCE or drives a bus: not both")
        data, what = load_excitation(source, settings)
    else:
        try:
            run, what = _live(interface, channel, bitrate, settings, config, seed, yes)
        except can.CanError as exc:
            raise BadInputError(f"CAN bus failed: {exc}") from None
        if not run.zero_sent:
            typer.echo("sirius identify: WARNING: the final zero command could not be sent",
                       err=True)
        if run.reason == "interrupted by a signal":
            raise typer.Exit(EXIT_INTERRUPTED)
        if not run.completed:
            raise ViolationError(f"the identification manoeuvre stopped: {run.reason}")
        data = run.excitation()
    ident = fit_chair(data, settings.chair)
    typer.echo(render(ident, data, what))
    problems = ident.problems()
    if problems:
        raise ViolationError("fit too poor to trust: " + "; ".join(problems))
    if output is not None:
        _write(output, chair_table(ident))
        typer.echo(f"  [chair] written to {output}")
