"""Uneven chairs: do recordings of the sample scripts pass ``check``, and are bad paths refused?

Each sample drive script (``sample_logs/*.toml``) is recorded, exactly as ``sirius record
--script`` does (:func:`sirius_cli.recorder.record_sim` into a real MCAP file), on simulated
chairs whose two motors differ: lags up to 2× apart, wheel radii up to 1 % apart, command
delays up to 60 ms. Each recording is read back and checked with the default settings; the
deliberately bad scripts (``abrupt_turn``: a line into an in-place turn without a stop) must
be refused on every chair, for a violation in the middle of the piece (wholly beyond both
of its neighbourhoods), so the refusal does not hang on where a neighbourhood ends. Prints one row
per (chair, script), how many stretches were waived near fixed points, the largest reach,
the smallest error for which a waived braking stretch stops being unique (it must stay
above the 2 ``jump_distance`` the recovery leaves a fixed point with), and the totals; then
the same for a few chairs outside the grid (not counted in the verdict: two of them have
lags 2.9× apart, beyond the issue's 2×).

Run: ``.venv/bin/python benchmarks/uneven_sweep.py [--quick]``.
"""

from __future__ import annotations

import itertools
import math
import sys
import tempfile
from pathlib import Path
from typing import NamedTuple

import numpy as np

from sirius_cli.bound import (
    WAIVABLE,
    CheckReport,
    CheckSettings,
    check_path,
)
from sirius_cli.commands.record import resolve_script
from sirius_cli.config import SiriusConfig
from sirius_cli.logs import read_recording, recording_geometry
from sirius_cli.path import PathModel, build_path
from sirius_cli.recorder import Recorder, record_sim
from sirius_cli.recovery import motion_distance

HERE = Path(__file__).resolve().parent.parent / "sample_logs"
BAD = {"abrupt_turn"}
"""Scripts that must be refused on every chair."""

LAGS = ((0.2, 0.2), (0.15, 0.3), (0.3, 0.15), (0.2, 0.3))  # (right, left) motor lags, s
RADII = (1.0, 0.996, 0.99)  # left wheel radius / nominal
DELAYS = (0.0, 0.02, 0.06)  # s
ACCELS = (15.0, 4.0)  # rad/s²
OUTSIDE = (  # chairs the sweep was not tuned on
    {"motor_tau": 0.12, "motor_tau_left": 0.35, "radius_scale_left": 0.993, "delay": 0.045,
     "max_wheel_accel": 2.5},
    {"motor_tau": 0.35, "motor_tau_left": 0.12, "radius_scale_left": 1.007, "delay": 0.045,
     "max_wheel_accel": 2.5},
    {"motor_tau": 0.17, "motor_tau_left": 0.34, "radius_scale_left": 0.993, "delay": 0.045,
     "max_wheel_accel": 2.5},
    {"motor_tau": 0.25, "motor_tau_left": 0.125, "radius_scale_left": 1.01, "delay": 0.05,
     "max_wheel_accel": 6.0},
)


class Result(NamedTuple):
    """What one recording's check says."""

    ok: bool
    waived: int
    reach: float
    """m: the largest reach of a waiver."""
    unique: float
    """m: the smallest ``unique_within`` of a braking waiver (inf: none)."""
    mid_piece: bool
    """A uniqueness violation is kept wholly outside both neighbourhoods of its piece: the
    refusal does not hang on where a neighbourhood ends (:func:`mid_piece`)."""


def mid_piece(model: PathModel, report: CheckReport) -> bool:
    """Whether a kept uniqueness-form violation lies wholly beyond both of its piece's
    neighbourhoods: even its nearest point is further from each fixed point than that
    side's neighbourhood, so no size of the neighbourhood near it decides the refusal."""
    settings = report.settings
    for v in report.violations:
        if v.bound not in WAIVABLE:
            continue
        piece = model.pieces[v.piece]
        r, metres = motion_distance(piece, settings.b_phi, settings.per_sample)
        near_start, near_end = np.interp([v.r_start, v.r_end], r, metres)
        if (near_start > settings.neighbourhood_start
                and metres[-1] - near_end > settings.neighbourhood_end):
            return True
    return False


def record_and_check(script: Path, chair: dict[str, float], out: Path) -> Result:
    """The check of one recording of ``script`` on ``chair``."""
    config = SiriusConfig()
    recorder = Recorder(out, config)
    try:
        record_sim(resolve_script(str(script)), recorder, **chair)  # type: ignore[arg-type]
    finally:
        recorder.close("end of the script")
    recording = read_recording(out)
    geometry = recording_geometry(recording, config.geometry)
    model = build_path(recording.samples, geometry)
    report = check_path(model, CheckSettings.from_config(config))
    reach = max((w.reach for w in report.waivers), default=0.0)
    unique = min((w.unique_within for w in report.waivers if w.unique_within is not None),
                 default=math.inf)
    return Result(report.ok, len(report.waivers), reach, unique, mid_piece(model, report))


def chairs(quick: bool) -> list[dict[str, float]]:
    """The swept chairs as ``sirius_sim`` bus options."""
    grid = itertools.product(LAGS[:2] if quick else LAGS, RADII[1:2] if quick else RADII,
                             DELAYS[1:2] if quick else DELAYS, ACCELS[1:] if quick else ACCELS)
    return [{"motor_tau": right, "motor_tau_left": left, "radius_scale_left": radius,
             "delay": delay, "max_wheel_accel": accel}
            for (right, left), radius, delay, accel in grid]


def sweep(chair_list: list[dict[str, float]], folder: Path) -> tuple[int, int, int, int]:
    """Record and check every script on every chair; print a row each and the totals.
    Returns (good passing, good, bad refused, bad)."""
    scripts = sorted(HERE.glob("*.toml"))
    passed = refused = total_good = total_bad = 0
    worst_reach, worst_unique = 0.0, math.inf
    for chair, script in itertools.product(chair_list, scripts):
        res = record_and_check(script, chair, folder / "r.mcap")
        bad = script.stem in BAD
        total_bad += bad
        total_good += not bad
        passed += res.ok and not bad
        refused += bad and not res.ok and res.mid_piece
        if res.ok and not bad:
            worst_reach, worst_unique = max(worst_reach, res.reach), min(worst_unique, res.unique)
        if bad:
            verdict = ("PASSED (wrongly)" if res.ok else "refused (as it must)" if res.mid_piece
                       else "refused, near a stop")
        else:
            verdict = "passes" if res.ok else "REFUSED"
        print(f"{chair} {script.stem:12s} {verdict:20s} waived {res.waived:2d}, largest reach "
              f"{1e3 * res.reach:4.1f} mm, unique within {1e3 * res.unique:5.1f} mm")
    print(f"good paths passing: {passed}/{total_good}; bad paths refused: {refused}/{total_bad};"
          f" passing paths: largest waived reach {1e3 * worst_reach:.1f} mm, smallest"
          f" unique_within {1e3 * worst_unique:.1f} mm")
    return passed, total_good, refused, total_bad


def main(quick: bool) -> int:
    with tempfile.TemporaryDirectory() as tmp:
        passed, good, refused, bad = sweep(chairs(quick), Path(tmp))
        print("-- chairs outside the grid (not counted) --")
        sweep(list(OUTSIDE[:1] if quick else OUTSIDE), Path(tmp))
    return 0 if passed == good and refused == bad else 1


if __name__ == "__main__":
    sys.exit(main("--quick" in sys.argv))
