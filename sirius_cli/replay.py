"""The replay loop: encoder frames in, recovery steps, wheel-speed commands out (docs/design.md §8).

:func:`run_replay` drives a :class:`~sirius_cli.recovery.Recovery` from a python-can bus. It
is paced by the chair's ``EncoderCounts`` frames: each one updates the odometry, runs one
control step and sends one ``WheelSpeedCmd``. The safety supervisor's bus-side guards live
here:

- the **last frame sent is always a zero wheel-speed command** — on completion, on an
  abort, on Ctrl-C / SIGTERM (which reach the loop as :class:`KeyboardInterrupt`), on any
  exception and on a lost bus (a send that fails is reported, not hidden);
- **no encoder frame for** ``encoder_timeout`` (200 ms) aborts;
- a ``ChairStatus`` frame with the **e-stop** flag aborts;
- the path-side guards (error limits, d_q ≥ 2K_φ, uniqueness) come from the recovery.

The loop measures time with a ``clock`` callable: ``time.monotonic`` on a real bus, the
simulated chair's own clock on the in-process chair (so a replay in simulated time obeys
the same 200 ms rule in simulated seconds).

The loop itself (:func:`run_link`) talks to the chair through a :class:`ChairLink`: decoded
readings in, wheel-speed commands out. :class:`BusLink` is the link over a python-can bus;
the batch engine (:mod:`sirius_cli.batch`) drives the same loop, guards included, over a
bus-free link to the simulated chair.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

import can

from sirius_cli.bus import signals_held
from sirius_cli.decimate import Unwrapper
from sirius_cli.engine import ABORTED, ARRIVED, COMPLETED, INTERRUPTED, Recovery
from sirius_cli.errors import FrameError, ReplayAbort
from sirius_cli.odometry import Odometer
from sirius_cli.records import Event, ReplayState, TruthPose
from sirius_cli.recovery import StepOutput
from sirius_drivers.codec import ChairCodec

Pose = tuple[float, float, float]



REST_WAIT = 3.0
"""s: after the recovery ended, how long the loop waits at most for the wheels to stand
still (sending zero commands), to report where the chair came to rest."""
STILL_TIME = 0.3
"""s: the wheels stand still when no encoder count changed for this long."""


_STATE_FIELDS = tuple(f.name for f in dataclasses.fields(ReplayState))


def timeout_reason(timeout: float) -> str:
    """The abort reason of the encoder timeout (``timeout`` in s)."""
    return f"no encoder frame for {timeout * 1e3:.0f} ms"


class ReplaySink(Protocol):
    """Where a replay's states and events go (a :class:`~sirius_cli.logs.RunLogWriter`)."""

    def add_state(self, state: ReplayState) -> None: ...
    def add_event(self, event: Event) -> None: ...
    def add_truth(self, pose: TruthPose) -> None: ...


class Reading(NamedTuple):
    """One frame from the chair, decoded: what the replay loop acts on.

    ``t``: the frame's timestamp, s. ``counts``: (N_R, N_L) of an ``EncoderCounts`` frame as
    on the bus (int32, unwrapped by the loop); ``None`` for any other frame. ``estop``: a
    ``ChairStatus`` frame with the e-stop flag set. ``malformed``: a chair frame that did not
    decode (counted, otherwise ignored).
    """

    t: float
    counts: tuple[int, int] | None = None
    estop: bool = False
    malformed: bool = False


class ChairLink(Protocol):
    """How the replay loop reaches the chair: readings in, wheel-speed commands out."""

    def receive(self, timeout: float) -> Reading | None:
        """The next reading within ``timeout`` seconds (of the loop's clock), else ``None``."""
        ...

    def command(self, wheel_right: float, wheel_left: float) -> None:
        """Send a wheel-speed command, rad/s."""
        ...

    def stop(self) -> bool:
        """Command zero wheel speed; False when that could not be sent."""
        ...


@dataclass
class BusLink:
    """:class:`ChairLink` over a python-can bus with the chair's frame layout ``codec``."""

    bus: can.BusABC
    codec: ChairCodec

    def receive(self, timeout: float) -> Reading | None:
        """The next frame, decoded (other frames give a reading without counts)."""
        msg = self.bus.recv(timeout=timeout)
        if msg is None:
            return None
        try:
            if msg.arbitration_id == self.codec.status_id:
                return Reading(msg.timestamp, estop=self.codec.decode_status(msg).estop)
            if msg.arbitration_id == self.codec.encoder_id:
                return Reading(msg.timestamp, counts=self.codec.decode_counts(msg))
        except FrameError:
            return Reading(msg.timestamp, malformed=True)
        return Reading(msg.timestamp)

    def command(self, wheel_right: float, wheel_left: float) -> None:
        """Send one ``WheelSpeedCmd`` frame."""
        self.bus.send(self.codec.encode_command(wheel_right, wheel_left))

    def stop(self) -> bool:
        """Send a zero ``WheelSpeedCmd``; False when the bus refused it."""
        return _send_zero(self.bus, self.codec)


@dataclass
class ReplayOutcome:
    """How a replay ended and what it measured.

    ``outcome`` is ``completed``, ``aborted`` or ``interrupted``; ``reason`` says why it
    stopped; ``steps`` counts control steps; ``max_e_y`` is max |e_y| (m); ``pose`` the last
    odometry pose — where the chair came to rest once a step ended the recovery, ``rested``
    telling whether the wheels did stand still within ``REST_WAIT`` and ``rest_truth`` the
    simulated chair's true pose then (``None`` on a real bus); ``duration`` the
    replay's length in bus time (s, to its last control step); ``zero_sent`` whether the
    final zero wheel-speed command went out.
    """

    outcome: str = INTERRUPTED
    reason: str = ""
    steps: int = 0
    jumps: int = 0
    max_e_y: float = 0.0
    pose: Pose = (math.nan, math.nan, math.nan)
    duration: float = 0.0
    zero_sent: bool = False
    rested: bool = False
    rest_truth: Pose | None = None
    malformed: int = 0
    events: list[Event] = field(default_factory=list)


@dataclass
class _Loop:
    """Mutable state of one run of :func:`run_link`."""

    link: ChairLink
    recovery: Recovery
    start_pose: Pose
    sink: ReplaySink | None
    truth: Callable[[], TruthPose] | None
    clock: Callable[[], float]
    outcome: ReplayOutcome = field(default_factory=ReplayOutcome)
    unwrap: Unwrapper = field(default_factory=Unwrapper)
    odometer: Odometer | None = None
    t0: float | None = None

    def on_encoder(self, timestamp: float, counts: tuple[int, int]) -> StepOutput:
        n_right, n_left = self.unwrap.push(*counts)
        if self.odometer is None:
            geometry = self.recovery.config.geometry
            self.odometer = Odometer(geometry, self.start_pose, n_right, n_left)
            self.t0 = timestamp
        pose = self.odometer.update(n_right, n_left)
        assert self.t0 is not None
        t = timestamp - self.t0
        c = self.recovery.config.geometry.counts_per_rad
        out = self.recovery.step(t, pose, (n_right / c, n_left / c))
        if not out.done:  # the command first: logging must not delay the chair
            self.link.command(out.wheel_right, out.wheel_left)
        self.record(t, pose, out)
        return out

    def record(self, t: float, pose: Pose, out: StepOutput) -> None:
        o = self.outcome
        o.steps += 1
        o.pose, o.duration, o.jumps = pose, t, self.recovery.jumps
        state = out.state
        finite = state is not None and all(math.isfinite(getattr(state, name))
                                           for name in _STATE_FIELDS)
        if out.state is not None and finite:
            o.max_e_y = max(o.max_e_y, abs(out.state.e_y))
        o.events.extend(out.events)
        if self.sink is None:
            return
        if out.state is not None and finite:  # a non-finite state aborted; its event says so
            self.sink.add_state(out.state)
        for event in out.events:
            self.sink.add_event(event)
        if self.truth is not None:
            true = self.truth()
            self.sink.add_truth(TruthPose(t, true.x, true.y, true.phi))

    def event(self, kind: str, detail: str) -> None:
        t = self.outcome.duration
        event = Event(t, kind, detail)
        self.outcome.events.append(event)
        if self.sink is not None:
            self.sink.add_event(event)

    def abort(self, reason: str) -> None:
        self.outcome.outcome, self.outcome.reason = ABORTED, reason
        self.event("abort", reason)


def run_replay(
    bus: can.BusABC,
    codec: ChairCodec,
    recovery: Recovery,
    start_pose: Pose,
    sink: ReplaySink | None = None,
    *,
    truth: Callable[[], TruthPose] | None = None,
    clock: Callable[[], float] = time.monotonic,
) -> ReplayOutcome:
    """Replay ``recovery`` on ``bus`` until it ends, aborts, or is interrupted.

    Parameters
    ----------
    bus
        An open python-can bus with the chair on it.
    codec
        The chair's frame layout.
    recovery
        The recovery state machine (path, controller, configuration).
    start_pose
        The chair's pose at the first encoder frame (odometry origin), m, m, rad.
    sink
        Receives every state and event (the run log), or ``None``.
    truth
        Returns the simulated chair's true pose, logged beside each state, or ``None``.
    clock
        Seconds, for the encoder timeout: the bus's own time base.

    Returns
    -------
    ReplayOutcome
        Never raises: a bus failure, an interruption and an unexpected exception are
        outcomes (the last an abort naming the exception), each after the zero command.
    """
    return run_link(BusLink(bus, codec), recovery, start_pose, sink, truth=truth, clock=clock)


def run_link(
    link: ChairLink,
    recovery: Recovery,
    start_pose: Pose,
    sink: ReplaySink | None = None,
    *,
    truth: Callable[[], TruthPose] | None = None,
    clock: Callable[[], float] = time.monotonic,
) -> ReplayOutcome:
    """:func:`run_replay` over any :class:`ChairLink` (same loop, same guards)."""
    loop = _Loop(link, recovery, start_pose, sink, truth, clock)
    try:
        _serve(loop)
    except KeyboardInterrupt:
        loop.outcome.outcome, loop.outcome.reason = INTERRUPTED, "interrupted by a signal"
        loop.event("abort", "interrupted by a signal")
    except can.CanError as exc:
        loop.abort(f"CAN bus failed: {exc}")
    except ReplayAbort as exc:  # the sink (run log) cannot keep up or cannot write
        loop.abort(str(exc))
    except Exception as exc:  # a bug or a failed log write must still stop the chair, and say so
        loop.abort(f"internal error: {type(exc).__name__}: {exc}")
    finally:
        with signals_held():  # a second Ctrl-C must not skip the zero
            loop.outcome.zero_sent = link.stop()
    return loop.outcome


def _serve(loop: _Loop) -> None:
    """Read frames and step until the recovery is done or a bus-side guard trips."""
    timeout = loop.recovery.tuning.encoder_timeout
    deadline = loop.clock() + timeout
    while True:
        reading = loop.link.receive(max(deadline - loop.clock(), 0.0))
        if reading is None or loop.clock() > deadline:
            loop.abort(timeout_reason(timeout))
            return
        if reading.malformed:
            loop.outcome.malformed += 1
            continue
        if reading.estop:
            loop.abort("the chair reported an e-stop")
            return
        if reading.counts is None:
            continue
        out = loop.on_encoder(reading.t, reading.counts)
        deadline = loop.clock() + timeout
        if out.done:
            loop.outcome.outcome = ABORTED if out.abort else COMPLETED
            loop.outcome.reason = out.abort or ARRIVED
            _settle(loop)
            return


def _settle(loop: _Loop) -> None:
    """Command zero and watch the encoders until the wheels stand still (``STILL_TIME``
    without a count changing) or ``REST_WAIT`` has passed; the pose then is where the chair
    came to rest (the outcome's ``pose``; the simulated chair's true pose is logged). The
    zero is sent once here and once more as the loop's last frame: the chair's own watchdog
    holds it in between."""
    loop.link.command(0.0, 0.0)
    start = loop.clock()
    counts, still_since = (loop.unwrap.n_right, loop.unwrap.n_left), start
    rest_t = loop.outcome.duration
    while loop.clock() - start < REST_WAIT:
        reading = loop.link.receive(max(start + REST_WAIT - loop.clock(), 0.0))
        if reading is None:
            break
        if reading.counts is None:
            continue
        assert loop.t0 is not None
        rest_t = reading.t - loop.t0
        now = loop.unwrap.push(*reading.counts)
        if now != counts:
            counts, still_since = now, loop.clock()
            assert loop.odometer is not None
            loop.outcome.pose = loop.odometer.update(*now)
        elif loop.clock() - still_since >= STILL_TIME:
            break
    loop.outcome.rested = loop.clock() - still_since >= STILL_TIME
    if loop.truth is not None:
        true = loop.truth()
        loop.outcome.rest_truth = (true.x, true.y, true.phi)
        if loop.sink is not None:
            loop.sink.add_truth(TruthPose(rest_t, true.x, true.y, true.phi))


def _send_zero(bus: can.BusABC, codec: ChairCodec) -> bool:
    """Command zero wheel speed; False when the bus refused it."""
    try:
        bus.send(codec.encode_command(0.0, 0.0))
    except (can.CanError, OSError, ValueError):
        return False
    return True
