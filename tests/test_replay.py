"""The replay loop's bus-side safety guards, on the in-process simulated chair.

:class:`Tap` wraps the real simulated bus: it records every frame replay sends and injects
the faults under test (a chair that falls silent, Ctrl-C, a failing bus). Each guard's test
fails when the guard is removed from :mod:`sirius_cli.replay`.
"""

from __future__ import annotations

import math
import os
import signal
import time
from collections.abc import Callable

import can
import pytest

from sirius_cli.bus import signals_held
from sirius_cli.config import SiriusConfig
from sirius_cli.control import PathFollower
from sirius_cli.engine import ABORTED, COMPLETED, INTERRUPTED, Recovery
from sirius_cli.path import PathModel
from sirius_cli.replay import ReplayOutcome, run_replay
from sirius_drivers.codec import ChairCodec
from sirius_drivers.simbus import SimChairBus

CODEC = ChairCodec()
CONFIG = SiriusConfig()
SIM_TIME_LIMIT = 60.0  # s of simulated time; a full recovery of the test path takes 12 s


class Tap:
    """The simulated bus, with a record of what was sent and a fault after N encoder frames."""

    def __init__(
        self,
        sim: SimChairBus,
        after: int | None = None,
        fault: Callable[[Tap], can.Message | None] | None = None,
    ) -> None:
        self.sim, self.after, self.fault = sim, after, fault
        self.sent: list[tuple[float, can.Message]] = []
        self.encoders: list[float] = []

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent.append((self.sim.now, msg))
        self.sim.send(msg, timeout)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        if self.sim.now > SIM_TIME_LIMIT:  # a guard that fails must not hang the test
            raise AssertionError(f"replay still running after {SIM_TIME_LIMIT} s")
        if self.fault is not None and self.after is not None and len(self.encoders) >= self.after:
            return self.fault(self)
        msg = self.sim.recv(timeout)
        if msg is not None and msg.arbitration_id == CODEC.encoder_id:
            self.encoders.append(self.sim.now)
        return msg

    def commands(self) -> list[tuple[float, float]]:
        return [CODEC.decode_command(m) for _, m in self.sent]


def replay(
    path: PathModel, after: int | None = None, fault: Callable[..., object] | None = None
) -> tuple[ReplayOutcome, Tap]:
    x, y, phi = path.end_pose
    sim = SimChairBus(pose=f"{x},{y},{phi}", seed=3)
    tap = Tap(sim, after, fault)  # type: ignore[arg-type]
    recovery = Recovery(path, PathFollower(CONFIG.gains), CONFIG)
    outcome = run_replay(tap, CODEC, recovery, path.end_pose,  # type: ignore[arg-type]
                         clock=lambda: sim.now)
    sim.shutdown()
    return outcome, tap


def assert_ends_with_zero(tap: Tap) -> None:
    commands = tap.commands()
    assert commands[-1] == (0.0, 0.0)
    assert any(abs(r) > 0.1 for r, _ in commands[:-1])  # it really was moving


def test_completion_ends_with_a_zero_command(three_pieces: PathModel) -> None:
    outcome, tap = replay(three_pieces)
    assert outcome.outcome == COMPLETED and outcome.zero_sent
    assert outcome.jumps == 2
    assert_ends_with_zero(tap)
    # one command per encoder frame but the last (that ended it), then a zero as it waits
    # for the wheels to stand still, then the final zero
    assert len(tap.sent) == outcome.steps + 1
    assert outcome.rested


def silent_chair(tap: Tap) -> can.Message | None:
    """The chair stops sending encoder frames (status frames still come)."""
    deadline = tap.sim.now + 10.0
    while tap.sim.now < deadline:
        msg = tap.sim.recv(timeout=0.05)
        if msg is not None and msg.arbitration_id != CODEC.encoder_id:
            return msg
    return None


def test_no_encoder_frame_for_200_ms_aborts(three_pieces: PathModel) -> None:
    outcome, tap = replay(three_pieces, after=300, fault=silent_chair)
    assert outcome.outcome == ABORTED
    assert outcome.reason == "no encoder frame for 200 ms"
    abort_time = tap.sent[-1][0]
    assert 0.2 <= abort_time - tap.encoders[-1] <= 0.2 + 0.011
    assert_ends_with_zero(tap)


def test_e_stop_aborts(three_pieces: PathModel) -> None:
    pressed: list[float] = []

    def press(tap: Tap) -> can.Message | None:
        if not pressed:
            tap.sim.set_estop(True)
            pressed.append(tap.sim.now)
        return tap.sim.recv(0.2)

    outcome, tap = replay(three_pieces, after=300, fault=press)
    assert outcome.outcome == ABORTED and "e-stop" in outcome.reason
    assert tap.sent[-1][0] - pressed[0] <= 0.1 + 0.011  # ChairStatus comes at 10 Hz
    assert_ends_with_zero(tap)


def test_ctrl_c_and_sigterm_end_with_zero(three_pieces: PathModel) -> None:
    def interrupt(tap: Tap) -> can.Message | None:
        raise KeyboardInterrupt

    outcome, tap = replay(three_pieces, after=300, fault=interrupt)
    assert outcome.outcome == INTERRUPTED
    assert_ends_with_zero(tap)


def test_an_exception_aborts_and_still_ends_with_zero(three_pieces: PathModel) -> None:
    class BoomError(Exception):
        pass

    def explode(tap: Tap) -> can.Message | None:
        raise BoomError("sensor fell off")

    outcome, tap = replay(three_pieces, after=200, fault=explode)
    assert outcome.outcome == ABORTED
    assert outcome.reason == "internal error: BoomError: sensor fell off"
    assert_ends_with_zero(tap)


def test_a_second_signal_cannot_skip_the_zero() -> None:
    # Ctrl-C as a command sees it (importing sirius_cli.entry, as another test may have done
    # in this process, installs its start-up handler instead)
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with signals_held():
            os.kill(os.getpid(), signal.SIGINT)  # ignored while the zero goes out
            time.sleep(0.05)
        with pytest.raises(KeyboardInterrupt):  # and back to normal afterwards
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1.0)
    finally:
        signal.signal(signal.SIGINT, before)


def test_a_lost_bus_aborts_and_still_commands_zero(three_pieces: PathModel) -> None:
    def lose(tap: Tap) -> can.Message | None:
        raise can.CanOperationError("Network is down")

    outcome, tap = replay(three_pieces, after=250, fault=lose)
    assert outcome.outcome == ABORTED and outcome.reason.startswith("CAN bus failed")
    assert outcome.zero_sent
    assert_ends_with_zero(tap)


def test_a_bus_that_refuses_the_zero_is_reported(three_pieces: PathModel) -> None:
    def lose(tap: Tap) -> can.Message | None:
        def refuse(msg: can.Message, timeout: float | None = None) -> None:
            raise can.CanOperationError("Network is down")

        tap.send = refuse  # type: ignore[method-assign]
        raise can.CanOperationError("Network is down")

    outcome, _ = replay(three_pieces, after=250, fault=lose)
    assert outcome.outcome == ABORTED and not outcome.zero_sent


def test_malformed_encoder_frames_are_counted_not_fatal(three_pieces: PathModel) -> None:
    bad: list[int] = []

    def garble(tap: Tap) -> can.Message | None:
        if not bad:
            bad.append(1)
            return can.Message(arbitration_id=CODEC.encoder_id, data=b"\x00\x01",
                               is_extended_id=False)
        tap.after = None
        return tap.sim.recv(0.2)

    outcome, _ = replay(three_pieces, after=100, fault=garble)
    assert outcome.outcome == COMPLETED and outcome.malformed == 1


def test_states_are_logged_with_truth(three_pieces: PathModel) -> None:
    class Sink:
        def __init__(self) -> None:
            self.states: list[object] = []
            self.events: list[object] = []
            self.truth: list[object] = []

        def add_state(self, s: object) -> None:
            self.states.append(s)

        def add_event(self, e: object) -> None:
            self.events.append(e)

        def add_truth(self, p: object) -> None:
            self.truth.append(p)

    x, y, phi = three_pieces.end_pose
    sim = SimChairBus(pose=f"{x},{y},{phi}")
    sink = Sink()
    recovery = Recovery(three_pieces, PathFollower(CONFIG.gains), CONFIG)
    outcome = run_replay(sim, CODEC, recovery, three_pieces.end_pose, sink,
                         truth=sim.truth, clock=lambda: sim.now)
    sim.shutdown()
    # a true pose beside each state, and the pose where the chair came to rest
    assert len(sink.states) == len(sink.truth) - 1 == outcome.steps
    assert [e.kind for e in sink.events].count("jump") == 2  # type: ignore[attr-defined]
    final = sink.truth[-1]
    assert math.hypot(final.x, final.y) < 0.01  # type: ignore[attr-defined]
