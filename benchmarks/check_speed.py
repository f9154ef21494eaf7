"""Benchmark: ``check`` of a one-hour recording, about 100,000 samples (target under 1 s).

The recording is synthesised the way ``sirius record`` makes one: an hour of smooth wheel
speeds (weaving curves, in-place turns, a stop every minute) integrated to exact wheel
angles, read as int32 encoder counts at 100 frames/s and decimated by the recorder's own
:class:`~sirius_cli.decimate.Decimator` (Δ_max = 50,000 counts², stop time 0.5 s).

Measured, each as the best of three:

* ``check_path`` on the path model — the vectorised check;
* ``build_path`` + ``check_path`` — what ``sirius check`` does after reading the file;

and, in the same run, the baseline: a plain per-point Python loop that evaluates the same
grid (``Piece.point`` at 8 points per sample interval) and computes the same K, K', bound
(13), simplified bound and general uniqueness margin with ``math``. The ratio is
baseline / vectorised check.

Run: ``.venv/bin/python benchmarks/check_speed.py``
"""

from __future__ import annotations

import math
import time

import numpy as np
from timing import best_of

from sirius_cli.bound import SIMPLIFIED_FACTOR, CheckSettings, check_path
from sirius_cli.config import Decimation, RobotGeometry
from sirius_cli.decimate import decimate
from sirius_cli.path import PathModel, build_path
from sirius_cli.records import EncoderSample

HOUR = 3600.0  # s
FRAME_RATE = 100.0  # encoder frames per second
STOP_PERIOD = 60.0  # s between stops
STOP_LENGTH = 2.0  # s at rest
SPIN_PERIOD = 300.0  # s between in-place turns (each after a stop, before the next)


def wheel_histories(geometry: RobotGeometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frame times (s) and raw int32 counts of an hour's smooth drive."""
    t = np.arange(0.0, HOUR, 1.0 / FRAME_RATE)
    phase = np.mod(t, STOP_PERIOD)
    moving = phase > STOP_LENGTH
    # Smooth start and stop: a sin² ramp over the first and last 1.5 s of each run.
    ramp = np.clip(np.minimum(phase - STOP_LENGTH, STOP_PERIOD - phase) / 1.5, 0.0, 1.0)
    envelope = np.where(moving, np.sin(0.5 * math.pi * ramp) ** 2, 0.0)
    spinning = np.mod(t, SPIN_PERIOD) < STOP_PERIOD  # one minute in five turns on the spot
    nu = np.where(spinning, 0.0, 0.4 * (1.0 + 0.3 * np.sin(t / 7.0))) * envelope
    omega = np.where(spinning, 0.6, 0.35 * np.sin(t / 11.0) + 0.2 * np.sin(t / 3.1)) * envelope
    radius, half = geometry.wheel_radius, geometry.half_track
    dt = 1.0 / FRAME_RATE
    theta_r = np.cumsum((nu + half * omega) / radius) * dt
    theta_l = np.cumsum((nu - half * omega) / radius) * dt
    c = geometry.counts_per_rad
    wrap = 2**31
    right = (np.round(c * theta_r).astype(np.int64) + wrap - 10_000) % 2**32 - wrap
    left = (np.round(c * theta_l).astype(np.int64) + wrap - 10_000) % 2**32 - wrap
    return t, right, left


def baseline(model: PathModel, settings: CheckSettings) -> float:
    """Per-point Python loop: the same grid, K, K', (13), simplified and general margins."""
    eps, delta, kphi = settings.epsilon, settings.delta, settings.k_phi
    a_x, a_y, a_phi = settings.axes
    worst = math.inf
    for piece in model.pieces:
        steps = int(settings.per_sample * piece.r_max)
        for j in range(steps + 1):
            p = piece.point(piece.r_max * j / steps)
            nu, om, dnu, dom = p.nu, p.omega, p.dnu, p.domega
            d0 = nu * nu + kphi * kphi * om * om
            if abs(nu) * settings.k_form_limit >= kphi * abs(om) and nu != 0.0:
                k = om / nu
                dk = (dom * nu - om * dnu) / (nu * nu * abs(nu))
                simple = delta / (eps * kphi) * (1.0 + SIMPLIFIED_FACTOR * kphi**2 * k * k)
                f2 = (delta / kphi) ** 2 * ((1.0 + kphi**2 * k * k) ** 2 / eps**2 - k * k)
                worst = min(worst, 1.0 - abs(dk) / simple, 1.0 - abs(dk) / math.sqrt(f2))
            w_x, w_y, w_z = -a_x * dnu, -a_y * om * nu, -a_phi * kphi**2 * dom
            m_x, m_z = a_x * nu, a_phi * kphi**2 * om
            m2 = m_x * m_x + m_z * m_z
            if m2 > 0.0 and d0 > 0.0:
                cross2 = (m_z * w_y) ** 2 + (m_z * w_x - m_x * w_z) ** 2 + (m_x * w_y) ** 2
                worst = min(worst, 1.0 - math.sqrt(cross2 / m2) / d0)
    return worst



def main() -> None:
    geometry = RobotGeometry()
    settings = CheckSettings()
    t, right, left = wheel_histories(geometry)
    start = time.perf_counter()
    samples: list[EncoderSample] = decimate(t, right, left, Decimation())
    decimation = time.perf_counter() - start
    model = build_path(samples, geometry)
    report = check_path(model, settings)
    points = sum(int(settings.per_sample * p.r_max) + 1 for p in model.pieces)
    print(f"recording: {len(t):,} frames over {HOUR / 3600:.0f} h → {len(samples):,} samples "
          f"({sum(s.stop for s in samples)} stops, {len(model.pieces)} pieces, "
          f"{model.length:.0f} m), decimated in {decimation:.2f} s")
    at_ends = sum(v.r_end > model.pieces[v.piece].r_max - 1.0 for v in report.violations)
    print(f"check grid: {points:,} points; report ok={report.ok}, "
          f"{len(report.violations)} violations ({at_ends} in a piece's last interval), "
          f"{len(report.singular_points)} singular points")
    checked = best_of(3, lambda: check_path(model, settings))
    both = best_of(3, lambda: check_path(build_path(samples, geometry), settings))
    start = time.perf_counter()
    baseline(model, settings)
    slow = time.perf_counter() - start
    print(f"check_path (vectorised):       {checked:8.3f} s   target < 1 s: "
          f"{'met' if checked < 1.0 else 'MISSED'}")
    print(f"build_path + check_path:       {both:8.3f} s   target < 1 s: "
          f"{'met' if both < 1.0 else 'MISSED'}")
    print(f"baseline (per-point loop):     {slow:8.3f} s")
    print(f"ratio baseline / check_path:   {slow / checked:8.1f}x")


if __name__ == "__main__":
    main()
