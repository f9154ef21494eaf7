"""Benchmark: simulated control steps per second of the batch engine (docs/design.md §9, issue 9).

Target: at least 1,000,000 simulated control steps per second on this 2-core machine, and at
least 30× a plain per-step Python loop of the same math.

Measured, side by side in one run:

* **engine** — :func:`sirius_cli.batch.evaluate` on ``sample_logs/bathroom.mcap`` with the
  path follower, ``--trials`` seeds × two initial errors, ``--workers`` processes, the lock-
  step engine (:mod:`sirius_cli.fleet`, fleets of up to 4096 trials): the total control
  steps of all rows over the wall time of the call (process start-up, recording check, path
  builds and metrics included);
* **plain loop** — the same trials' math stepped one control period at a time in this
  process, without the chair node, the link or the guards: the chair model advanced 10 ms,
  its encoders read, the odometry updated, one recovery step, the command applied (the loop
  anyone would write first with the same modules).

Printed: both rates, their ratio, and whether the targets are met; then a batch of 64 trials
with 1 and with 2 workers (best of three each, taken in turn), which must not be slower with 2.
``--repeat R`` runs the engine's batch R times, each with the load average before it, and
judges the best (this machine is shared: other work slows single runs by up to 2×); each run
also gives its CPU seconds (this process and its forked workers) and the rate they imply with
a core per worker — what a run on an otherwise idle machine would approach.

``--followers``: instead, each controller in the recovery engine alone (no chair, no link:
the law's (ν, ω) integrated exactly), ``--trials`` trials for ``--ticks`` control periods in
one process, against the same engine stepping those trials one at a time on floats (the
replay's path: what a per-trial loop runs), for the path follower and the two peers
(:class:`sirius_cli.engine.PeerFollower`).

``--controllers pf,kanayama,pure-pursuit``: the engine's batch with the peers too (one fleet
per controller; the plain loop stays the path follower's).

Run: ``.venv/bin/python benchmarks/batch_speed.py [--trials N] [--workers W]``, or
``.venv/bin/python benchmarks/batch_speed.py --followers [--trials N] [--ticks K]``
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import resource
import statistics
import time
from pathlib import Path

import numpy as np

from sirius_cli.batch import evaluate, load_path, make_controller, plan_trial
from sirius_cli.config import SiriusConfig
from sirius_cli.engine import RecoveryEngine, follower_for
from sirius_cli.kinematics import arc_step, offset_pose
from sirius_cli.odometry import Odometer
from sirius_cli.path import PathModel
from sirius_cli.scenarios import Scenario
from sirius_cli.trial import CONTROLLERS
from sirius_drivers.chair import Chair

RECORDING = Path(__file__).resolve().parent.parent / "sample_logs" / "bathroom.mcap"
ERRORS = ((0.0, 0.02, 0.0), (0.0, -0.02, 0.05))
PERIOD = 0.01  # s, the chair's encoder period (100 Hz)
TARGET_RATE = 1_000_000.0
TARGET_RATIO = 30.0
SMALL_TRIALS = 64
"""Issue 14: a batch this small is never slower with 2 workers than with 1."""


def engine(trials: int, workers: int, controllers: tuple[str, ...] = ("pf",)
           ) -> tuple[int, float, int]:
    """(control steps, wall seconds, completed trials) of one evaluate() call."""
    return engine_cpu(trials, workers, controllers)[:3]


def engine_cpu(trials: int, workers: int, controllers: tuple[str, ...] = ("pf",)
               ) -> tuple[int, float, int, float]:
    """:func:`engine` and the CPU seconds of this process and the workers it forked (a fork
    server's workers are its children, not ours: their CPU is not seen, and NaN is given)."""
    scenario = Scenario("bench", initial_errors=ERRORS, seeds=tuple(range(trials)))
    cpu = time.process_time() + _children_cpu()
    start = time.perf_counter()
    rows = evaluate([RECORDING], [scenario], controllers=controllers, workers=workers)
    wall = time.perf_counter() - start
    children = _children_cpu()
    cpu = time.process_time() + children - cpu
    seen = workers == 1 or children > 0.0
    return (sum(r.steps for r in rows), wall, sum(r.outcome == "completed" for r in rows),
            cpu if seen else math.nan)


def _children_cpu() -> float:
    """CPU seconds of this process's ended children (user and system)."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def plain_loop(trials: int) -> tuple[int, float]:
    """(control steps, wall seconds) of the same trials stepped by a plain Python loop."""
    loaded = load_path(RECORDING, SiriusConfig())
    steps, start = 0, time.perf_counter()
    for seed in range(trials):
        for error in ERRORS:
            steps += _one_trial(loaded.model, loaded.config, error, seed)
    return steps, time.perf_counter() - start


def _one_trial(model: object, config: SiriusConfig, error: tuple[float, float, float],
               seed: int) -> int:
    plan = plan_trial(model, config, make_controller("pf", config.gains),  # type: ignore[arg-type]
                      error, seed=seed)
    chair = Chair(plan.chair.params, config.geometry, plan.start, seed=seed)
    odometer = Odometer(config.geometry, plan.start, *chair.read_encoders())
    t, steps = 0.0, 0
    while True:
        steps += 1
        out = plan.recovery.step(t, odometer.update(*chair.read_encoders()))
        if out.done or t > 120.0:
            return steps
        chair.command(out.wheel_right, out.wheel_left)
        t = steps * PERIOD
        chair.advance_to(t)


def followers(trials: int, ticks: int, alone: int) -> None:
    """Print each controller's engine steps/s over arrays of ``trials`` and over floats."""
    loaded = load_path(RECORDING, SiriusConfig())
    print(f"recovery engine alone, {RECORDING.name}, lateral errors within ±2 cm, {ticks} "
          f"ticks (1 process)")
    for name in CONTROLLERS:
        controller = make_controller(name, loaded.config.gains)
        batch = RecoveryEngine(loaded.model, [loaded.config] * trials, follower_for(controller))
        steps, wall = _engine_run(loaded.model, batch, trials, ticks, many=True)
        singles = [RecoveryEngine(loaded.model, [loaded.config], follower_for(controller))
                   for _ in range(alone)]
        one_steps, one_wall = 0, 0.0
        for single in singles:
            counted, spent = _engine_run(loaded.model, single, 1, ticks, many=False)
            one_steps, one_wall = one_steps + counted, one_wall + spent
        rate, one_rate = steps / wall, one_steps / one_wall
        print(f"{name:>12}: arrays of {trials} {rate:>11,.0f} steps/s, one trial at a time "
              f"({alone} trials) {one_rate:>9,.0f} steps/s, ratio {rate / one_rate:6.1f}x")


def _engine_run(model: PathModel, engine: RecoveryEngine, trials: int, ticks: int,
                many: bool) -> tuple[int, float]:
    """(trial steps, wall seconds) of ``ticks`` periods of the engine's trials."""
    rng = np.random.default_rng(0)
    starts = [offset_pose(model.end_pose, (0.0, float(dy), 0.0))
              for dy in rng.uniform(-0.02, 0.02, trials)]
    x, y, phi = (np.array(c) for c in zip(*starts, strict=True))
    ids, steps, start = np.arange(trials), 0, time.perf_counter()
    for k in range(ticks):
        if many:
            out = engine.step(ids, k * PERIOD, (x, y, phi))
        else:
            out = engine.step(0, k * PERIOD, (float(x[0]), float(y[0]), float(phi[0])))
        steps += len(ids)
        nu, omega = np.asarray(out.values.nu), np.asarray(out.values.omega)
        x, y, phi = arc_step(x, y, phi, nu * PERIOD, omega * PERIOD)
        going = ~np.asarray(out.done, dtype=bool).reshape(-1)
        ids, x, y, phi = ids[going], x[going], y[going], phi[going]
        if not len(ids):
            break
    return steps, time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--trials", type=int, default=4096, help="seeds per initial error")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--baseline-trials", type=int, default=4)
    parser.add_argument("--repeat", type=int, default=1,
                        help="runs of the engine's batch (the best is judged)")
    parser.add_argument("--followers", action="store_true",
                        help="each controller in the recovery engine alone (module docstring)")
    parser.add_argument("--ticks", type=int, default=20, help="with --followers")
    parser.add_argument("--alone", type=int, default=8,
                        help="with --followers: trials stepped one at a time")
    parser.add_argument("--controllers", default="pf",
                        help="controllers of the engine's batch, comma-separated (the peers: "
                             "pf,kanayama,pure-pursuit); the plain loop is the path follower's")
    args = parser.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}")
    if args.followers:
        followers(args.trials, args.ticks, args.alone)
        return
    controllers = tuple(args.controllers.split(","))
    print(f"recording: {RECORDING.name}, {', '.join(controllers)}, {len(ERRORS)} initial errors")
    base_steps, base_wall = plain_loop(args.baseline_trials)
    trials = len(ERRORS) * args.trials * len(controllers)
    walls = []
    for _ in range(args.repeat):
        load = os.getloadavg()[0]
        steps, wall, done, cpu = engine_cpu(args.trials, args.workers, controllers)
        walls.append(wall)
        busy = (f"{cpu:.1f} s of CPU: {steps / cpu * args.workers:,.0f} steps/s were the "
                f"{args.workers} processes each on a core of its own" if math.isfinite(cpu)
                else "the fork server's workers' CPU not seen")
        print(f"engine     ({args.workers} workers, {trials} trials, {done} "
              f"completed): {steps:>9,} steps in {wall:6.2f} s = {steps / wall:>11,.0f} steps/s"
              f" (load {load:.2f}; {busy})")
    wall = min(walls)
    rate, base_rate = steps / wall, base_steps / base_wall
    if args.repeat > 1:
        print(f"engine, best of {args.repeat}: {rate:,.0f} steps/s, median "
              f"{steps / statistics.median(walls):,.0f}")
    print(f"plain loop (1 process, {len(ERRORS) * args.baseline_trials} trials):"
          f"{'':>16}{base_steps:>9,} steps in {base_wall:6.2f} s = {base_rate:>11,.0f} steps/s")
    ratio = rate / base_rate
    print(f"ratio engine / plain loop: {ratio:.2f}x")
    met = rate >= TARGET_RATE and ratio >= TARGET_RATIO
    print(f"target >= {TARGET_RATE:,.0f} steps/s and >= {TARGET_RATIO:.0f}x: "
          f"{'met' if met else 'MISSED'}")
    small = SMALL_TRIALS // len(ERRORS)
    runs = [(engine(small, 1)[1], engine(small, 2)[1]) for _ in range(3)]  # in turn: the
    one, two = (min(walls) for walls in zip(*runs, strict=True))  # load changes hit both
    print(f"small batch ({SMALL_TRIALS} trials, best of 3): 1 worker {one:.2f} s, 2 workers "
          f"{two:.2f} s, ratio 2/1 {two / one:.2f} (target: not above 1, within noise)")


if __name__ == "__main__":
    main()
