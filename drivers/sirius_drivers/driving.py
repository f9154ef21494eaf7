"""Driving a chair with a drive script's commands: in real time, or timed by its frames.

:func:`send_commands` sends a :class:`~sirius_drivers.script.CommandSeries` in real time on
any bus (``sirius drive``); :func:`drive_frames` sends it timed by the chair's own frames,
so on the in-process simulated chair it runs in simulated time (the recorder, the demo,
tests); :func:`drive_in_sim` drives a fresh in-process chair with a script. Nothing here
prints; whatever ends a drive, the last command sent is zero.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import can

from sirius_cli.errors import BusError, SiriusError
from sirius_cli.records import TruthPose
from sirius_drivers.chair import ChairSnapshot
from sirius_drivers.codec import ChairCodec
from sirius_drivers.script import CommandSeries, DriveScript, script_commands
from sirius_drivers.simbus import SimChairBus

_SETTLE = 1.0  # s of zero commands after a script in simulated time: the chair comes to rest
_FRAME_TIMEOUT = 1.0  # s (bus time) without a chair frame before drive_frames gives up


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

    However it ends — the end of the series, an error, or a reader that stops early — a zero
    command is sent last.

    Raises
    ------
    BusError
        No frame came within ``timeout`` (bus time).
    """
    chair_ids = {codec.encoder_id, codec.status_id}
    end = series.duration + settle
    try:
        yield from _timed(bus, series, codec, chair_ids, end, timeout)
    finally:  # an error, or a reader that stopped early: the chair is told to stop
        with contextlib.suppress(can.CanError, SiriusError):
            bus.send(codec.encode_command(0.0, 0.0))


def _timed(
    bus: can.BusABC, series: CommandSeries, codec: ChairCodec, chair_ids: set[int],
    end: float, timeout: float,
) -> Iterator[can.Message]:
    """The loop of :func:`drive_frames`."""
    start: float | None = None
    last = -1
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
