"""How fast :class:`~sirius_drivers.chair.ChairFleet` steps many simulated chairs (issue 9).

Measured: N chairs driven through the simulated chair node's 100 Hz tick — advance to the
tick, decide the lost frames, read the encoders of the others, command every chair — for
``--seconds`` simulated seconds, with the faults of a batch sweep (slip 6e-4, encoder noise
2 counts, 5 % lost frames). Printed: the wall time per chair-tick (one chair, one 10 ms
control period with all its substeps), the set-up time per chair, and, side by side, the
chair-tick of scalar :class:`~sirius_drivers.chair.Chair` objects in a plain Python loop.

Run: ``.venv/bin/python benchmarks/fleet_speed.py [--chairs 1024 4096] [--seconds 6]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from sirius_cli.config import RobotGeometry
from sirius_drivers.chair import Chair, ChairFleet, ChairParams

RATE = 100.0  # Hz, the node's encoder ticks
PARAMS = ChairParams(slip=6e-4, encoder_noise=2.0, drop_rate=0.05)


def commands(n: int, ticks: int) -> tuple[np.ndarray, np.ndarray]:
    """Seeded wheel-speed commands (ticks, n), rad/s, changing every 0.4 s."""
    rng = np.random.default_rng(0)
    right = np.repeat(rng.uniform(-6.0, 6.0, (ticks // 40 + 1, n)), 40, axis=0)[:ticks]
    return right, right + rng.normal(0.0, 0.5, right.shape)


def fleet_run(n: int, seconds: float) -> tuple[float, float]:
    """(set-up, stepping) wall seconds of a fleet of n chairs driven for ``seconds``."""
    ticks = round(seconds * RATE)
    right, left = commands(n, ticks)
    start = time.perf_counter()
    fleet = ChairFleet([PARAMS] * n, [RobotGeometry()] * n, np.zeros((n, 3)), list(range(n)))
    built = time.perf_counter()
    everyone = np.ones(n, dtype=bool)
    for k in range(ticks):
        fleet.advance_to(k / RATE)
        fleet.read_encoders(~fleet.frame_lost(everyone))
        fleet.command(right[k], left[k], everyone)
    return built - start, time.perf_counter() - built


def scalar_run(n: int, seconds: float) -> float:
    """Stepping wall seconds of n scalar chairs (without the fault stream: it favours them)."""
    ticks = round(seconds * RATE)
    right, left = commands(n, ticks)
    chairs = [Chair(PARAMS, seed=i) for i in range(n)]
    start = time.perf_counter()
    for k in range(ticks):
        t = k / RATE
        for i, chair in enumerate(chairs):
            chair.advance_to(t)
            chair.read_encoders()
            chair.command(float(right[k, i]), float(left[k, i]))
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--chairs", type=int, nargs="+", default=[1024, 4096])
    parser.add_argument("--seconds", type=float, default=6.0, help="simulated time per run")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    scalar_n = 64
    scalar = min(scalar_run(scalar_n, args.seconds) for _ in range(args.repeat))
    per_scalar = scalar / (scalar_n * args.seconds * RATE)
    print(f"scalar Chair loop ({scalar_n} chairs): {per_scalar * 1e6:7.3f} us per chair-tick")
    for n in args.chairs:
        runs = [fleet_run(n, args.seconds) for _ in range(args.repeat)]
        setup, wall = min(r[0] for r in runs), min(r[1] for r in runs)
        per = wall / (n * args.seconds * RATE)
        print(f"ChairFleet, {n:5d} chairs: {per * 1e6:7.3f} us per chair-tick "
              f"= {1.0 / per:12,.0f} chair-ticks/s, {per_scalar / per:5.1f}x the scalar loop "
              f"(set-up {setup / n * 1e6:.0f} us per chair)")


if __name__ == "__main__":
    main()
