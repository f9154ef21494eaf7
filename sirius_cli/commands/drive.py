"""``sirius drive SCRIPT -i IFACE -c CHANNEL``: a drive script's commands, sent on a bus.

On a real bus (or another process's ``sirius sim``) the commands go out in real time at the
script's rate. With ``-i sirius_sim`` the script drives the in-process simulated chair in
simulated time instead, and the command prints where the chair ended up.

Exit codes: 0 the script ran to its end; 2 bad script, options or bus; 130 stopped by Ctrl-C
or SIGTERM. However it ends, the last frame sent is a zero wheel-speed command.

The driving itself lives in :mod:`sirius_drivers.driving` (it prints nothing); this module
parses, calls it and renders.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import can
import typer

from sirius_cli.bus import StopFlag, open_bus
from sirius_cli.commands.options import BusKwargs, parse_bus_kwargs
from sirius_cli.commands.rendering import live_line
from sirius_cli.config import RobotGeometry, load_config
from sirius_cli.errors import EXIT_INTERRUPTED
from sirius_drivers.codec import ChairCodec
from sirius_drivers.driving import SimDrive, drive_in_sim, send_commands
from sirius_drivers.script import CommandSeries, DriveScript, load_script, script_commands
from sirius_drivers.simbus import INTERFACE_NAME, SimChairBus

# --------------------------------------------------------------------------- the command


def _progress(script: DriveScript, series: CommandSeries, k: int) -> str:
    index = int(series.segment[k])
    if index >= 0:
        seg = script.segments[index]
        label = f"segment {index + 1}/{len(script.segments)} {seg.kind}"
        label += f" {seg.name!r}" if seg.name else ""
    else:
        label = "coming to rest"
    return (
        f"{label} │ t {series.t[k]:6.2f}/{series.duration:.2f} s │ "
        f"ν {series.nu[k]:+.3f} m/s  ω {series.omega[k]:+.3f} rad/s │ "
        f"wheels R {series.wheel_right[k]:+.2f} L {series.wheel_left[k]:+.2f} rad/s"
    )


def _drive_live(bus: can.BusABC, script: DriveScript, series: CommandSeries,
                codec: ChairCodec) -> bool:
    with StopFlag() as stop, live_line() as update:
        def show(k: int) -> None:
            if k % 5 == 0 or k == len(series) - 1:
                update(_progress(script, series, k))

        return send_commands(bus, series, codec, should_stop=stop, on_command=show)


def _report_sim(result: SimDrive, script_path: Path) -> None:
    pose = result.truth
    typer.echo(
        f"{script_path}: drove {result.series.duration:.2f} s in simulated time; the chair "
        f"ended at x={pose.x:.4f} m y={pose.y:.4f} m phi={pose.phi:.4f} rad "
        f"(counts R {result.final.counts_right} L {result.final.counts_left})"
    )


def command(
    script: Annotated[Path, typer.Argument(help="The drive script (TOML segments).")],
    interface: Annotated[str | None, typer.Option(
        "--interface", "-i", help="python-can interface (default: python-can's config); "
        f"{INTERFACE_NAME} drives the in-process chair in simulated time.")] = None,
    channel: Annotated[str | None, typer.Option(
        "--channel", "-c", help="python-can channel (default: python-can's config).")] = None,
    bitrate: Annotated[int | None, typer.Option("--bitrate", help="Bus bit rate, bit/s.")] = None,
    rate: Annotated[float | None, typer.Option(
        "--rate", help="Commands per second, Hz (default: the script's, else 50).")] = None,
    config: Annotated[Path | None, typer.Option(
        "--config", help="sirius config file (geometry, CAN layout).")] = None,
    dbc: Annotated[Path | None, typer.Option("--dbc", help="The chair's DBC file.")] = None,
    bus_kwargs: BusKwargs = None,
) -> None:
    """Send a drive script's wheel-speed commands on a CAN bus, in real time.

    With -i sirius_sim the script drives the in-process chair in simulated time instead.
    Exit 0 when the script ran to its end, 130 on Ctrl-C or SIGTERM, 2 on bad input; the
    last command sent is always zero.
    """
    settings = load_config(config, {"can.dbc": str(dbc) if dbc else None})
    kwargs = parse_bus_kwargs(bus_kwargs)
    parsed = load_script(script)
    geometry: RobotGeometry = settings.geometry
    series = script_commands(parsed, geometry, rate)
    if interface == INTERFACE_NAME:
        sim = open_bus(interface, channel, bitrate,
                       **{"geometry": geometry, "layout": settings.can, **kwargs})
        try:
            assert isinstance(sim, SimChairBus)
            _report_sim(drive_in_sim(series, sim), script)
        finally:
            sim.shutdown()
        return
    bus = open_bus(interface, channel, bitrate, **kwargs)
    try:
        finished = _drive_live(bus, parsed, series, ChairCodec(settings.can))
    finally:
        bus.shutdown()
    if not finished:
        typer.echo(f"{script}: stopped by SIGTERM; zero command sent", err=True)
        raise typer.Exit(EXIT_INTERRUPTED)
    typer.echo(f"{script}: sent {len(series)} commands in {series.duration:.2f} s, ended at rest")
