"""Driving the simulated chair with a script's commands; the last command is always zero."""

from __future__ import annotations

import itertools

import can
import numpy as np
import pytest

from sirius_cli.config import RobotGeometry
from sirius_cli.errors import BusError
from sirius_drivers.codec import ChairCodec
from sirius_drivers.driving import drive_frames, drive_in_sim
from sirius_drivers.script import parse_script, script_commands
from sirius_drivers.simbus import SimChairBus

CODEC = ChairCodec()
SCRIPT = parse_script("[[segment]]\nlinear = 0.4\ndistance = 2.0\n", "line.toml")


class Spy(SimChairBus):
    """The simulated chair, keeping every command it was sent."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__(**kwargs)
        self.commands: list[tuple[float, float]] = []

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if msg.arbitration_id == CODEC.command_id:
            self.commands.append(CODEC.decode_command(msg))
        super().send(msg, timeout)


def test_a_script_drives_the_chair_in_simulated_time() -> None:
    result = drive_in_sim(SCRIPT)
    assert result.truth.x == pytest.approx(2.0, abs=0.01)
    assert result.frames[-1].timestamp >= result.series.duration  # then it settled


def test_a_reader_that_stops_early_leaves_the_chair_commanded_to_zero() -> None:
    bus = Spy()
    series = script_commands(SCRIPT, RobotGeometry())
    frames = drive_frames(bus, series, CODEC)
    list(itertools.islice(frames, 200))  # the reader stops after 2 s of a 5 s drive
    frames.close()
    assert bus.commands[-1] == (0.0, 0.0)
    assert np.max(np.abs(bus.commands[:-1])) > 1.0  # it was driving
    bus.shutdown()


def test_a_silent_chair_is_an_error_after_a_zero() -> None:
    series = script_commands(SCRIPT, RobotGeometry())

    class Silent(Spy):
        def recv(self, timeout: float | None = None) -> can.Message | None:
            return None

    silent = Silent()
    with pytest.raises(BusError, match="no frame from the chair"):
        list(drive_frames(silent, series, CODEC, timeout=0.1))
    assert silent.commands == [(0.0, 0.0)]
    silent.shutdown()
