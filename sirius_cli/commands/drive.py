"""``sirius drive SCRIPT -i IFACE -c CHANNEL``: a drive script's commands, sent on a bus.

On a real bus (or another process's ``sirius sim``) the commands go out in real time at the
script's rate. With ``-i sirius_sim`` the script drives the in-process simulated chair in
simulated time instead, and the command prints where the chair ended up.

Exit codes: 0 the script ran to its end; 2 bad script, options or bus; 130 stopped by Ctrl-C
or SIGTERM. However it ends, the last frame sent is a zero wheel-speed command.

The core functions here print nothing: :func:`send_commands` (real time, any bus),
:func:`drive_frames` (timed by the chair's own frames, for simulated time) and
:func:`drive_in_sim` (a script on an in-process chair, for tests, the demo and the recorder).
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import can
import typer
from rich.console import Console
from rich.live import Live

from sirius_cli.bus import StopFlag, open_bus
from sirius_cli.config import RobotGeometry, load_config
from sirius_cli.errors import EXIT_INTERRUPTED, BusError, SiriusError
from sirius_cli.records import TruthPose
from sirius_drivers.chair import ChairSnapshot
from sirius_drivers.codec import ChairCodec
from sirius_drivers.script import CommandSeries, DriveScript, load_script, script_commands
from sirius_drivers.simbus import INTERFACE_NAME, SimChairBus

_SETTLE = 1.0  # s of zero commands after a script in simulated time: the chair comes to rest
_FRAME_TIMEOUT = 1.0  # s (bus time) without a chair frame before drive_frames gives up


@contextlib.contextmanager
def live_line(refresh_per_second: float = 8.0) -> Iterator[Callable[[str], None]]:
    """A one-line rich live display on a terminal; elsewhere updates are dropped."""
    console = Console()
    if not console.is_terminal:
        yield lambda text: None
        return
    with Live("", console=console, refresh_per_second=refresh_per_second,
              transient=True) as live:
        yield live.update


def _send(bus: can.BusABC, msg: can.Message) -> None:
    try:
        bus.send(msg)
    except can.CanError as exc:
        raise BusError(f"cannot send on {bus.channel_info}: {exc}") from None


def send_commands(
    bus: can.BusABC,
    series: CommandSeries,
    codec: ChairCodec,
    *,
    should_stop: Callable[[], bool] = lambda: False,
    on_command: Callable[[int], None] | None = None,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> bool:
    """Send ``series`` in real time; True if it ran to the end, False if ``should_stop``.

    Command k goes out at start + k / rate. Whatever happens (completion, stop, Ctrl-C, a
    bus error) a zero command is sent last.
    """
    start = clock()
    try:
        for k in range(len(series)):
            if should_stop():
                return False
            wait = start + k / series.rate - clock()
            if wait > 0.0:
                sleep(wait)
            right, left = float(series.wheel_right[k]), float(series.wheel_left[k])
            _send(bus, codec.encode_command(right, left))
            if on_command is not None:
                on_command(k)
        return True
    finally:
        with contextlib.suppress(can.CanError, SiriusError):
            bus.send(codec.encode_command(0.0, 0.0))


def drive_frames(
    bus: can.BusABC,
    series: CommandSeries,
    codec: ChairCodec,
    settle: float = _SETTLE,
    timeout: float = _FRAME_TIMEOUT,
) -> Iterator[can.Message]:
    """Drive a chair with ``series``, timed by the chair's own frames; yield every frame read.

    Time is the timestamp of the chair's frames (encoder counts and status) since the first
    one, so this runs in whatever time the bus keeps: in simulated time on ``sirius_sim``,
    each command is sent right after the frame at whose time it is due, and the chair applies
    it before its next tick. After the series, zero commands go on at the same rate for
    ``settle`` seconds while the chair comes to rest.

    Raises
    ------
    BusError
        No frame came within ``timeout`` (bus time).
    """
    chair_ids = {codec.encoder_id, codec.status_id}
    start: float | None = None
    last = -1
    end = series.duration + settle
    while True:
        msg = bus.recv(timeout)
        if msg is None:
            raise BusError(f"no frame from the chair on {bus.channel_info} for {timeout:g} s")
        if msg.arbitration_id in chair_ids:
            start = msg.timestamp if start is None else start
            elapsed = msg.timestamp - start
            k = math.floor(elapsed * series.rate + 1e-9)
            if k != last:
                i = min(k, len(series) - 1)
                _send(bus, codec.encode_command(float(series.wheel_right[i]),
                                                float(series.wheel_left[i])))
                last = k
            yield msg
            if elapsed >= end:
                return
        else:
            yield msg


@dataclass(frozen=True)
class SimDrive:
    """What :func:`drive_in_sim` did: the frames the chair sent and where it ended."""

    series: CommandSeries
    frames: tuple[can.Message, ...]
    truth: TruthPose
    final: ChairSnapshot


def drive_in_sim(
    script: DriveScript | CommandSeries,
    bus: SimChairBus | None = None,
    *,
    settle: float = _SETTLE,
    **bus_kwargs: object,
) -> SimDrive:
    """Drive an in-process simulated chair with a script, in simulated time.

    Parameters
    ----------
    script
        A parsed script (turned into commands with the chair's geometry) or ready commands.
    bus
        The chair; when None a new :class:`SimChairBus` is made from ``bus_kwargs``
        (``seed``, ``slip``, ``pose``, …) and shut down afterwards.
    settle
        Seconds of zero commands after the script.
    """
    own = bus is None
    chair_bus = SimChairBus(**bus_kwargs) if bus is None else bus
    try:
        series = script if isinstance(script, CommandSeries) else script_commands(
            script, chair_bus.chair.geometry)
        frames = tuple(drive_frames(chair_bus, series, chair_bus.node.codec, settle))
        return SimDrive(series, frames, chair_bus.truth(), chair_bus.snapshot())
    finally:
        if own:
            chair_bus.shutdown()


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
) -> None:
    """Send a drive script's wheel-speed commands on a CAN bus, in real time.

    With -i sirius_sim the script drives the in-process chair in simulated time instead.
    Exit 0 when the script ran to its end, 130 on Ctrl-C or SIGTERM, 2 on bad input; the
    last command sent is always zero.
    """
    settings = load_config(config, {"can.dbc": str(dbc) if dbc else None})
    parsed = load_script(script)
    geometry: RobotGeometry = settings.geometry
    series = script_commands(parsed, geometry, rate)
    if interface == INTERFACE_NAME:
        sim = open_bus(interface, channel, bitrate, geometry=geometry, layout=settings.can)
        try:
            assert isinstance(sim, SimChairBus)
            _report_sim(drive_in_sim(series, sim), script)
        finally:
            sim.shutdown()
        return
    bus = open_bus(interface, channel, bitrate)
    try:
        finished = _drive_live(bus, parsed, series, ChairCodec(settings.can))
    finally:
        bus.shutdown()
    if not finished:
        typer.echo(f"{script}: stopped by SIGTERM; zero command sent", err=True)
        raise typer.Exit(EXIT_INTERRUPTED)
    typer.echo(f"{script}: sent {len(series)} commands in {series.duration:.2f} s, ended at rest")
