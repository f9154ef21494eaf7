"""Benchmark: one replay control step of the recovery engine, on floats and on arrays of one.

A replay steps :class:`sirius_cli.engine.RecoveryEngine` with one trial's number and floats
(``engine.Recovery``); the batch steps it with arrays of trial numbers. Both run the same
code (docs/design.md §11). Measured here:

* the inputs (time, odometry pose, wheel angles) of every step of closed-loop replays of the
  four sample logs on the simulated chair, captured once;
* then, per step, the CPU time (``time.thread_time``) of ``RecoveryEngine.step`` given them
  as one trial's floats — what ``sirius replay`` does — and, as the baseline in the same
  run, given them as one-element arrays (the batch's representation for a batch of one).

The two must agree (largest difference printed; the formulas are the same, so it is 0 or a
rounding of the last bit). Printed: p50, p99 and max per step and the ratios.

Then the same float steps of one log (``bathroom``) paced as on the bus: a sleep of
``PACE`` between steps, as the replay loop waits for the next encoder frame. On this VM the
same step costs three to four times as much after the sleep as in the hot loop (the caches
are cold when the frame comes): the part of ``replay_latency.py``'s figure that is not the
step's own work, printed beside the hot-loop figure of the same steps.

Run: ``.venv/bin/python benchmarks/replay_step.py``
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from sirius_cli.config import SiriusConfig, load_config
from sirius_cli.control import PathFollower
from sirius_cli.engine import EngineStep, PaperFollower, RecoveryEngine
from sirius_cli.recovery import StepOutput
from sirius_cli.replay import BusLink, run_link
from sirius_cli.trial import LoadedPath, load_path, plan_trial
from sirius_drivers.codec import ChairCodec
from sirius_drivers.simbus import SimChairBus

LOGS = ("bathroom", "five_pieces", "long_mixed", "corridor")
HERE = Path(__file__).resolve().parent.parent / "sample_logs"
PACE = 0.009
"""s: the sleep before each paced step (the 10 ms period less about a step)."""
Inputs = tuple[float, tuple[float, float, float], tuple[float, float] | None]


def capture(loaded: LoadedPath) -> list[Inputs]:
    """The inputs of every step of a closed-loop replay on the simulated chair."""
    plan = plan_trial(loaded.model, loaded.config, PathFollower(loaded.config.gains))
    calls: list[Inputs] = []
    inner = plan.recovery.step

    def spy(t: float, q: tuple[float, float, float],
            wheels: tuple[float, float] | None = None) -> StepOutput:
        calls.append((t, q, wheels))
        return inner(t, q, wheels)

    plan.recovery.step = spy  # type: ignore[method-assign]
    o = plan.chair
    bus = SimChairBus("sim", pose=o.pose, clock="sim", geometry=o.geometry, layout=o.layout,
                      seed=o.seed, params=o.params)
    try:
        run_link(BusLink(bus, ChairCodec(loaded.config.can)), plan.recovery, plan.start, None,
                 clock=lambda: bus.now)
    finally:
        bus.shutdown()
    return calls


def one(value: float) -> np.ndarray:
    return np.array([value])


def run(loaded: LoadedPath, calls: list[Inputs], arrays: bool, pace: float = 0.0,
        ) -> tuple[list[float], list[EngineStep]]:
    """Per-step CPU seconds and the steps, stepping a fresh engine with ``calls`` (after a
    sleep of ``pace`` seconds before each step, if given)."""
    engine = RecoveryEngine(loaded.model, (loaded.config,), PaperFollower())
    ids = np.zeros(1, dtype=np.intp)
    seconds, steps = [], []
    for t, q, wheels in calls:
        if pace:
            time.sleep(pace)
        if arrays:
            w = None if wheels is None else (one(wheels[0]), one(wheels[1]))
            start = time.thread_time()
            out = engine.step(ids, one(t), (one(q[0]), one(q[1]), one(q[2])), w)
        else:
            start = time.thread_time()
            out = engine.step(0, t, q, wheels)
        seconds.append(time.thread_time() - start)
        steps.append(out)
        if bool(np.all(out.done)):
            break
    return seconds, steps


def largest_difference(a: list[EngineStep], b: list[EngineStep]) -> float:
    """The largest difference of the commands and errors of two runs (inf if they differ
    in length or in which step ended)."""
    if len(a) != len(b):
        return float("inf")
    worst = 0.0
    for x, y in zip(a, b, strict=True):
        pairs = [(x.command[0], y.command[0]), (x.command[1], y.command[1]),
                 (x.values.e_y, y.values.e_y), (x.values.r, y.values.r)]
        worst = max(worst, *(float(np.max(np.abs(np.asarray(u) - np.asarray(v))))
                             for u, v in pairs))
    return worst


def main() -> None:
    config = load_config(None, {})
    floats: list[float] = []
    arrays: list[float] = []
    worst = 0.0
    for name in LOGS:
        loaded = load_path(HERE / f"{name}.mcap", config)
        calls = capture(loaded)
        run(loaded, calls[:50], False)  # warm the caches (K_mov plans) of both
        a_s, a_steps = run(loaded, calls, True)
        f_s, f_steps = run(loaded, calls, False)
        arrays += a_s
        floats += f_s
        worst = max(worst, largest_difference(a_steps, f_steps))
    q = (50.0, 99.0, 100.0)
    fl, ar = np.percentile(floats, q) * 1e3, np.percentile(arrays, q) * 1e3
    print(f"replay steps of {', '.join(LOGS)}: {len(floats)}")
    print(f"  {'CPU per step, ms':<28}{'p50':>7}  {'p99':>7}  {'max':>7}")
    print("  one trial, floats (replay) " + "  ".join(f"{v:7.3f}" for v in fl))
    print("  arrays of one (baseline)   " + "  ".join(f"{v:7.3f}" for v in ar))
    print("  ratio floats / arrays      " + "  ".join(f"{a / b:6.2f}x" for a, b in zip(fl, ar,
                                                                                    strict=True)))
    print(f"  largest difference of commands, e_y and r: {worst:.3g}")
    paced_steps(config)


def paced_steps(config: SiriusConfig) -> None:
    """The float steps of one log, hot and paced as on the bus (see the module docstring)."""
    loaded = load_path(HERE / f"{LOGS[0]}.mcap", config)
    calls = capture(loaded)
    run(loaded, calls[:50], False)
    hot, _ = run(loaded, calls, False)
    paced, _ = run(loaded, calls, False, pace=PACE)
    q = (50.0, 99.0, 100.0)
    print(f"{LOGS[0]}, {len(hot)} float steps, hot and after a {PACE * 1e3:.0f} ms sleep each:")
    for name, values in (("hot loop", hot), ("paced (as on the bus)", paced)):
        print(f"  {name:<27}" + "  ".join(f"{v:7.3f}" for v in np.percentile(values, q) * 1e3))
    ratio = np.percentile(paced, q) / np.percentile(hot, q)
    print("  ratio paced / hot          " + "  ".join(f"{v:6.2f}x" for v in ratio))


if __name__ == "__main__":
    main()
