"""How accurately ``sirius identify`` finds the simulated chair's drive (issue 15 item 2).

For each chair of a grid — command delay 0–60 ms (also between the 10 ms ticks), motor lag
0.1–0.4 s, acceleration limit 1.5–15 rad/s² — the live identification manoeuvre is driven on
the in-process simulated chair (:func:`sirius_cli.identify.drive_manoeuvre`, the path
``sirius identify`` takes with no ``-i``) and fitted (:func:`~sirius_cli.identify.fit_chair`).
Printed: each chair's symmetric estimate, then the worst errors over the grid against the
targets (lag and acceleration within 10 %, delay within 5 ms). ``--faults`` adds 5 % lost and
5 % delayed frames and 2 counts of encoder noise.

Run: ``.venv/bin/python benchmarks/identify_accuracy.py [--faults] [--quick]``
"""

from __future__ import annotations

import argparse
import itertools
import time

from sirius_cli.identify import Identification, drive_manoeuvre, fit_chair, manoeuvre
from sirius_drivers.chair import ChairParams
from sirius_drivers.simbus import SimChairBus


def identify(params: ChairParams, seed: int) -> Identification:
    """Drive the manoeuvre on a simulated chair with ``params`` and fit it."""
    bus = SimChairBus(params=params, seed=seed)
    try:
        run = drive_manoeuvre(bus, bus.node.codec, manoeuvre(), bus.chair.geometry,
                              clock=lambda: bus.now)
    finally:
        bus.shutdown()
    return fit_chair(run.excitation())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--faults", action="store_true", help="lost/delayed frames, noise")
    parser.add_argument("--quick", action="store_true", help="the grid's corners only")
    args = parser.parse_args()
    delays = (0.0, 0.06) if args.quick else (0.0, 0.015, 0.03, 0.045, 0.06)
    lags = (0.1, 0.4) if args.quick else (0.1, 0.2, 0.3, 0.4)
    accels = (1.5, 15.0) if args.quick else (1.5, 3.0, 6.0, 15.0)
    faults = {"drop_rate": 0.05, "delay_rate": 0.05, "encoder_noise": 2.0} if args.faults \
        else {}
    worst = {"lag": 0.0, "accel": 0.0, "delay": 0.0}
    start = time.perf_counter()
    grid = list(itertools.product(delays, lags, accels))
    print("delay ms  lag s  accel │ lag s            delay ms        accel rad/s²     R²")
    for seed, (delay, lag, accel) in enumerate(grid):
        params = ChairParams(motor_tau=lag, delay=delay, max_wheel_accel=accel, **faults)
        b = identify(params, seed).both
        errors = {"lag": abs(b.motor_lag / lag - 1.0), "accel": abs(b.max_wheel_accel / accel
                                                                   - 1.0),
                  "delay": abs(b.delay - delay)}
        worst = {k: max(worst[k], v) for k, v in errors.items()}
        print(f"{delay * 1e3:8.0f} {lag:6.2f} {accel:6.1f} │ {b.motor_lag:.3f} ± "
              f"{b.sigma_lag:.3f}  {b.delay * 1e3:5.1f} ± {b.sigma_delay * 1e3:4.1f}  "
              f"{b.max_wheel_accel:6.2f} ± {b.sigma_accel:5.2f}  {b.r2:.4f}")
    elapsed = time.perf_counter() - start
    print(f"{len(grid)} chairs in {elapsed:.1f} s ({elapsed / len(grid):.2f} s each, "
          f"manoeuvre and fit)")
    print(f"worst errors: lag {worst['lag']:.1%} (target 10 %), acceleration "
          f"{worst['accel']:.1%} (target 10 %), delay {worst['delay'] * 1e3:.2f} ms "
          f"(target 5 ms)")


if __name__ == "__main__":
    main()
