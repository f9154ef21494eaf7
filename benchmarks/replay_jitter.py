"""Benchmark: the replay's command period on a bus with a CPU hog beside it (issue 16 item 8).

Target: command period p99.9 ≤ 12 ms, and no encoder-timeout abort, with the run log
written off the control path (:class:`sirius_cli.sink.ProcessSink`, no GC pauses).

Set-up
    Everything runs inside a network namespace made here (python-can ``udp_multicast`` on
    its loopback only; removed at the end) — the script re-runs itself under
    ``ip netns exec``. Per replay a fresh ``sirius sim`` process (the chair, 100 Hz encoder
    frames in real time) is started at the recording's end pose; the replay runs in this
    process over a udp_multicast bus with the loop of ``sirius replay``
    (:func:`sirius_cli.replay.run_link` on a :class:`~sirius_cli.replay.BusLink`) and its
    run log written to a temporary folder. Beside them, one busy-looping process per CPU
    (the hog) runs for the whole benchmark.

Variants (interleaved per round, so machine noise is shared)
    ``direct``     — the run log written in the loop (:class:`~sirius_cli.logs.RunLogWriter`
                     as the sink, the GC on): the baseline, how replay ran before.
    ``process``    — :class:`~sirius_cli.sink.ProcessSink` (a writer process) and
                     :func:`~sirius_cli.realtime.no_gc_pauses` (``sirius replay``'s default).
    ``fifo``       — ``process`` plus ``SCHED_FIFO`` priority 50 and locked memory for the
                     loop (``sirius replay --rt-priority 50``), where permitted.

The chair: ``sirius sim`` stands for the chair's hardware, whose encoder frames come at
100 Hz whatever the host does, so it runs under ``chrt -f 60`` (set
``SIRIUS_BENCH_CHAIR_FIFO=0`` to load it like everything else). It still shares the host:
when its frame comes late, so does the command that answers it.

Figures: the period between consecutive wheel-speed commands as sent (``time.perf_counter``
around ``bus.send``), its p50, p99, p99.9 and max over all replays of a variant; replays
aborted (any reason) and their reasons; the ratio of each variant's p99.9 to the
baseline's, measured in the same run. Then where the late periods (> 12 ms) come from: the
chair's frame gap (kernel receive stamps of consecutive encoder frames: the chair was late)
against the loop's own latency (frame stamped by the kernel → its command sent: wake-up,
the step, the send); the one-minute load average and the host's steal time (the
hypervisor running something else on our virtual CPUs, ``/proc/stat``) per variant.

Run (root, for the namespace): ``.venv/bin/python benchmarks/replay_jitter.py [ROUNDS]``
(default 3 rounds; ``20`` for the issue's 20 consecutive replays per variant).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import tempfile
import time
import uuid
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass, field
from pathlib import Path

import can
import numpy as np
from can.interfaces.udp_multicast import UdpMulticastBus

from sirius_cli.config import load_config
from sirius_cli.control import PathFollower
from sirius_cli.logs import RunLogWriter
from sirius_cli.realtime import fifo_scheduling, no_gc_pauses
from sirius_cli.replay import ABORTED, BusLink, Reading, ReplayOutcome, ReplaySink, run_link
from sirius_cli.sink import ProcessSink
from sirius_cli.trial import load_path, plan_trial
from sirius_drivers.codec import ChairCodec

GROUP = UdpMulticastBus.DEFAULT_GROUP_IPv4
SIRIUS = [sys.executable, "-m", "sirius_cli"]
VARIANTS = tuple(os.environ.get("SIRIUS_BENCH_VARIANTS", "direct,process,fifo").split(","))
"""The variants run (``SIRIUS_BENCH_VARIANTS``, comma-separated; the first is the base)."""
TARGET_MS = 12.0
RAW = os.environ.get("SIRIUS_BENCH_RAW", "")
"""A folder that keeps each replay's raw timings (``ROUND-VARIANT.npz``: the lists of
:class:`TimedLink`) and its run log."""
CHAIR_PREFIX = ["chrt", "-f", "60"] if os.environ.get("SIRIUS_BENCH_CHAIR_FIFO", "1") == "1" \
    else []
"""The simulated chair stands for hardware, whose 100 Hz does not suffer the host's load:
it runs under SCHED_FIFO 60 (``SIRIUS_BENCH_CHAIR_FIFO=0``: normal scheduling, so the
figures include the chair's own jitter)."""


class TimedLink(BusLink):
    """:class:`BusLink` that notes when each wheel-speed command went out, and the kernel's
    receive stamp of the encoder frame it answers."""

    sent: list[float]
    """perf_counter at each command sent, s."""
    sent_wall: list[float]
    """time.time at each command sent, s (the clock of the kernel's receive stamps)."""
    frame: list[float]
    """The receive stamp of the last encoder frame before each command, s."""
    sched: list[tuple[int, int]]
    """The loop thread's CPU time and run-queue wait so far at each command, ns
    (``/proc/thread-self/schedstat``)."""
    _stamp: float = math.nan
    _schedstat: int = -1

    def receive(self, timeout: float) -> Reading | None:
        """Receive, noting an encoder frame's kernel receive stamp."""
        reading = super().receive(timeout)
        if reading is not None and reading.counts is not None:
            self._stamp = reading.t
        return reading

    def command(self, wheel_right: float, wheel_left: float) -> None:
        """Send, then note the time."""
        super().command(wheel_right, wheel_left)
        self.sent.append(time.perf_counter())
        self.sent_wall.append(time.time())
        self.frame.append(self._stamp)
        if self._schedstat < 0:  # opened by the loop's thread: its own figures
            self._schedstat = os.open("/proc/thread-self/schedstat", os.O_RDONLY)
        on_cpu, waited, _ = os.pread(self._schedstat, 64, 0).split()
        self.sched.append((int(on_cpu), int(waited)))

    def close(self) -> None:
        """Close the schedstat file."""
        if self._schedstat >= 0:
            os.close(self._schedstat)
            self._schedstat = -1


def _wait_for_chair(bus: can.BusABC, codec: ChairCodec, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = bus.recv(0.5)
        if msg is not None and msg.arbitration_id == codec.encoder_id:
            return
    raise SystemExit("the simulated chair never sent an encoder frame")


def one_replay(recording: Path, variant: str, folder: Path) -> tuple[TimedLink, ReplayOutcome]:
    """One replay of ``recording`` against a fresh ``sirius sim``: the timings, the outcome."""
    config = load_config(None)
    loaded = load_path(recording, config)
    plan = plan_trial(loaded.model, loaded.config, PathFollower(loaded.config.gains))
    x, y, phi = plan.start
    sim = subprocess.Popen([*CHAIR_PREFIX, *SIRIUS, "sim", "-i", "udp_multicast", "-c", GROUP,
                            "--pose", f"{x!r},{y!r},{phi!r}"],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    bus = can.Bus(interface="udp_multicast", channel=GROUP, receive_own_messages=False)
    codec = ChairCodec(loaded.config.can)
    link = TimedLink(bus, codec)
    link.sent, link.sent_wall, link.frame, link.sched = [], [], [], []
    try:
        _wait_for_chair(bus, codec)
        writer = RunLogWriter(Path(RAW or folder) / f"{variant}.{uuid.uuid4().hex[:6]}.run.mcap",
                              {})
        sink: ReplaySink = writer if variant == "direct" else ProcessSink(writer)
        gc_off: AbstractContextManager[None] = nullcontext() if variant == "direct" \
            else no_gc_pauses()
        with fifo_scheduling(50 if variant == "fifo" else None), gc_off:
            while bus.recv(0.0) is not None:  # as `sirius replay`, which opens the bus now
                pass
            outcome = run_link(link, plan.recovery, plan.start, sink)
        if isinstance(sink, ProcessSink):
            sink.close(outcome.outcome, outcome.reason)
        else:
            writer.set_outcome(outcome.outcome, outcome.reason)
            writer.close()
    finally:
        link.close()
        bus.shutdown()
        sim.terminate()
        sim.wait(10)
    return link, outcome


def _hogs() -> list[subprocess.Popen[bytes]]:
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"])
            for _ in range(os.cpu_count() or 1)]


def _figures(values_ms: np.ndarray) -> dict[str, float]:
    return {"p50": float(np.percentile(values_ms, 50)),
            "p99": float(np.percentile(values_ms, 99)),
            "p99.9": float(np.percentile(values_ms, 99.9)),
            "max": float(values_ms.max()),
            "over": float((values_ms > TARGET_MS).mean() * 100)}


def _steal_s() -> float:
    """The host's steal time summed over our CPUs so far, s (``/proc/stat``)."""
    with open("/proc/stat") as stat:
        fields = stat.readline().split()
    return int(fields[8]) / os.sysconf("SC_CLK_TCK")


@dataclass
class Tally:
    """One variant's figures over all its replays."""

    periods: list[float] = field(default_factory=list)
    """ms between consecutive commands."""
    gaps: list[float] = field(default_factory=list)
    """ms between the encoder frames those commands answer (the chair's own period)."""
    latency: list[float] = field(default_factory=list)
    """ms from an encoder frame's kernel stamp to its command sent (the loop's own)."""
    on_cpu: list[float] = field(default_factory=list)
    """ms the loop thread ran between consecutive commands."""
    waited: list[float] = field(default_factory=list)
    """ms the loop thread waited for a CPU (runnable, not running) between them."""
    aborts: list[str] = field(default_factory=list)
    loads: list[float] = field(default_factory=list)
    steal: list[float] = field(default_factory=list)
    """s of steal time per replay (both CPUs)."""
    commands: int = 0

    def add(self, link: TimedLink) -> None:
        sent, wall, frame = (np.array(a) for a in (link.sent, link.sent_wall, link.frame))
        self.periods.extend(np.diff(sent) * 1e3)
        self.gaps.extend(np.diff(frame) * 1e3)
        self.latency.extend((wall - frame) * 1e3)
        sched = np.diff(np.array(link.sched, dtype=float), axis=0) / 1e6
        self.on_cpu.extend(sched[:, 0])
        self.waited.extend(sched[:, 1])
        self.commands += len(sent)

    def late(self) -> tuple[int, int, int, int]:
        """Periods over the target, by cause: the chair's frame came late; else the loop
        was late, and most of its extra time it (a) waited for a CPU in this system's run
        queue, (b) ran, or (c) neither — the host: a virtual CPU taken away (steal) or
        interrupts."""
        period, gap = np.array(self.periods), np.array(self.gaps)
        over = period > TARGET_MS
        chair = over & (gap > TARGET_MS)
        extra = period - gap
        waited = ~chair & over & (np.array(self.waited) >= extra / 2)
        ran = ~chair & over & ~waited & (np.array(self.on_cpu) >= extra / 2)
        host = over & ~chair & ~waited & ~ran
        return int(chair.sum()), int(waited.sum()), int(ran.sum()), int(host.sum())


def measure(rounds: int, recording: Path, folder: Path) -> None:
    """Interleaved rounds of every variant with the hog running; print the tables."""
    unknown = set(VARIANTS) - {"direct", "process", "fifo"}
    if unknown:
        raise SystemExit(f"SIRIUS_BENCH_VARIANTS: unknown variant(s) {', '.join(sorted(unknown))}")
    tally = {v: Tally() for v in VARIANTS}
    with fifo_scheduling(50) as note:
        fifo_ok = "not permitted" not in note and "not supported" not in note
    print(f"SCHED_FIFO here: {note or 'n/a'}")
    print(f"the chair (sirius sim): {' '.join(CHAIR_PREFIX) or 'normal scheduling'}")
    hogs = _hogs()
    print(f"CPU hog: {len(hogs)} busy process(es); {rounds} round(s) of {', '.join(VARIANTS)}")
    try:
        for r in range(rounds):
            for variant in VARIANTS:
                if variant == "fifo" and not fifo_ok:
                    continue
                steal = _steal_s()
                link, outcome = one_replay(recording, variant, folder)
                t = tally[variant]
                t.steal.append(_steal_s() - steal)
                t.loads.append(os.getloadavg()[0])
                t.add(link)
                if RAW:
                    np.savez(Path(RAW) / f"{r + 1}-{variant}.npz", sent=link.sent,
                             sent_wall=link.sent_wall, frame=link.frame, sched=link.sched)
                if outcome.outcome == ABORTED:
                    t.aborts.append(outcome.reason)
                print(f"  round {r + 1} {variant:8s}: {outcome.outcome} ({outcome.reason}); "
                      f"{len(link.sent)} commands, max period "
                      f"{max(np.diff(link.sent)) * 1e3:.1f} ms, load {t.loads[-1]:.1f}, "
                      f"steal {t.steal[-1] * 1e3:.0f} ms", flush=True)
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()
    _report(tally, rounds)


def _report(tally: dict[str, Tally], rounds: int) -> None:
    done = [v for v in VARIANTS if tally[v].periods]
    base = _figures(np.array(tally[done[0]].periods))["p99.9"]
    print(f"\ncommand period, ms (target p99.9 ≤ {TARGET_MS:g} ms, beside a CPU hog)")
    print(f"{'variant':9s} {'p50':>6s} {'p99':>6s} {'p99.9':>6s} {'max':>7s} "
          f"{'>12ms %':>8s} {'aborts':>7s} {'p99.9/base':>10s} {'commands':>8s}")
    for variant in done:
        t = tally[variant]
        f = _figures(np.array(t.periods))
        print(f"{variant:9s} {f['p50']:6.2f} {f['p99']:6.2f} {f['p99.9']:6.2f} {f['max']:7.2f} "
              f"{f['over']:8.3f} {len(t.aborts):3d}/{rounds:<3d} {f['p99.9'] / base:10.2f} "
              f"{t.commands:8d}")
        for reason in sorted(set(t.aborts)):
            print(f"    abort: {reason}")
    print("\nwhere it comes from, ms: the chair's frame gap; the loop's latency (the frame's "
          "kernel stamp → its command sent)")
    print("periods > 12 ms by cause: the chair's frame late | the loop late: waited for a CPU "
          "/ ran / neither (the host)")
    print(f"{'variant':9s} {'gap p99.9':>9s} {'gap max':>8s} {'lat p50':>8s} {'lat p99.9':>9s} "
          f"{'lat max':>8s} {'chair':>6s} {'wait':>5s} {'ran':>5s} {'host':>5s} {'load':>9s} "
          f"{'steal/run':>9s}")
    for variant in done:
        t = tally[variant]
        g, lat = _figures(np.array(t.gaps)), _figures(np.array(t.latency))
        chair, waited, ran, host = t.late()
        print(f"{variant:9s} {g['p99.9']:9.2f} {g['max']:8.2f} {lat['p50']:8.2f} "
              f"{lat['p99.9']:9.2f} {lat['max']:8.2f} {chair:6d} {waited:5d} {ran:5d} "
              f"{host:5d} {min(t.loads):4.1f}-{max(t.loads):<4.1f} "
              f"{np.mean(t.steal) * 1e3:6.0f} ms")


def _record(folder: Path) -> Path:
    out = folder / "corridor.mcap"
    subprocess.run([*SIRIUS, "record", "--script", "corridor", "-o", str(out)], check=True,
                   stdout=subprocess.DEVNULL)
    return out


def main() -> None:
    """Make the namespace and re-run inside it; inside, measure."""
    rounds = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    if os.environ.get("SIRIUS_BENCH_NETNS"):
        with tempfile.TemporaryDirectory() as tmp:
            folder = Path(tmp)
            measure(rounds, _record(folder), folder)
        return
    name = f"sirius-bench-{uuid.uuid4().hex[:8]}"
    made = subprocess.run(["ip", "netns", "add", name], capture_output=True, text=True,
                          check=False)
    if made.returncode != 0:
        raise SystemExit(f"cannot create a network namespace: {made.stderr.strip()}")
    try:
        subprocess.run(["ip", "-n", name, "link", "set", "lo", "up"], check=True)
        subprocess.run(["ip", "-n", name, "route", "add", "224.0.0.0/4", "dev", "lo"],
                       check=True)
        env = {**os.environ, "SIRIUS_BENCH_NETNS": "1"}
        subprocess.run(["ip", "netns", "exec", name, sys.executable, __file__, str(rounds)],
                       check=True, env=env)
    finally:
        subprocess.run(["ip", "netns", "delete", name], check=False)


if __name__ == "__main__":
    main()
