"""On the bus: encoder frame → wheel command latency of a real-time replay, logging included.

Target (issue 14): p99 ≤ 1 ms.

Measured: ``sirius replay``'s loop (:func:`sirius_cli.replay.run_link`, the loop
:func:`~sirius_cli.replay.run_replay` runs over a :class:`~sirius_cli.replay.BusLink`)
recovering a sample recording on the in-process simulated chair in **real time**
(``SimChairBus(clock="real")``, a python-can bus whose frames come at their wall-clock times),
with the run log written as ``sirius replay`` writes it (a
:class:`~sirius_cli.logs.RunLogWriter`
to a temporary file, fed through :class:`~sirius_cli.sink.ProcessSink`, inside
:func:`~sirius_cli.realtime.no_gc_pauses`) and the set-up it makes
(:func:`sirius_cli.trial.load_path`, :func:`~sirius_cli.trial.refuse_failing`,
:func:`~sirius_cli.trial.plan_trial` with the path
follower). As on a real bus, no true pose is logged. A :class:`TimedLink` wraps the
``BusLink`` and, per encoder frame that a command answers, takes

* **handling**: from the return of ``bus.recv`` with the frame to the call of ``bus.send``
  with the answering command (encoded) — the process's own latency;
* of the handling, the time spent in the run log's writes (none since the loop sends the
  command before it logs the step), and the thread's CPU time (the work itself, without
  the preemptions of a loaded machine);
* **whole step**: from that frame's arrival to the loop's next ``bus.recv`` — the command,
  then the logging of the step: how long the loop is away from the bus;
* **end to end**: from the frame's timestamp (the simulated chair's send time, wall clock) to
  that same ``bus.send`` — also the loop's wake-up lateness and any queueing behind a slow
  step. Frames already queued when the loop first reads are counted apart: ``sirius
  replay`` opens the bus, then writes the path into the run log (``add_path``, about 0.3 s
  for ``bathroom.mcap``), so its first frames are that old.

Baseline, in the same run, on a fresh real-time chair: a trivial controller that answers each
encoder frame at once with a zero command through the same ``TimedLink`` (decode, encode,
send; no odometry, no recovery, no log) for as many frames. The ratios recovery / baseline
show the recovery's own cost.

Run: ``.venv/bin/python benchmarks/replay_latency.py [RECORDING] [--repeat N]``
(default ``sample_logs/bathroom.mcap`` once; each repeat is a real-time replay of it).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sirius_cli import foxglove
from sirius_cli.config import SiriusConfig, load_config
from sirius_cli.control import PathFollower
from sirius_cli.logs import RunLogWriter
from sirius_cli.realtime import no_gc_pauses
from sirius_cli.records import Event, ReplayState, TruthPose
from sirius_cli.replay import BusLink, Reading, ReplaySink, run_link
from sirius_cli.sink import ProcessSink
from sirius_cli.trial import load_path, plan_trial, refuse_failing
from sirius_drivers.codec import ChairCodec
from sirius_drivers.simbus import SimChairBus, SimOptions

TARGET_P99 = 1e-3
"""s: the issue's target for the p99 of the latency."""
SAMPLE = Path(__file__).resolve().parent.parent / "sample_logs" / "bathroom.mcap"


@dataclass
class TimedLink:
    """A :class:`~sirius_cli.replay.ChairLink` around a ``BusLink`` that times each encoder
    frame to the command that answers it (perf_counter and wall clock, s).

    ``handling``, ``end_to_end``, ``logging`` (the part of ``handling`` spent in the run log,
    added by :class:`TimedSink`) and ``cpu`` (this thread's CPU time over ``handling``: the
    work without the preemptions of a loaded machine) have one entry per answered frame;
    ``backlog`` tells
    whether that frame was already queued when the loop first called :meth:`receive`.
    """

    inner: BusLink
    handling: list[float] = field(default_factory=list)
    end_to_end: list[float] = field(default_factory=list)
    logging: list[float] = field(default_factory=list)
    cpu: list[float] = field(default_factory=list)
    backlog: list[bool] = field(default_factory=list)
    whole: list[float] = field(default_factory=list)
    logged: float = 0.0
    _answered: float | None = None
    _started: float | None = None
    _arrived: float | None = None
    _stamp: float = 0.0
    _cpu: float = 0.0

    def receive(self, timeout: float) -> Reading | None:
        """The inner link's reading; an encoder frame starts the clock."""
        if self._started is None:
            self._started = time.time()
        if self._answered is not None:
            self.whole.append(time.perf_counter() - self._answered)
            self._answered = None
        reading = self.inner.receive(timeout)
        if reading is not None and reading.counts is not None:
            self._arrived, self._stamp, self.logged = time.perf_counter(), reading.t, 0.0
            self._cpu = time.thread_time()
        return reading

    def command(self, wheel_right: float, wheel_left: float) -> None:
        """``BusLink.command``, split so that the clock stops just before ``bus.send``."""
        msg = self.inner.codec.encode_command(wheel_right, wheel_left)
        if self._arrived is not None:
            self.handling.append(time.perf_counter() - self._arrived)
            self.end_to_end.append(time.time() - self._stamp)
            self.logging.append(self.logged)
            self.cpu.append(time.thread_time() - self._cpu)
            assert self._started is not None
            self.backlog.append(self._stamp < self._started)
            self._answered, self._arrived = self._arrived, None
        self.inner.bus.send(msg)

    def stop(self) -> bool:
        """The inner link's final zero command."""
        return self.inner.stop()


@dataclass
class TimedSink:
    """The run log (a :class:`~sirius_cli.replay.ReplaySink`), each write's time added to
    ``link.logged``."""

    inner: ReplaySink
    link: TimedLink

    def add_state(self, state: ReplayState) -> None:
        start = time.perf_counter()
        self.inner.add_state(state)
        self.link.logged += time.perf_counter() - start

    def add_event(self, event: Event) -> None:
        start = time.perf_counter()
        self.inner.add_event(event)
        self.link.logged += time.perf_counter() - start

    def add_truth(self, pose: TruthPose) -> None:
        start = time.perf_counter()
        self.inner.add_truth(pose)
        self.link.logged += time.perf_counter() - start


def real_time_chair(options: SimOptions) -> SimChairBus:
    """The simulated chair of a trial plan, on a bus in real time (as ``replay --realtime``)."""
    return SimChairBus("sim", pose=options.pose, clock="real", geometry=options.geometry,
                       layout=options.layout, seed=options.seed, params=options.params)


def replay_once(recording: Path, config: SiriusConfig, log_dir: Path) -> tuple[TimedLink, str]:
    """One real-time replay of ``recording`` with its run log; the timings and the outcome."""
    loaded = load_path(recording, config)
    report = refuse_failing(loaded.model, loaded.config, str(recording), force=False)
    plan = plan_trial(loaded.model, loaded.config, PathFollower(loaded.config.gains),
                      tubes=report.tubes)
    bus = real_time_chair(plan.chair)
    link = TimedLink(BusLink(bus, ChairCodec(loaded.config.can)))
    writer = RunLogWriter(log_dir / "run.mcap", {"source_recording": str(recording)})
    writer.add_path(foxglove.path_poses(loaded.model), foxglove.stop_poses(loaded.model))
    sink = ProcessSink(writer, realtime=True)
    try:
        with no_gc_pauses():
            outcome = run_link(link, plan.recovery, plan.start, TimedSink(sink, link),
                               clock=lambda: bus.now)
    finally:
        bus.shutdown()
    failure = sink.close(outcome.outcome, outcome.reason)
    if failure is not None:
        raise failure
    return link, f"{outcome.outcome} ({outcome.reason}), {outcome.steps} steps"


def baseline(options: SimOptions, codec: ChairCodec, frames: int) -> TimedLink:
    """The trivial controller: each encoder frame answered at once with zero, ``frames`` times."""
    bus = real_time_chair(options)
    link = TimedLink(BusLink(bus, codec))
    try:
        while len(link.handling) < frames:
            reading = link.receive(0.2)
            if reading is not None and reading.counts is not None:
                link.command(0.0, 0.0)
    finally:
        link.stop()
        bus.shutdown()
    return link


def row(name: str, seconds: list[float], base: list[float]) -> str:
    """p50, p99, p99.9 and max in ms, and the ratios to the baseline's."""
    q = (50.0, 99.0, 99.9, 100.0)
    ours, theirs = np.percentile(seconds, q) * 1e3, np.percentile(base, q) * 1e3
    figures = "  ".join(f"{v:7.3f}" for v in ours)
    ratios = "  ".join(f"{a / b:6.1f}x" for a, b in zip(ours, theirs, strict=True))
    return f"  {name:<24}{figures}   ratio {ratios}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recording", nargs="?", type=Path, default=SAMPLE)
    parser.add_argument("--repeat", type=int, default=1, help="real-time replays of it")
    args = parser.parse_args()
    config = load_config(None, {})
    with tempfile.TemporaryDirectory() as tmp:
        runs = [replay_once(args.recording, config, Path(tmp)) for _ in range(args.repeat)]
    links = [link for link, _ in runs]
    handling = [s for link in links for s in link.handling]
    logging = [s for link in links for s in link.logging]
    cpu = [s for link in links for s in link.cpu]
    queued = [s for link in links for s, old in zip(link.end_to_end, link.backlog, strict=True)
              if old]
    live = [s for link in links for s, old in zip(link.end_to_end, link.backlog, strict=True)
            if not old]
    loaded = load_path(args.recording, config)
    plan = plan_trial(loaded.model, loaded.config, PathFollower(loaded.config.gains))
    base = baseline(plan.chair, ChairCodec(loaded.config.can), len(handling))
    base_live = [s for s, old in zip(base.end_to_end, base.backlog, strict=True) if not old]
    p99 = float(np.percentile(handling, 99.0))
    print(f"real-time replay of {args.recording.name} x{args.repeat} on SimChairBus(clock=real),"
          f" run log written: {'; '.join(what for _, what in runs)}")
    print(f"  {len(handling)} encoder frame -> command pairs; baseline (zero at once): "
          f"{len(base.handling)}; load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}"
          f" on {os.cpu_count()} cores")
    print(f"  {'latency, ms':<24}{'p50':>7}  {'p99':>7}  {'p99.9':>7}  {'max':>7}")
    print(row("recovery: handling", handling, base.handling))
    print(row("  of which the run log", logging, base.handling))
    print(row("  its CPU time", cpu, base.cpu))
    whole = [s for link in links for s in link.whole]
    print(row("recovery: whole step", whole, base.handling))
    print(row("recovery: end to end", live, base_live))
    print(row("baseline: handling", base.handling, base.handling))
    print(row("baseline: end to end", base_live, base_live))
    print(row("baseline: CPU time", base.cpu, base.cpu))
    if queued:
        print(f"  end to end leaves out {len(queued)} frame(s) queued before the loop's first "
              f"recv (oldest {max(queued) * 1e3:.0f} ms): the bus is open while the path is "
              "written to the run log")
    verdict = "PASS" if p99 <= TARGET_P99 else "FAIL"
    print(f"  target p99 handling <= {TARGET_P99 * 1e3:g} ms: {p99 * 1e3:.3f} ms  {verdict}")


if __name__ == "__main__":
    main()
