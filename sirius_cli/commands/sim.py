"""``sirius sim -i IFACE -c CHANNEL``: the simulated chair, in real time, on any CAN bus.

It sends ``EncoderCounts`` (100 Hz) and ``ChairStatus`` (10 Hz), obeys ``WheelSpeedCmd``,
stops its motors 200 ms after the last command, and shows its state on one live line. With
``--truth FILE`` it writes its true pose (``/sim/truth``, docs/design.md §10) at every
encoder frame.
SIGUSR1 toggles the e-stop.

It runs until stopped. Exit codes: 0 when stopped by SIGTERM (the ordinary way to stop a
simulator service) or when ``--duration`` has elapsed; 130 on Ctrl-C (SIGINT), as every sirius
command; 2 for bad options or a bus that cannot be opened or fails. The truth file is
finalised however it ends, and a summary line says where the chair stopped.
"""

from __future__ import annotations

import contextlib
import signal
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import can
import typer

from sirius_cli.bus import StopFlag, open_bus
from sirius_cli.commands.options import BusKwargs, parse_bus_kwargs
from sirius_cli.commands.rendering import live_line
from sirius_cli.config import SiriusConfig, load_config
from sirius_cli.errors import BadInputError, BusError
from sirius_cli.logs import TruthWriter
from sirius_cli.streams import output_path
from sirius_drivers.chair import Chair, ChairParams, ChairSnapshot
from sirius_drivers.codec import ChairCodec
from sirius_drivers.simbus import INTERFACE_NAME, ChairNode, parse_pose

_POLL = 0.05  # s: longest wait on the bus, so stop requests are seen promptly


@dataclass
class ServeStats:
    """What :func:`serve` did: run time, frames sent, commands obeyed, why it ended."""

    elapsed: float = 0.0
    frames: int = 0
    send_errors: int = 0
    reason: str = ""


def _publish(bus: can.BusABC, frames: list[can.Message], stats: ServeStats) -> None:
    for frame in frames:
        try:
            bus.send(frame)
            stats.frames += 1
        except can.CanOperationError:
            stats.send_errors += 1  # a full transmit queue loses a frame, as on a real node


def serve(
    bus: can.BusABC,
    node: ChairNode,
    *,
    should_stop: Callable[[], bool],
    duration: float | None = None,
    on_frames: Callable[[list[can.Message]], None] | None = None,
    stats: ServeStats | None = None,
) -> ServeStats:
    """Run ``node``'s chair in real time on ``bus`` until ``should_stop()`` or ``duration``.

    The chair's clock is the wall clock since the call; frames go out at their ticks and a
    command is applied at the moment it is read. ``on_frames`` sees each batch sent;
    ``stats`` (filled as it runs) is returned.

    Raises
    ------
    BusError
        Reading the bus failed.
    """
    stats = stats if stats is not None else ServeStats()
    start = time.monotonic()
    node.epoch = time.time()

    def step() -> None:
        frames = node.advance_to(time.monotonic() - start)
        _publish(bus, frames, stats)
        if on_frames is not None and frames:
            on_frames(frames)

    while True:
        stats.elapsed = time.monotonic() - start
        if should_stop() or (duration is not None and stats.elapsed >= duration):
            stats.reason = "duration" if not should_stop() else "SIGTERM"
            return stats
        step()
        wait = node.next_time() - (time.monotonic() - start)
        try:
            msg = bus.recv(timeout=min(max(wait, 0.0), _POLL))
        except can.CanError as exc:
            raise BusError(f"reading {bus.channel_info} failed: {exc}") from None
        if msg is not None:
            step()
            node.handle(msg)


def _status_line(snap: ChairSnapshot, stats: ServeStats, node: ChairNode) -> str:
    return (
        f"t {snap.t:7.2f} s │ {snap.state.name:<8} │ wheels R {snap.speed_right:+6.2f} "
        f"L {snap.speed_left:+6.2f} rad/s │ x {snap.x:+8.3f} y {snap.y:+8.3f} m "
        f"φ {snap.phi:+7.3f} rad │ counts R {snap.counts_right} L {snap.counts_left} │ "
        f"{node.commands} cmds, {stats.frames} frames"
    )


@contextlib.contextmanager
def _estop_toggle(chair: Chair) -> Iterator[None]:
    """SIGUSR1 presses / releases the e-stop while the simulator runs."""
    def toggle(signum: int, frame: object) -> None:
        chair.set_estop(not chair.estop)

    try:
        previous = signal.signal(signal.SIGUSR1, toggle)
    except ValueError:  # not the main thread: no e-stop signal
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGUSR1, previous)


def _truth_meta(settings: SiriusConfig, params: ChairParams, interface: str | None,
                channel: str | None, seed: int | None) -> dict[str, object]:
    return {"interface": interface, "channel": channel,
            "seed": seed, "geometry": settings.to_dict()["geometry"],
            "chair": {k: getattr(params, k) for k in params.__dataclass_fields__}}


class _Session:
    """One ``sirius sim`` run: the bus, the chair node, the live line and the truth file."""

    def __init__(self, bus: can.BusABC, node: ChairNode, truth: TruthWriter | None) -> None:
        self.bus, self.node, self.truth = bus, node, truth
        self.stats = ServeStats()

    def run(self, duration: float | None) -> ServeStats:
        chair = self.node.chair
        with StopFlag() as stop, _estop_toggle(chair), live_line(4.0) as update:
            last = [0.0]

            def seen(frames: list[can.Message]) -> None:
                if self.truth is not None:
                    self.truth.add(chair.truth())
                if chair.t - last[0] >= 0.25:
                    last[0] = chair.t
                    update(_status_line(chair.snapshot(), self.stats, self.node))

            serve(self.bus, self.node, should_stop=stop, duration=duration, on_frames=seen,
                  stats=self.stats)
        return self.stats

    def summary(self, reason: str) -> str:
        snap = self.node.chair.snapshot()
        return (f"sirius sim: {reason} after {snap.t:.2f} s: chair at x={snap.x:.4f} m "
                f"y={snap.y:.4f} m phi={snap.phi:.4f} rad, state {snap.state.name}; "
                f"{self.node.commands} commands obeyed, {self.stats.frames} frames sent")


def command(
    interface: Annotated[str | None, typer.Option(
        "--interface", "-i", help="python-can interface (default: python-can's config).")] = None,
    channel: Annotated[str | None, typer.Option(
        "--channel", "-c", help="python-can channel (default: python-can's config).")] = None,
    bitrate: Annotated[int | None, typer.Option("--bitrate", help="Bus bit rate, bit/s.")] = None,
    pose: Annotated[str, typer.Option("--pose", help="Initial true pose x,y,phi (m, m, rad).")]
    = "0,0,0",
    motor_tau: Annotated[float | None, typer.Option(
        "--motor-tau", help="Motor time constant τ_m, s (default: [chair] motor_lag).")]
    = None,
    motor_tau_left: Annotated[float | None, typer.Option(
        "--motor-tau-left", help="The left motor's τ_m, s (default: --motor-tau).")] = None,
    delay: Annotated[float | None, typer.Option(
        "--delay", help="Command-to-motor delay, s (default: [chair] delay).")] = None,
    max_wheel_accel: Annotated[float | None, typer.Option(
        "--max-wheel-accel", help="Wheel acceleration limit, rad/s² (default: [chair]).")]
    = None,
    max_wheel_accel_left: Annotated[float | None, typer.Option(
        "--max-wheel-accel-left", help="The left wheel's limit, rad/s² (default: as right).")]
    = None,
    radius_scale_right: Annotated[float | None, typer.Option(
        "--radius-scale-right", help="True / nominal right wheel radius (default 1).")] = None,
    radius_scale_left: Annotated[float | None, typer.Option(
        "--radius-scale-left", help="True / nominal left wheel radius (default 1).")] = None,
    slip: Annotated[float | None, typer.Option(
        "--slip", help="Std of the relative wheel slip; 6e-4 drifts 2–3 cm per 10 m.")]
    = None,
    encoder_noise: Annotated[float | None, typer.Option(
        "--encoder-noise", help="Std of count noise, counts.")] = None,
    drop_rate: Annotated[float | None, typer.Option(
        "--drop-rate", help="Probability of losing an encoder frame.")] = None,
    seed: Annotated[int | None, typer.Option("--seed", help="Seed of slip, noise, faults.")]
    = None,
    rate: Annotated[float, typer.Option("--rate", help="Encoder frames per second, Hz.")]
    = 100.0,
    truth: Annotated[Path | None, typer.Option(
        "--truth", help="Write the true pose to this MCAP file (/sim/truth); - for standard "
        "output.")] = None,
    duration: Annotated[float | None, typer.Option(
        "--duration", help="Stop after this many seconds (default: run until stopped).")]
    = None,
    config: Annotated[Path | None, typer.Option(
        "--config", help="sirius config file (geometry, CAN layout, [chair]).")] = None,
    dbc: Annotated[Path | None, typer.Option("--dbc", help="The chair's DBC file.")] = None,
    bus_kwargs: BusKwargs = None,
) -> None:
    """Run the simulated chair in real time on a CAN bus (Ctrl-C or SIGTERM to stop).

    Exit 0 on SIGTERM or after --duration, 130 on Ctrl-C, 2 on bad options or bus errors.
    SIGUSR1 toggles the e-stop.
    """
    if interface == INTERFACE_NAME:
        raise BadInputError(f"sirius sim needs a real bus; {INTERFACE_NAME} is itself a chair")
    if not 0.0 < rate <= 10_000.0:
        raise BadInputError(f"--rate {rate} must be in (0, 10000] Hz")
    if duration is not None and duration <= 0.0:
        raise BadInputError(f"--duration {duration} must be positive")
    settings = load_config(config, {"can.dbc": str(dbc) if dbc else None})
    changes = {"motor_tau": motor_tau, "motor_tau_left": motor_tau_left, "delay": delay,
               "max_wheel_accel": max_wheel_accel, "max_wheel_accel_left": max_wheel_accel_left,
               "radius_scale_right": radius_scale_right, "radius_scale_left": radius_scale_left,
               "slip": slip, "encoder_noise": encoder_noise, "drop_rate": drop_rate}
    params = ChairParams.from_dynamics(
        settings.chair, **{k: v for k, v in changes.items() if v is not None})
    chair = Chair(params, settings.geometry, parse_pose(pose), seed=seed)
    node = ChairNode(chair, ChairCodec(settings.can), rate=rate, seed=seed)
    kwargs = parse_bus_kwargs(bus_kwargs)
    with contextlib.ExitStack() as stack:  # --truth -: to standard output at the end
        target = None if truth is None else stack.enter_context(output_path(truth, ".mcap"))
        bus = open_bus(interface, channel, bitrate, **kwargs)
        writer: TruthWriter | None = None
        session: _Session | None = None
        reason = "interrupted"
        try:
            if target is not None:
                meta = _truth_meta(settings, params, interface, channel, seed)
                writer = TruthWriter(target, meta)
            session = _Session(bus, node, writer)
            where = bus.channel_info if bus.channel_info != "unknown" else (
                f"{type(bus).__name__} channel {channel}")
            typer.echo(f"sirius sim: chair on {where}: counts at {rate:g} Hz, status at "
                       f"10 Hz; Ctrl-C or SIGTERM stops it, SIGUSR1 toggles the e-stop")
            reason = {"SIGTERM": "stopped by SIGTERM", "duration": "ran for --duration"}[
                session.run(duration).reason]
        finally:
            bus.shutdown()
            if writer is not None:
                writer.close()
            if session is not None:
                typer.echo(session.summary(reason))
