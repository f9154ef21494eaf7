"""Benchmark: the recovery over a family of chairs it was not tuned on (issue 15, item 7).

Each chair of the family — command delay {0, 30, 60} ms × motor lag {0.1, 0.2, 0.35} s ×
wheel acceleration limit {1.5, 3, 15} rad/s², its right wheel 0.5 % larger and its left
0.5 % smaller than nominal, 5 % of its encoder frames lost, one count of encoder noise —
first *records* every drive script (the four passing sample drives and the stress set in
``sample_logs/stress``) with ``sirius record``'s own recorder on the simulated chair, so the
recording carries that chair's odometry, as a user's would; then ``sirius batch``'s engine
replays each recording on the same chair — started where that chair truly stood at the end
of the recording (its ``sim_end_pose``), its odometry from the recorded end pose, as on a
real chair — with the path follower and its ``[chair]`` model:

* ``matched``: the chair's own lag, delay and limits (what ``sirius identify`` estimates);
* ``+50%`` / ``-50%``: every model parameter 1.5× / 0.5× the chair's.

A second, smaller pass adds 5 % *delayed* frames (up to 50 ms late, out of order), which
only the per-trial loop models, on the chairs at the corners of the family.

Printed: per model case, the trials, aborts, worst max |e_y|, worst distance from the start
at rest (true pose), and the worst recording; and the recordings ``sirius check`` refused.
Targets (issue 15): matched — no abort, max |e_y| ≤ 1.5 cm, rest ≤ 1.5 cm; ±50 % — no abort,
max |e_y| ≤ 3 cm. As a baseline measured in the same run, the same trials with the inner
loop and plan switched off (a kinematic ``[chair]``: lag 0, delay 0), which is the recovery
before issue 15.

Run: ``.venv/bin/python benchmarks/robustness_envelope.py [--quick] [--workers 2]``
(``--quick``: the corner chairs only).
"""

from __future__ import annotations

import argparse
import itertools
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from sirius_cli.batch import TrialResult, evaluate, load_path
from sirius_cli.bound import CheckSettings, check_path
from sirius_cli.config import ChairDynamics, SiriusConfig
from sirius_cli.recorder import Recorder, record_sim
from sirius_cli.scenarios import Scenario
from sirius_drivers.script import load_script

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = [ROOT / "sample_logs" / f"{name}.toml"
           for name in ("bathroom", "corridor", "five_pieces", "long_mixed")]
SCRIPTS += sorted((ROOT / "sample_logs" / "stress").glob("*.toml"))
DELAYS = (0.0, 0.03, 0.06)
LAGS = (0.1, 0.2, 0.35)
ACCELS = (1.5, 3.0, 15.0)
FAULTS = {"drop_rate": 0.05,
          "encoder_noise": 1.0,
          "radius_scale_right": 1.005,
          "radius_scale_left": 0.995}
CASES = {"matched": 1.0, "+50%": 1.5, "-50%": 0.5}


@dataclass(frozen=True)
class Chair:
    """One chair of the family: its lag (s), delay (s) and acceleration limit (rad/s²)."""

    lag: float
    delay: float
    accel: float

    @property
    def name(self) -> str:
        return f"lag {self.lag:g} s, delay {self.delay * 1e3:.0f} ms, accel {self.accel:g}"

    def params(self) -> dict[str, float]:
        """The simulated chair's settings (``ChairParams`` names)."""
        return {"motor_tau": self.lag, "delay": self.delay, "max_wheel_accel": self.accel,
                **FAULTS}

    def model(self, scale: float) -> ChairDynamics:
        """The ``[chair]`` model with every parameter ``scale`` times the chair's."""
        return ChairDynamics(motor_lag=self.lag * scale, delay=self.delay * scale,
                             max_wheel_accel=self.accel * scale)


def family(quick: bool) -> list[Chair]:
    """The chairs: the whole grid, or its corners with ``quick``."""
    pick = (lambda v: (v[0], v[-1])) if quick else (lambda v: v)
    return [Chair(lag, delay, accel)
            for lag, delay, accel in itertools.product(pick(LAGS), pick(DELAYS), pick(ACCELS))]


def record(chair: Chair, script: Path, out: Path) -> Path:
    """Drive ``script`` on ``chair`` in simulated time and record it as ``sirius record``."""
    target = out / f"{script.stem}.mcap"
    config = replace(SiriusConfig(), chair=chair.model(1.0))
    with Recorder(target, config) as recorder:
        record_sim(load_script(script), recorder, seed=1, **chair.params())
    return target


def checked(paths: Sequence[Path], config: SiriusConfig | None = None,
            ) -> tuple[list[Path], list[Path]]:
    """(recordings that pass ``sirius check`` with ``config``, those it refuses)."""
    good, bad = [], []
    for path in paths:
        loaded = load_path(path, config or SiriusConfig())
        report = check_path(loaded.model, CheckSettings.from_config(loaded.config))
        (good if report.ok else bad).append(path)
    return good, bad


def scenario(name: str, chair: Chair, model: ChairDynamics, guard: bool = True,
             extra: dict[str, float] | None = None) -> Scenario:
    """The trials of one model case: the simulated ``chair`` (``chair.*``), the ``[chair]``
    ``model`` (``model.*``), and, with ``guard`` False, no model-mismatch guard (as before
    issue 15)."""
    settings = {f"chair.{k}": v for k, v in {**chair.params(), **(extra or {})}.items()}
    settings |= {f"model.{k}": getattr(model, k) for k in
                 ("motor_lag", "delay", "max_wheel_accel", "max_wheel_speed")}
    if not guard:
        settings["recovery.mismatch_time"] = 60.0
    return Scenario(name, axes=tuple((k, (v,)) for k, v in settings.items()), seeds=(7,))


def replay(paths: Sequence[Path], scenarios: Sequence[Scenario], workers: int,
           ) -> list[TrialResult]:
    """The path follower's replays of ``paths`` under each of ``scenarios``."""
    return evaluate(list(paths), list(scenarios), controllers=("pf",), workers=workers)


def summary(label: str, rows: Sequence[tuple[Chair, TrialResult]]) -> str:
    """One line: trials, aborts, worst e_y and rest distance, and where."""
    aborts = [(c, r) for c, r in rows if r.outcome != "completed"]
    done = [(c, r) for c, r in rows if r.outcome == "completed"]
    worst_y = max(rows, key=lambda cr: cr[1].max_e_y)
    worst_rest = max(done, key=lambda cr: cr[1].end_distance_true, default=None)
    rest = (f"{worst_rest[1].end_distance_true * 100:5.2f} cm "
            f"({Path(worst_rest[1].recording).stem}; {worst_rest[0].name})"
            if worst_rest else "—")
    line = (f"{label:10s} {len(rows):4d} trials {len(aborts):3d} aborts | worst max|e_y| "
            f"{worst_y[1].max_e_y * 100:5.2f} cm ({Path(worst_y[1].recording).stem}; "
            f"{worst_y[0].name}) | worst rest {rest}")
    for chair, r in aborts[:5]:
        line += f"\n    abort: {Path(r.recording).stem} on {chair.name}: {r.reason}"
    return line


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="the corner chairs only")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    start = time.perf_counter()
    results: dict[str, list[tuple[Chair, TrialResult]]] = {k: [] for k in
                                                          (*CASES, "before", "delayed")}
    refused: list[str] = []
    with tempfile.TemporaryDirectory() as tmp:
        for n, chair in enumerate(family(args.quick)):
            folder = Path(tmp) / f"chair{n}"
            folder.mkdir()
            good, bad = checked([record(chair, s, folder) for s in SCRIPTS])
            refused += [f"{p.stem} on {chair.name}" for p in bad]
            kinematic = ChairDynamics(motor_lag=0.0, delay=0.0, max_wheel_accel=1e4,
                                      max_wheel_speed=200.0)
            cases = [scenario(case, chair, chair.model(scale)) for case, scale in CASES.items()]
            cases.append(scenario("before", chair, kinematic, guard=False))
            corner = chair.lag in (LAGS[0], LAGS[-1]) and chair.delay in (DELAYS[0], DELAYS[-1])
            if corner and chair.accel == ACCELS[1]:
                cases.append(scenario("delayed", chair, chair.model(1.0),
                                      extra={"delay_rate": 0.05, "delay_max": 0.05}))
            for row in replay(good, cases, args.workers):
                results[row.scenario].append((chair, row))
            print(f"chair {n + 1}: {chair.name}: {len(good)} recordings pass check, "
                  f"{len(bad)} refused ({time.perf_counter() - start:.0f} s)", flush=True)
    print()
    for label, rows in results.items():
        if rows:
            print(summary(label, rows))
    print(f"\nrecordings check refused: {len(refused)}")
    for item in refused:
        print(f"    {item}")
    e_y = {k: max(r.max_e_y for _, r in v) for k, v in results.items() if v}
    if "before" in e_y and e_y["matched"] > 0:
        print(f"\nworst max|e_y| before / with the inner loop (matched): "
              f"{e_y['before'] / e_y['matched']:.1f}×")
    print(f"wall time {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
