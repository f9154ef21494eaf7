"""Benchmark: the replay's command period on a bus with a CPU hog beside it (issue 16 item 8).

Target: command period p99.9 ≤ 12 ms, and no encoder-timeout abort, with the run log
written off the control path (:class:`sirius_cli.sink.ThreadedSink`, no GC pauses).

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
    ``threaded``   — :class:`~sirius_cli.sink.ThreadedSink` and
                     :func:`~sirius_cli.realtime.no_gc_pauses` (``sirius replay``'s default).
    ``fifo``       — ``threaded`` plus ``SCHED_FIFO`` priority 50 for the loop thread
                     (``sirius replay --rt-priority 50``), where permitted.

The chair: ``sirius sim`` stands for the chair's hardware, whose encoder frames come at
100 Hz whatever the host does, so it runs under ``chrt -f 60`` (set
``SIRIUS_BENCH_CHAIR_FIFO=0`` to load it like everything else).

Figures: the period between consecutive wheel-speed commands as sent (``time.perf_counter``
around ``bus.send``), its p50, p99, p99.9 and max over all replays of a variant; replays
aborted (any reason) and their reasons; the loop's own latency (encoder frame received →
its command sent); and the ratio of each variant's p99.9 to the
baseline's, measured in the same run.

Run (root, for the namespace): ``.venv/bin/python benchmarks/replay_jitter.py [ROUNDS]``
(default 3 rounds; ``20`` for the issue's 20 consecutive replays per variant).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
import uuid
from contextlib import AbstractContextManager, nullcontext
from pathlib import Path

import can
import numpy as np
from can.interfaces.udp_multicast import UdpMulticastBus

from sirius_cli.config import load_config
from sirius_cli.control import PathFollower
from sirius_cli.logs import RunLogWriter
from sirius_cli.realtime import fifo_scheduling, no_gc_pauses
from sirius_cli.replay import ABORTED, BusLink, Reading, ReplayOutcome, ReplaySink, run_link
from sirius_cli.sink import ThreadedSink
from sirius_cli.trial import load_path, plan_trial
from sirius_drivers.codec import ChairCodec

GROUP = UdpMulticastBus.DEFAULT_GROUP_IPv4
SIRIUS = [sys.executable, "-m", "sirius_cli"]
VARIANTS = ("direct", "threaded", "fifo")
TARGET_MS = 12.0
CHAIR_PREFIX = ["chrt", "-f", "60"] if os.environ.get("SIRIUS_BENCH_CHAIR_FIFO", "1") == "1" \
    else []
"""The simulated chair stands for hardware, whose 100 Hz does not suffer the host's load:
it runs under SCHED_FIFO 60 (``SIRIUS_BENCH_CHAIR_FIFO=0``: normal scheduling, so the
figures include the chair's own jitter)."""


class TimedLink(BusLink):
    """:class:`BusLink` that notes when each wheel-speed command went out, and how long
    after its encoder frame was received (the loop's own latency)."""

    sent: list[float]
    latency: list[float]
    _got: float = 0.0

    def receive(self, timeout: float) -> Reading | None:
        """Receive, noting when an encoder frame arrived."""
        reading = super().receive(timeout)
        if reading is not None and reading.counts is not None:
            self._got = time.perf_counter()
        return reading

    def command(self, wheel_right: float, wheel_left: float) -> None:
        """Send, then note the time."""
        super().command(wheel_right, wheel_left)
        now = time.perf_counter()
        self.sent.append(now)
        self.latency.append(now - self._got)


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
    try:
        _wait_for_chair(bus, codec)
        while bus.recv(0.0) is not None:  # start from a drained receive queue
            pass
        writer = RunLogWriter(folder / f"{variant}.{uuid.uuid4().hex[:6]}.run.mcap", {})
        sink: ReplaySink = writer if variant == "direct" else ThreadedSink(writer)
        link = TimedLink(bus, codec)
        link.sent, link.latency = [], []
        gc_off: AbstractContextManager[None] = nullcontext() if variant == "direct" \
            else no_gc_pauses()
        with fifo_scheduling(50 if variant == "fifo" else None), gc_off:
            outcome = run_link(link, plan.recovery, plan.start, sink)
        if isinstance(sink, ThreadedSink):
            sink.close(outcome.outcome, outcome.reason)
        else:
            writer.set_outcome(outcome.outcome, outcome.reason)
            writer.close()
    finally:
        bus.shutdown()
        sim.terminate()
        sim.wait(10)
    return link, outcome


def _hogs() -> list[subprocess.Popen[bytes]]:
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"])
            for _ in range(os.cpu_count() or 1)]


def _figures(periods_ms: np.ndarray) -> dict[str, float]:
    return {"p50": float(np.percentile(periods_ms, 50)),
            "p99": float(np.percentile(periods_ms, 99)),
            "p99.9": float(np.percentile(periods_ms, 99.9)),
            "max": float(periods_ms.max()),
            "over": float((periods_ms > TARGET_MS).mean() * 100)}


def measure(rounds: int, recording: Path, folder: Path) -> None:
    """Interleaved rounds of every variant with the hog running; print the table."""
    periods: dict[str, list[float]] = {v: [] for v in VARIANTS}
    latency: dict[str, list[float]] = {v: [] for v in VARIANTS}
    aborts: dict[str, list[str]] = {v: [] for v in VARIANTS}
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
                link, outcome = one_replay(recording, variant, folder)
                sent = link.sent
                periods[variant].extend(np.diff(sent) * 1e3)
                latency[variant].extend(np.array(link.latency) * 1e3)
                if outcome.outcome == ABORTED:
                    aborts[variant].append(outcome.reason)
                print(f"  round {r + 1} {variant:8s}: {outcome.outcome} ({outcome.reason}); "
                      f"{len(sent)} commands, max period {max(np.diff(sent)) * 1e3:.1f} ms",
                      flush=True)
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()
    base = None
    print(f"\ncommand period, ms (target p99.9 ≤ {TARGET_MS:g} ms, beside a CPU hog)")
    print(f"{'variant':9s} {'p50':>6s} {'p99':>6s} {'p99.9':>6s} {'max':>7s} "
          f"{'>12ms %':>8s} {'aborts':>7s} {'p99.9/base':>10s}")
    for variant in VARIANTS:
        if not periods[variant]:
            continue
        f = _figures(np.array(periods[variant]))
        base = base if base is not None else f["p99.9"]
        print(f"{variant:9s} {f['p50']:6.2f} {f['p99']:6.2f} {f['p99.9']:6.2f} {f['max']:7.2f} "
              f"{f['over']:8.3f} {len(aborts[variant]):3d}/{rounds:<3d} "
              f"{f['p99.9'] / base:10.2f}")
        for reason in sorted(set(aborts[variant])):
            print(f"    abort: {reason}")
    print("\nloop latency, ms: encoder frame received → its command sent")
    print(f"{'variant':9s} {'p50':>6s} {'p99':>6s} {'p99.9':>6s} {'max':>7s}")
    for variant in VARIANTS:
        if latency[variant]:
            f = _figures(np.array(latency[variant]))
            print(f"{variant:9s} {f['p50']:6.2f} {f['p99']:6.2f} {f['p99.9']:6.2f} "
                  f"{f['max']:7.2f}")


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
