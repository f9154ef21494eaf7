"""How much faster than real time the in-process simulated chair runs (target ≥ 100×).

Measured: a closed loop on ``can.Bus(interface="sirius_sim")`` — read each chair frame,
send the script's wheel-speed command (``sirius_cli.commands.drive.drive_frames``), the loop a
replay or a recording runs — with the simulated clock, as simulated seconds per wall-clock
second. Baseline, in the same run: the same loop on the same bus with ``clock="real"``, which
must come out at 1× (it checks the measurement). Also shown: the bare chair model stepped at
100 Hz without a bus.

Run: ``.venv/bin/python benchmarks/sim_speed.py [--repeat N]``
"""

from __future__ import annotations

import argparse
import time

import can

from sirius_cli.config import RobotGeometry
from sirius_drivers.chair import Chair
from sirius_drivers.driving import drive_frames
from sirius_drivers.script import load_script, sample_script, script_commands

TARGET = 100.0


def closed_loop(clock: str, repeat: int, wall_limit: float | None = None) -> tuple[float, float]:
    """(simulated seconds, wall seconds) of driving the bathroom script ``repeat`` times."""
    series = script_commands(load_script(sample_script("bathroom")), RobotGeometry())
    simulated = 0.0
    start = time.perf_counter()
    for _ in range(repeat):
        with can.Bus(interface="sirius_sim", clock=clock, seed=1, ignore_config=True) as bus:
            codec = bus.node.codec  # type: ignore[attr-defined]
            for _msg in drive_frames(bus, series, codec):
                if wall_limit is not None and time.perf_counter() - start > wall_limit:
                    break
            simulated += bus.node.now  # type: ignore[attr-defined]
    return simulated, time.perf_counter() - start


def bare_model(seconds: float) -> tuple[float, float]:
    """(simulated seconds, wall seconds) of the chair model alone at 100 Hz steps."""
    chair = Chair()
    start = time.perf_counter()
    for _ in range(round(seconds * 100)):
        chair.step(0.01, (2.0, 1.5))
    return seconds, time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=10, help="simulated drives (15 s each)")
    parser.add_argument("--baseline-seconds", type=float, default=3.0)
    args = parser.parse_args()

    sim_s, sim_wall = closed_loop("sim", args.repeat)
    real_s, real_wall = closed_loop("real", 1, wall_limit=args.baseline_seconds)
    bare_s, bare_wall = bare_model(600.0)
    sim_ratio, real_ratio = sim_s / sim_wall, real_s / real_wall
    print("sirius_sim closed loop (read frame, send command), 100 Hz counts + 10 Hz status")
    print(f"  simulated clock : {sim_s:8.1f} s simulated in {sim_wall:6.2f} s wall "
          f"= {sim_ratio:7.1f}x real time   (target >= {TARGET:g}x)")
    print(f"  baseline, real clock: {real_s:4.1f} s simulated in {real_wall:6.2f} s wall "
          f"= {real_ratio:7.2f}x real time")
    print(f"  ratio simulated / real clock: {sim_ratio / real_ratio:.1f}x   "
          f"{'PASS' if sim_ratio >= TARGET else 'FAIL'}")
    print(f"  (bare chair model, no bus: {bare_s / bare_wall:,.0f}x real time)")


if __name__ == "__main__":
    main()
