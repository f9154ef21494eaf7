"""Benchmark: the whole workflow on chairs drawn at random, none of them tuned on.

Where ``robustness_envelope.py`` sweeps a grid of symmetric chairs, this draws each chair's
parameters at random (seeded; ``--seed`` draws another family) from ranges wider than any
the recovery was tuned on, the two wheels unlike each other:

* command delay 0–80 ms; right motor lag 0.06–0.4 s, the left one 0.7–1.4 times it;
* acceleration limits 1.2–20 rad/s², the left one 0.6–1.6 times the right;
* wheel radii up to ±0.8 % off nominal, each wheel its own;
* 0–8 % lost frames; 0–3 % delayed (up to 40 ms, the frames behind a late one waiting for
  it: bursts); 0–2 counts of encoder noise.

Each chair goes through what a user does with it, all in simulated time:

1. ``sirius identify``'s live manoeuvre and fit (:func:`~sirius_cli.identify.fit_chair`): the
   ``[chair]`` table the user would write down (symmetric, or each wheel its own lag or
   limit where the fits tell them apart);
2. ``sirius record`` of the four sample drives (:func:`~sirius_cli.recorder.record_sim`),
   with that table in the configuration;
3. ``sirius check`` of each recording with it (refused ones are counted, not replayed);
4. ``sirius batch``'s engine recovers each recording that passes, on the same chair, started
   where the chair truly stood at the end of its recording, with the path follower and

   * ``identified``: the table of step 1;
   * ``default``: the ``[chair]`` table sirius ships (a user who never ran ``identify``);
   * ``slip``: the identified table, the wheels slipping (``SLIP``, relative, correlated
     over 2 s) while the chair *recovers* (the recording was made without). Encoders do not
     see slip: the odometry the recovery follows drifts from the true pose, and the rest
     distance measures that drift, not the controller — the limit of recovering by
     odometry alone (docs/design.md §12).

Each case's recordings are checked with that case's table, as ``sirius replay`` checks them
with the table it is given: a recording that passes ``check`` with the identified table may
be refused with the default one (counted apart, as refused, not as an abort).

Printed: each chair, then per table the trials, aborts (with their reasons), the recordings
the check refused with that table, the worst max |e_y| and the worst distance from the true
start at rest — the worst case, with the chair it came on. The targets of issue 15 for a
matched table are no abort, max |e_y| ≤ 1.5 cm and rest ≤ 1.5 cm; they are printed beside the
figures, not asserted.

Run: ``.venv/bin/python benchmarks/unseen_chairs.py [--chairs 12] [--seed 2026] [--workers 1]``
"""

from __future__ import annotations

import argparse
import random
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path

from robustness_envelope import checked

from sirius_cli.batch import TrialResult, evaluate
from sirius_cli.config import ChairDynamics, SiriusConfig
from sirius_cli.identify import drive_manoeuvre, fit_chair, manoeuvre
from sirius_cli.recorder import Recorder, record_sim
from sirius_cli.scenarios import Scenario
from sirius_drivers.chair import ChairParams
from sirius_drivers.script import load_script
from sirius_drivers.simbus import SimChairBus

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = [ROOT / "sample_logs" / f"{name}.toml"
           for name in ("bathroom", "corridor", "five_pieces", "long_mixed")]
TARGET_E_Y = 0.015
"""m: issue 15's target for max |e_y| with a matched table (printed, not asserted)."""
TARGET_REST = 0.015
"""m: issue 15's target for the distance from the start at rest."""
SLIP = 0.002
"""Standard deviation of the relative wheel slip of the ``slip`` case."""


@dataclass(frozen=True)
class Chair:
    """One chair drawn at random: the simulated chair's settings (``ChairParams`` names)."""

    number: int
    params: dict[str, float]

    @property
    def name(self) -> str:
        p = self.params
        return (f"chair {self.number} (lag {p['motor_tau']:.2f}/{p['motor_tau_left']:.2f} s, "
                f"delay {p['delay'] * 1e3:.0f} ms, accel {p['max_wheel_accel']:.1f}/"
                f"{p['max_wheel_accel_left']:.1f}, radii {p['radius_scale_right']:.4f}/"
                f"{p['radius_scale_left']:.4f}, drop {p['drop_rate']:.0%})")


def draw(number: int, rng: random.Random) -> Chair:
    """One chair from the family of the module docstring."""
    lag = rng.uniform(0.06, 0.4)
    accel = rng.uniform(1.2, 20.0)
    params = {
        "delay": rng.uniform(0.0, 0.08),
        "motor_tau": lag,
        "motor_tau_left": lag * rng.uniform(0.7, 1.4),
        "max_wheel_accel": accel,
        "max_wheel_accel_left": accel * rng.uniform(0.6, 1.6),
        "radius_scale_right": 1.0 + rng.uniform(-0.008, 0.008),
        "radius_scale_left": 1.0 + rng.uniform(-0.008, 0.008),
        "drop_rate": rng.uniform(0.0, 0.08),
        "delay_rate": rng.uniform(0.0, 0.03),
        "delay_max": 0.04,
        "encoder_noise": rng.uniform(0.0, 2.0),
    }
    return Chair(number, params)


def identify(chair: Chair, seed: int) -> ChairDynamics:
    """The ``[chair]`` table ``sirius identify`` would write for ``chair``."""
    bus = SimChairBus(params=ChairParams(**chair.params), seed=seed)
    try:
        run = drive_manoeuvre(bus, bus.node.codec, manoeuvre(), bus.chair.geometry,
                              clock=lambda: bus.now)
    finally:
        bus.shutdown()
    return fit_chair(run.excitation()).dynamics()


def record(chair: Chair, table: ChairDynamics, script: Path, out: Path) -> Path:
    """Drive ``script`` on ``chair`` and record it as ``sirius record`` does."""
    target = out / f"{script.stem}.mcap"
    with Recorder(target, replace(SiriusConfig(), chair=table)) as recorder:
        record_sim(load_script(script), recorder, seed=chair.number, **chair.params)
    return target


def scenario(name: str, chair: Chair, table: ChairDynamics, slip: float = 0.0) -> Scenario:
    """The trials on ``chair`` (``chair.*``, its wheels slipping by ``slip``) recovered with
    ``table`` (``model.*``)."""
    settings = {f"chair.{k}": v for k, v in {**chair.params, "slip": slip}.items()}
    settings |= {f"model.{f.name}": getattr(table, f.name) for f in fields(table)}
    return Scenario(name, axes=tuple((k, (v,)) for k, v in settings.items()), seeds=(7,))


def summary(label: str, rows: Sequence[tuple[Chair, TrialResult]]) -> str:
    """Trials, aborts with their reasons, and the worst e_y and rest distance, and where."""
    done = [(c, r) for c, r in rows if r.outcome == "completed"]
    refused = [(c, r) for c, r in rows if r.outcome == "refused"]
    aborts = [(c, r) for c, r in rows if r.outcome not in ("completed", "refused")]
    ran = [(c, r) for c, r in rows if r.outcome != "refused"]
    worst_y = max(ran or rows, key=lambda cr: cr[1].max_e_y)
    line = (f"{label:10s} {len(ran):3d} trials, {len(aborts)} aborts, {len(refused)} refused by "
            f"the check with this table | worst max|e_y| "
            f"{worst_y[1].max_e_y * 100:.2f} cm (target {TARGET_E_Y * 100:.1f}; "
            f"{Path(worst_y[1].recording).stem} on chair {worst_y[0].number})")
    if done:
        rest = max(done, key=lambda cr: cr[1].end_distance_true)
        line += (f" | worst rest {rest[1].end_distance_true * 100:.2f} cm (target "
                 f"{TARGET_REST * 100:.1f}; {Path(rest[1].recording).stem} on chair "
                 f"{rest[0].number})")
    for chair, r in aborts:
        line += f"\n    abort: {Path(r.recording).stem} on chair {chair.number}: {r.reason}"
    for chair, r in refused:
        line += f"\n    refused: {Path(r.recording).stem} on chair {chair.number}"
    return line


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--chairs", type=int, default=12)
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args()
    rng = random.Random(args.seed)
    start = time.perf_counter()
    results: dict[str, list[tuple[Chair, TrialResult]]] = {"identified": [], "default": [],
                                                          "slip": []}
    refused: list[str] = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in range(args.chairs):
            chair = draw(n + 1, rng)
            table = identify(chair, seed=args.seed + n)
            folder = Path(tmp) / f"chair{n}"
            folder.mkdir()
            good, bad = checked([record(chair, table, s, folder) for s in SCRIPTS],
                                replace(SiriusConfig(), chair=table))
            refused += [f"{p.stem} on chair {chair.number}" for p in bad]
            cases = [(scenario("identified", chair, table), table),
                     (scenario("default", chair, ChairDynamics()), ChairDynamics()),
                     (scenario("slip", chair, table, slip=SLIP), table)]
            for case, model in cases:  # each checked with its own table, as replay checks
                rows = evaluate(good, [case], controllers=("pf",), workers=args.workers,
                                config=replace(SiriusConfig(), chair=model)) if good else []
                for row in rows:
                    results[row.scenario].append((chair, row))
            lags, accels = "/".join(f"{v:.3f}" for v in table.lags), "/".join(
                f"{v:.1f}" for v in table.accels)
            print(f"{chair.name}: identified lag {lags} s, delay "
                  f"{table.delay * 1e3:.0f} ms, accel {accels}; "
                  f"{len(good)} pass check, {len(bad)} refused "
                  f"({time.perf_counter() - start:.0f} s)", flush=True)
    print()
    for label, rows in results.items():
        if rows:
            print(summary(label, rows))
    print(f"recordings check refused: {len(refused)} of {args.chairs * len(SCRIPTS)}")
    for item in refused:
        print(f"    {item}")
    print(f"wall time {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
