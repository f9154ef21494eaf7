"""Benchmark: frames per second that ``sirius record`` sustains with zero frames lost,
side by side with python-can's ``can.logger`` on the same stream (targets: ≥ 8,000 frames/s,
a saturated 1 Mbit/s bus, and ≥ 1.0× ``can.logger``; docs/design.md §9).

The stream
    One pre-generated stream of 80,000 frames: 10 s of a saturated 1 Mbit/s bus of the
    chair's frames (8-byte ``EncoderCounts`` at 7,900 frames/s, ``ChairStatus`` at
    100 frames/s — about 125 bits a frame with stuffing), timestamped at their bus times.
    The counts follow a drive (ramps, 1 m/s cruise, stops, an in-place turn) that starts
    near 2³¹ so the int32 wraparound is crossed. Every frame is one the recorder must decode
    and decimate: the worst case for it.

The transport, and why it is fair
    Both contenders read the identical frames through the same python-can code path: a
    ``virtual`` bus, filled with the whole stream *before* the clock starts (its own
    timestamps kept), opened with the same filters — the recorder's chair filters, which
    ``can.logger`` gets as ``--filter 181:7FF 281:7FF`` — and drained until the last frame.
    So the figure is each consumer's sustained drain rate, with no producer in the same
    process competing for the GIL: a consumer that drains R frames/s keeps up with a bus
    at up to R frames/s with a bounded receive queue, i.e. loses nothing. (udp_multicast
    drops frames at high rates, docs/design.md §4, and socketcan does not exist here.) The clock
    covers receiving every frame and finishing the file (``close``/``stop``).

The contenders
    ``sirius record`` — :class:`~sirius_cli.recorder.Recorder` and
    :func:`~sirius_cli.recorder.record_bus` with the command's hooks (status callback every
    0.25 s, warnings): the loop ``sirius record -i IFACE`` runs after parsing its options.
    Also ``sirius record --raw`` (every frame to ``/can/raw`` as well).
    ``can.logger`` — python-can's own logger loop, as in ``can/logger.py`` ``main()``::

        while True:
            msg = bus.recv(1)
            if msg is not None:
                logger(msg)

    with ``logger = can.Logger(FILE)``, i.e. ``python -m can.logger -f FILE``, here ending
    after the stream's last frame instead of at Ctrl-C. Formats: ``.log`` (candump, its
    fastest writer — the headline baseline), ``.blf``, ``.asc``, and ``.mcap`` (this
    project's plugin: the same ``/can/raw`` output as ``record --raw``).

    Rounds are interleaved (every contender once per round, seven rounds) so machine noise
    is shared; each figure is the best round (the least disturbed: this 2-core machine is
    shared), with the median beside it. Zero loss is checked on every run: the recorder
    saw every frame and kept exactly the samples that the offline decimator keeps from the
    stream (``--raw``: every frame is in the file); every ``can.logger`` file reads back
    with every frame.

    A last, paced run feeds the stream in real time at 8,000 frames/s (a producer thread,
    batches every 10 ms) while ``record_bus`` records, and reports frames lost and the
    largest receive-queue backlog.

Run: ``.venv/bin/python benchmarks/record_throughput.py``
"""

from __future__ import annotations

import math
import statistics
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

import can
import numpy as np

from sirius_cli.config import Decimation, RobotGeometry
from sirius_cli.decimate import decimate
from sirius_cli.logs import RawFrameReader, read_recording
from sirius_cli.recorder import LoopHooks, Recorder, RecordStats, record_bus
from sirius_drivers.codec import ChairCodec, ChairStatus

BUS_RATE = 8_000.0  # frames/s on a saturated 1 Mbit/s bus
STATUS_EVERY = 80  # one ChairStatus frame in 80: 100 Hz
SECONDS = 10.0
ROUNDS = 7
TARGET_FPS = 8_000.0
CODEC = ChairCodec()
FILTER_ARGS = "--filter 181:7FF 281:7FF"


def drive_profile(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Wheel speeds (rad/s) of a drive: 2 s legs — straight, stop, spin, stop, arc."""
    geometry = RobotGeometry()
    leg = np.floor(t / 2.0).astype(int) % 5
    ramp = np.sin(math.pi * np.mod(t, 2.0) / 2.0) ** 2  # smooth start and stop of each leg
    cruise = 1.0 / geometry.wheel_radius  # 1 m/s
    right = np.choose(leg, [cruise, 0.0, 0.5 * cruise, 0.0, 1.2 * cruise]) * ramp
    left = np.choose(leg, [cruise, 0.0, -0.5 * cruise, 0.0, 0.6 * cruise]) * ramp
    return right, left


def make_stream() -> list[can.Message]:
    """The saturated bus: encoder frames with status frames among them, at bus times."""
    n = int(SECONDS * BUS_RATE)
    t = np.arange(n) / BUS_RATE
    right, left = drive_profile(t)
    c = RobotGeometry().counts_per_rad
    start = 2**31 - 20_000
    counts_r = start + np.floor(np.cumsum(right) / BUS_RATE * c).astype(np.int64)
    counts_l = start + np.floor(np.cumsum(left) / BUS_RATE * c).astype(np.int64)
    frames = []
    for k, (tk, nr, nl) in enumerate(zip(t.tolist(), counts_r.tolist(), counts_l.tolist(),
                                         strict=True)):
        if k % STATUS_EVERY == STATUS_EVERY - 1:
            frames.append(CODEC.encode_status(ChairStatus(1, False, k // STATUS_EVERY), tk))
        else:
            frames.append(CODEC.encode_counts(nr, nl, tk))
    return frames


def expected_samples(frames: list[can.Message]) -> tuple[int, ...]:
    """(n_right, n_left, stop) of what the decimator keeps offline, flattened for comparing."""
    enc = [f for f in frames if f.arbitration_id == CODEC.encoder_id]
    pairs = [CODEC.decode_counts(f) for f in enc]
    t0 = frames[0].timestamp
    kept = decimate([f.timestamp - t0 for f in enc], [p[0] for p in pairs],
                    [p[1] for p in pairs], Decimation())
    return tuple(v for s in kept for v in (s.n_right, s.n_left, int(s.stop)))


def filled_bus(frames: list[can.Message], name: str) -> can.BusABC:
    """A virtual bus holding the whole stream, with the chair filters set."""
    rx = can.Bus(interface="virtual", channel=name, can_filters=CODEC.chair_filters())
    with can.Bus(interface="virtual", channel=name, preserve_timestamps=True) as tx:
        for frame in frames:
            tx.send(frame)
    return rx


# --------------------------------------------------------------------------- the contenders


def run_record(frames: list[can.Message], out: Path, raw: bool) -> tuple[float, RecordStats]:
    bus = filled_bus(frames, f"rec-{out.name}")
    recorder = Recorder(out, raw=raw)
    total = len(frames)
    statuses: list[int] = []
    hooks = LoopHooks(should_stop=lambda: recorder.frames >= total,
                      on_status=lambda s: statuses.append(s.frames),
                      on_warning=lambda text: None)
    start = time.perf_counter()
    record_bus(bus, recorder, hooks=hooks)
    stats = recorder.close()
    elapsed = time.perf_counter() - start
    bus.shutdown()
    return elapsed, stats


def run_logger(frames: list[can.Message], out: Path) -> float:
    bus = filled_bus(frames, f"log-{out.name}")
    logger = can.Logger(out)
    total = len(frames)
    received = 0
    start = time.perf_counter()
    while received < total:  # can.logger's loop; it ends at Ctrl-C instead
        msg = bus.recv(1)
        if msg is not None:
            logger(msg)
            received += 1
    logger.stop()
    elapsed = time.perf_counter() - start
    bus.shutdown()
    return elapsed


def check_record(out: Path, stats: RecordStats, frames: list[can.Message], want: tuple[int, ...],
                 raw: bool) -> None:
    got = read_recording(out)
    flat = tuple(v for s in got.samples for v in (s.n_right, s.n_left, int(s.stop)))
    lost = len(frames) - stats.frames
    if lost or flat != want or got.recovered:
        sys.exit(f"sirius record lost frames or samples: {lost} frames, samples equal: "
                 f"{flat == want}")
    if raw and sum(1 for _ in RawFrameReader(out)) != len(frames):
        sys.exit("sirius record --raw: /can/raw does not hold every frame")


def check_logger(out: Path, frames: list[can.Message]) -> None:
    back = sum(1 for _ in can.LogReader(out))
    if back != len(frames):
        sys.exit(f"can.logger {out.suffix}: {back} of {len(frames)} frames in the file")


# --------------------------------------------------------------------------- paced run


def paced_run(frames: list[can.Message], out: Path, seconds: float = 3.0) -> tuple[int, int]:
    """Feed ``seconds`` of the stream in real time; (frames lost, largest backlog)."""
    name = "paced"
    rx = can.Bus(interface="virtual", channel=name, can_filters=CODEC.chair_filters())
    part = frames[: int(seconds * BUS_RATE)]
    backlog = [0]
    queue = getattr(rx, "queue", None)
    done = threading.Event()

    def produce() -> None:
        with can.Bus(interface="virtual", channel=name, preserve_timestamps=True) as tx:
            start = time.perf_counter()
            step = int(BUS_RATE / 100)
            for k in range(0, len(part), step):
                wait = start + k / BUS_RATE - time.perf_counter()
                if wait > 0:
                    time.sleep(wait)
                for frame in part[k:k + step]:
                    tx.send(frame)
                if queue is not None:
                    backlog[0] = max(backlog[0], queue.qsize())
        done.set()

    recorder = Recorder(out)
    producer = threading.Thread(target=produce)
    producer.start()
    hooks = LoopHooks(should_stop=lambda: done.is_set() and recorder.frames >= len(part))
    record_bus(rx, recorder, hooks=hooks, duration=seconds + 5.0)
    producer.join()
    recorder.close()
    rx.shutdown()
    return len(part) - recorder.frames, backlog[0]


# --------------------------------------------------------------------------- main


def main() -> None:
    frames = make_stream()
    want = expected_samples(frames)
    print(f"stream: {len(frames)} frames = {SECONDS:g} s of a saturated 1 Mbit/s bus "
          f"({BUS_RATE:,.0f} frames/s); the decimator keeps {len(want) // 3} samples")
    times: dict[str, list[float]] = {}
    contenders: dict[str, Callable[[Path], None]] = {}
    tmp = Path(tempfile.mkdtemp(prefix="record-bench-"))

    def recorder_run(raw: bool) -> Callable[[Path], None]:
        def go(out: Path) -> None:
            elapsed, stats = run_record(frames, out, raw)
            check_record(out, stats, frames, want, raw)
            times.setdefault("sirius record --raw" if raw else "sirius record", []).append(
                elapsed)
        return go

    def logger_run(suffix: str) -> Callable[[Path], None]:
        def go(out: Path) -> None:
            elapsed = run_logger(frames, out.with_suffix(suffix))
            check_logger(out.with_suffix(suffix), frames)
            times.setdefault(f"can.logger -f x{suffix}", []).append(elapsed)
        return go

    contenders["record"] = recorder_run(raw=False)
    contenders["record-raw"] = recorder_run(raw=True)
    for suffix in (".log", ".blf", ".asc", ".mcap"):
        contenders[f"logger{suffix}"] = logger_run(suffix)
    for round_ in range(ROUNDS):
        for key, go in contenders.items():
            go(tmp / f"{key}-{round_}.mcap")
    best = {name: len(frames) / min(ts) for name, ts in times.items()}
    median = {name: len(frames) / statistics.median(ts) for name, ts in times.items()}
    print(f"\n{ROUNDS} interleaved rounds, zero frames lost in every run (can.logger with "
          f"{FILTER_ARGS}, the recorder's bus filter); frames/s, best and median round:")
    for name, value in best.items():
        print(f"  {name:<24} {value:>10,.0f}   {median[name]:>10,.0f}")
    ratio = best["sirius record"] / best["can.logger -f x.log"]
    ratio_median = median["sirius record"] / median["can.logger -f x.log"]
    ratio_raw = best["sirius record --raw"] / best["can.logger -f x.mcap"]
    print(f"\nsirius record / can.logger (.log, its fastest writer): {ratio:.2f}× "
          f"(medians: {ratio_median:.2f}×)")
    print(f"sirius record --raw / can.logger (.mcap, the same /can/raw output): {ratio_raw:.2f}×")
    lost, backlog = paced_run(frames, tmp / "paced.mcap")
    print(f"paced in real time at {BUS_RATE:,.0f} frames/s for 3 s: {lost} frames lost, "
          f"largest receive backlog {backlog} frames")
    ok = best["sirius record"] >= TARGET_FPS and ratio >= 1.0 and lost == 0
    print(f"\ntarget ≥ {TARGET_FPS:,.0f} frames/s and ≥ 1.0× can.logger: "
          f"{'met' if ok else 'NOT met'}")


if __name__ == "__main__":
    main()
