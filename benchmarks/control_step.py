"""Benchmark: one path-follower control step, projection (7) + law (14) ∩ exigency (5).

Target (docs/design.md §9, issue 6): median under 100 µs on this machine.

The states are those of a real closed-loop run: a 60 s recording of a weaving drive (speed
and curvature varying smoothly, decimated as the recorder keeps samples at 10 Hz) is built
into a path with :func:`sirius_cli.path.build_path`, and the path follower is simulated on it
from a start with 0.2 m / 0.3 rad errors. Every recorded step (pose, previous state, dt) is
then replayed through :func:`sirius_cli.control.control_step` alone and timed one call at a
time with ``time.perf_counter_ns``; the figure is the median over all steps and repeats.

Baselines measured in the same run, with the same timer and states:

* one scalar evaluation of a ``scipy.interpolate.CubicSpline`` of the same wheel angles
  (value and first derivative) — the obvious way to get u_des(r) at one r;
* one ``Piece.point(r)`` — the path model's own scalar evaluation, which a step calls about
  three times (Newton iterations plus the polishing evaluation).

Ratios printed are control step / baseline.

Run: ``.venv/bin/python benchmarks/control_step.py``
"""

from __future__ import annotations

import math
import platform
import statistics
import time
from collections.abc import Callable

import numpy as np
from scipy.interpolate import CubicSpline

from sirius_cli.config import Gains, RobotGeometry
from sirius_cli.control import ControllerState, PathFollower, control_step
from sirius_cli.path import Piece, build_path
from sirius_cli.plant import simulate
from sirius_cli.records import EncoderSample

GAINS = Gains(k_mov=0.5, tau_xy=0.5, tau_phi=0.5)
DT = 0.01  # s, control period
REPEATS = 5


def weaving_piece(geometry: RobotGeometry) -> Piece:
    """A 60 s drive sampled at 10 Hz: speed 0.4 ± 0.1 m/s, curvature 0.5 ± 0.8 1/m."""
    t = np.linspace(0.0, 60.0, 60 * 200 + 1)
    speed = 0.4 + 0.1 * np.sin(0.5 * t)
    turn = (0.5 + 0.8 * np.sin(0.3 * t + 1.0)) * speed
    step = t[1] - t[0]
    c = geometry.counts_per_rad
    angles = []
    for sign in (1.0, -1.0):
        rate = (speed + sign * geometry.half_track * turn) / geometry.wheel_radius
        angles.append(np.concatenate(([0.0], np.cumsum(0.5 * step * (rate[1:] + rate[:-1])))))
    samples = [EncoderSample(float(t[k]), round(angles[0][k] * c), round(angles[1][k] * c))
               for k in range(0, len(t), 20)]
    (piece,) = build_path(samples, geometry).pieces
    return piece


def recorded_steps(piece: Piece) -> list[tuple[tuple[float, float, float], ControllerState]]:
    """(pose, previous state) of every step of a closed-loop run on ``piece``."""
    des = piece.point(50.0)
    q0 = (des.x - 0.2 * math.sin(des.phi), des.y + 0.2 * math.cos(des.phi), des.phi + 0.3)
    res = simulate(PathFollower(GAINS), piece, q0, DT, 20.0, r0=50.0)
    states = [ControllerState(50.0)] + [
        ControllerState(float(r), float(rd), float(nu), float(w))
        for r, rd, nu, w in zip(res.r[:-1], res.r_dot[:-1], res.nu[:-1], res.omega[:-1],
                                strict=True)
    ]
    poses = [(float(x), float(y), float(p)) for x, y, p in zip(res.x, res.y, res.phi,
                                                                strict=True)]
    return list(zip(poses, states, strict=True))


def per_call_ns(calls: list[Callable[[], object]]) -> list[int]:
    """Wall time of each call, ns, over REPEATS passes."""
    clock = time.perf_counter_ns
    out: list[int] = []
    for _ in range(REPEATS):
        for call in calls:
            start = clock()
            call()
            out.append(clock() - start)
    return out


def main() -> None:
    geometry = RobotGeometry()
    piece = weaving_piece(geometry)
    steps = recorded_steps(piece)
    step_calls: list[Callable[[], object]] = [
        (lambda q=q, s=s: control_step(piece, q, s, DT, GAINS, 1, 0.5)) for q, s in steps
    ]
    spline = CubicSpline(np.arange(len(piece.t), dtype=float), piece.theta_right)
    slope = spline.derivative()
    rs = [s.r for _, s in steps]
    spline_calls: list[Callable[[], object]] = [
        (lambda r=r: (float(spline(r)), float(slope(r)))) for r in rs
    ]
    point_calls: list[Callable[[], object]] = [(lambda r=r: piece.point(r)) for r in rs]
    for calls in (step_calls, spline_calls, point_calls):  # warm up
        for call in calls[:200]:
            call()
    step_us = statistics.median(per_call_ns(step_calls)) / 1e3
    spline_us = statistics.median(per_call_ns(spline_calls)) / 1e3
    point_us = statistics.median(per_call_ns(point_calls)) / 1e3
    print(f"machine: {platform.processor() or platform.machine()}, "
          f"Python {platform.python_version()}")
    print(f"states: {len(steps)} closed-loop steps x {REPEATS} repeats")
    print(f"control_step (projection + law), median: {step_us:8.2f} us   (target < 100 us)")
    print(f"baseline CubicSpline scalar (value+slope): {spline_us:8.2f} us   "
          f"ratio {step_us / spline_us:5.2f}")
    print(f"baseline Piece.point(r):                  {point_us:8.2f} us   "
          f"ratio {step_us / point_us:5.2f}")
    print("meets target" if step_us < 100.0 else "MISSES target")


if __name__ == "__main__":
    main()
