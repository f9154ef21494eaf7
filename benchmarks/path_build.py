"""Benchmark: building the path model of a 100,000-sample recording (target under 1 s).

The baseline, measured in the same run, is the least any path model must do with the same
samples: one scipy ``CubicSpline`` per wheel over the whole recording. The ratio says how
much the full model (pieces, both splines, X/Y quadrature) costs on top; beside it, the
model with its Hermite tables too (X', Y' at every sub-node, which the model computes when
a point between sub-nodes is first asked for: replay and batch do, ``sirius check`` does
not).

Run: ``.venv/bin/python benchmarks/path_build.py``
"""

from __future__ import annotations

import math

import numpy as np
from scipy.interpolate import CubicSpline
from timing import best_of

from sirius_cli.config import RobotGeometry
from sirius_cli.path import build_path
from sirius_cli.records import EncoderSample

N_SAMPLES = 100_000
STOP_EVERY = 5_000


def synthetic_recording(geometry: RobotGeometry) -> list[EncoderSample]:
    """An hour-long weaving drive with a stop every ``STOP_EVERY`` samples."""
    k = np.arange(N_SAMPLES)
    step = 160.0  # counts per sample on average
    right = np.cumsum(step * (1.0 + 0.3 * np.sin(k / 300.0)))
    left = np.cumsum(step * (1.0 - 0.3 * np.sin(k / 300.0)))
    t = k * 0.036
    return [
        EncoderSample(float(t[i]), int(right[i]), int(left[i]), i % STOP_EVERY == 0 and i > 0)
        for i in range(N_SAMPLES)
    ]



def main() -> None:
    geometry = RobotGeometry()
    samples = synthetic_recording(geometry)
    counts = np.array([(s.n_right, s.n_left) for s in samples], dtype=float)
    r = np.arange(N_SAMPLES, dtype=float)

    def baseline() -> None:
        CubicSpline(r, counts[:, 0])
        CubicSpline(r, counts[:, 1])

    def model() -> None:
        build_path(samples, geometry)

    def with_tables() -> None:
        for piece in build_path(samples, geometry).pieces:
            _ = piece._xy

    base = best_of(3, baseline)
    full = best_of(3, model)
    tables = best_of(3, with_tables)
    path = build_path(samples, geometry)
    print(f"samples: {N_SAMPLES}, pieces: {len(path.pieces)}, length: {path.length:.0f} m")
    print(f"baseline (two CubicSplines): {base * 1e3:8.1f} ms")
    print(f"build_path:                  {full * 1e3:8.1f} ms   target < 1000 ms")
    print(f"  with the Hermite tables:   {tables * 1e3:8.1f} ms")
    print(f"ratio build_path / baseline: {full / base:8.1f}x")
    print("PASS" if full < 1.0 else "FAIL", "(target: under 1 s)")
    assert math.isfinite(full)


if __name__ == "__main__":
    main()
