"""Uneven chairs: do recordings of the sample scripts pass ``check``, and are bad paths refused?

Each sample drive script (``sample_logs/*.toml``) is recorded, exactly as ``sirius record
--script`` does (:func:`sirius_cli.recorder.record_sim` into a real MCAP file), on simulated
chairs whose two motors differ: lags up to 2× apart, wheel radii up to 1 % apart, command
delays up to 60 ms. Each recording is read back and checked with the default settings; the
deliberately bad scripts (``abrupt_turn``: a line into an in-place turn without a stop) must
be refused on every chair. Prints one row per (chair, script), how many stretches were waived
near fixed points, the largest reach, and the totals.

Run: ``.venv/bin/python benchmarks/uneven_sweep.py [--quick]``.
"""

from __future__ import annotations

import itertools
import sys
import tempfile
from pathlib import Path

from sirius_cli.bound import CheckSettings, check_path
from sirius_cli.commands.record import resolve_script
from sirius_cli.config import SiriusConfig
from sirius_cli.logs import read_recording, recording_geometry
from sirius_cli.path import build_path
from sirius_cli.recorder import Recorder, record_sim

HERE = Path(__file__).resolve().parent.parent / "sample_logs"
BAD = {"abrupt_turn"}
"""Scripts that must be refused on every chair."""

LAGS = ((0.2, 0.2), (0.15, 0.3), (0.3, 0.15), (0.2, 0.3))  # (right, left) motor lags, s
RADII = (1.0, 0.996, 0.99)  # left wheel radius / nominal
DELAYS = (0.0, 0.02, 0.06)  # s
ACCELS = (15.0, 4.0)  # rad/s²


def record_and_check(script: Path, chair: dict[str, float], out: Path) -> tuple[bool, int, float]:
    """(passes check, waivers, largest reach m) of one recording of ``script`` on ``chair``."""
    config = SiriusConfig()
    recorder = Recorder(out, config)
    try:
        record_sim(resolve_script(str(script)), recorder, **chair)  # type: ignore[arg-type]
    finally:
        recorder.close("end of the script")
    recording = read_recording(out)
    geometry = recording_geometry(recording, config.geometry)
    report = check_path(build_path(recording.samples, geometry), CheckSettings.from_config(config))
    reach = max((w.reach for w in report.waivers), default=0.0)
    return report.ok, len(report.waivers), reach


def chairs(quick: bool) -> list[dict[str, float]]:
    """The swept chairs as ``sirius_sim`` bus options."""
    grid = itertools.product(LAGS[:2] if quick else LAGS, RADII[1:2] if quick else RADII,
                             DELAYS[1:2] if quick else DELAYS, ACCELS[1:] if quick else ACCELS)
    return [{"motor_tau": right, "motor_tau_left": left, "radius_scale_left": radius,
             "delay": delay, "max_wheel_accel": accel}
            for (right, left), radius, delay, accel in grid]


def main(quick: bool) -> int:
    scripts = sorted(HERE.glob("*.toml"))
    passed = refused = total_good = total_bad = 0
    with tempfile.TemporaryDirectory() as tmp:
        for chair, script in itertools.product(chairs(quick), scripts):
            ok, waived, reach = record_and_check(script, chair, Path(tmp) / "r.mcap")
            bad = script.stem in BAD
            total_bad += bad
            total_good += not bad
            passed += ok and not bad
            refused += bad and not ok
            verdict = ("refused (as it must)" if not ok else "PASSED (wrongly)") if bad else (
                "passes" if ok else "REFUSED")
            print(f"{chair} {script.stem:12s} {verdict:20s} waived {waived:2d}, "
                  f"largest reach {1e3 * reach:4.1f} mm")
    print(f"good paths passing: {passed}/{total_good}; bad paths refused: {refused}/{total_bad}")
    return 0 if passed == total_good and refused == total_bad else 1


if __name__ == "__main__":
    sys.exit(main("--quick" in sys.argv))
