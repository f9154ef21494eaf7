"""The lock-step batch engine gives the per-trial loop's rows (so ``sirius replay``'s), trial
for trial: completions, jumps, every abort reason, lost frames, slip and noise."""

from __future__ import annotations

import functools
import math
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import segment_samples
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_array_equal

from sirius_cli import batch
from sirius_cli.batch import PathReference, TrialResult, evaluate, load_path
from sirius_cli.config import RobotGeometry, SiriusConfig
from sirius_cli.engine import ABORTED, COMPLETED
from sirius_cli.fleet import Fleet, FleetTrial, _Vertices
from sirius_cli.kinematics import offset_pose
from sirius_cli.logs import RecordingWriter
from sirius_cli.path import PathModel, PieceStack, build_path
from sirius_cli.scenarios import Scenario
from sirius_drivers.chair import ChairParams
from sirius_drivers.codec import ChairCodec

GEOMETRY = RobotGeometry()
LEGS = [("line", 0.5, 30), ("spin", math.pi / 3, 20), ("line", 0.3, 20)]

SWEEP = Scenario(
    "fleet",
    axes=(("gains.k_mov", (0.3, 0.45)), ("gains.b_phi", (0.25, 0.3)),
          ("chair.slip", (0.0, 0.002)), ("chair.encoder_noise", (0.0, 3.0)),
          ("chair.drop_rate", (0.0, 0.2))),
    initial_errors=((0.0, 0.02, 0.0), (0.02, -0.03, 0.1), (0.0, 0.15, 0.0)),
    seeds=(1, 2),
)
"""192 trials: completions, and e_y beyond its 0.1 m limit (aborts)."""

GUARDS = Scenario(
    "guards",
    axes=(("recovery.encoder_timeout", (0.03, 0.2)), ("recovery.stall_time", (0.08, 10.0)),
          ("chair.drop_rate", (0.0, 0.6)), ("recovery.ramp_up_time", (0.0, 1.0))),
    initial_errors=((0.0, 0.01, 0.0),),
    seeds=(5, 6),
)
"""Lost frames against a 30 ms timeout, a stall guard too short to let the chair start."""


ENDS = Scenario(
    "ends",
    axes=(("gains.k_phi", (0.04, 0.25)), ("chair.drop_rate", (0.0, 0.95)),
          ("recovery.encoder_timeout", (0.03,))),
    initial_errors=((0.0, 0.099, 0.0), (0.0, 0.0, 0.19)),
    seeds=(1, 2, 3),
)
"""d_q beyond 2K_φ (K_φ = 4 cm) inside the e_y limit; frames lost before the first one."""


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """0.5 m straight, stop, a 60° turn on the spot, stop, 0.3 m."""
    path = tmp_path_factory.mktemp("fleet") / "short.mcap"
    with RecordingWriter(path, {"geometry": asdict(GEOMETRY)}) as w:
        for sample in segment_samples(GEOMETRY, LEGS, dt=0.1):
            w.add(sample)
    return path


def assert_same_rows(fleet: list[TrialResult], loop: list[TrialResult]) -> None:
    assert len(fleet) == len(loop)
    for mine, theirs in zip(fleet, loop, strict=True):
        a, b = mine.to_dict(), theirs.to_dict()
        assert a.keys() == b.keys()
        for key, value in b.items():
            if key == "engine":  # which engine ran the row: the one thing that differs
                continue
            if isinstance(value, float):
                assert a[key] == pytest.approx(value, rel=0, abs=1e-9, nan_ok=True), (
                    mine.index, key)
            else:
                assert a[key] == value, (mine.index, key)


@pytest.mark.slow
def test_the_fleet_gives_the_loops_rows(recording: Path) -> None:
    fleet = evaluate([recording], [SWEEP], controllers=("pf",), engine="fleet")
    loop = evaluate([recording], [SWEEP], controllers=("pf",), engine="loop")
    assert_same_rows(fleet, loop)
    outcomes = {r.outcome for r in fleet}
    assert outcomes == {COMPLETED, ABORTED}
    assert any("e_y" in r.reason and "left its limit" in r.reason for r in fleet)
    assert max(r.jumps for r in fleet) == 2  # three pieces
    slipping = [r for r in fleet if dict(r.settings)["chair.slip"] > 0.0 and r.steps > 100]
    assert all(abs(r.end_distance_true - r.end_distance_odometry) > 1e-5 for r in slipping)


@pytest.mark.slow
def test_timeouts_and_stalls_end_trials_as_the_loop_does(recording: Path) -> None:
    fleet = evaluate([recording], [GUARDS], controllers=("pf",), engine="fleet")
    loop = evaluate([recording], [GUARDS], controllers=("pf",), engine="loop")
    assert_same_rows(fleet, loop)
    reasons = " ".join(r.reason for r in fleet)
    assert "no encoder frame for 30 ms" in reasons and "no progress along piece" in reasons


@pytest.mark.slow
def test_the_distance_ball_and_a_first_frame_never_seen_end_trials_alike(
    recording: Path,
) -> None:
    # with K_φ = 4 cm the check refuses this path (each trial is checked with its own
    # configuration): forced, as `sirius replay --force` would run it
    fleet = evaluate([recording], [ENDS], controllers=("pf",), engine="fleet", force=True)
    assert_same_rows(fleet, evaluate([recording], [ENDS], controllers=("pf",), engine="loop",
                                     force=True))
    assert any(r.reason.startswith("d_q = ") and "2K_φ = 0.08 m" in r.reason for r in fleet)
    unseen = [r for r in fleet if r.steps == 0]
    assert unseen and all(r.reason == "no encoder frame for 30 ms" and math.isnan(r.max_e_y)
                          for r in unseen)


@pytest.mark.slow
def test_delayed_frames_are_left_to_the_loop_and_peers_give_its_rows(recording: Path) -> None:
    loaded = load_path(recording, SiriusConfig())
    model = loaded.model
    trials = [FleetTrial(loaded.config, offset_pose(model.end_pose, (0.0, 0.01, 0.0)),
                         ChairParams(delay_rate=rate), 3) for rate in (0.0, 0.1)]
    codec = ChairCodec(loaded.config.can)
    out = Fleet(model, trials, codec, PathReference.from_model(model)).run()
    assert [o.supported for o in out] == [True, False]
    assert out[0].outcome == COMPLETED and out[1].outcome == ""
    scenario = Scenario("mixed", axes=(("chair.delay_rate", (0.0, 0.1)),),
                        seeds=tuple(range(batch.FLEET_MIN)))
    every = ("pf", "kanayama", "pure-pursuit")
    fleet = evaluate([recording], [scenario], controllers=every, engine="fleet")
    assert_same_rows(fleet, evaluate([recording], [scenario], controllers=every, engine="loop"))
    engines = [r.engine for r in fleet]  # controller-minor: each seed's three, then the next
    assert engines == ([batch.LOCK_STEP] * 3 * batch.FLEET_MIN
                       + ["per-trial"] * 3 * batch.FLEET_MIN)


@pytest.mark.slow
def test_each_row_says_which_engine_ran_it_and_a_failed_fleet_is_logged(
    recording: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture,
) -> None:
    both = ("pf", "kanayama")
    enough = Scenario("enough", seeds=tuple(range(batch.FLEET_MIN)))
    rows = evaluate([recording], [enough], controllers=both)
    assert {r.engine for r in rows} == {batch.LOCK_STEP}  # peers too
    few = evaluate([recording], [Scenario("few", seeds=tuple(range(batch.FLEET_MIN - 1)))],
                   controllers=both)
    assert {r.engine for r in few} == {"per-trial"}  # too few for a fleet to pay

    def broken(self: Fleet) -> list[Any]:
        raise RuntimeError("a fleet that fails")

    monkeypatch.setattr(Fleet, "run", broken)
    with caplog.at_level("WARNING", logger="sirius_cli.batch"):
        fallen = evaluate([recording], [enough], controllers=("pf",))
    assert {r.engine for r in fallen} == {"per-trial"}
    assert fallen[0].outcome == rows[0].outcome
    assert "lock-step engine failed" in caplog.text


def test_a_fleet_needs_one_b_phi(recording: Path) -> None:
    loaded = load_path(recording, SiriusConfig())
    configs = [loaded.config.with_overrides({"gains.b_phi": b}) for b in (0.25, 0.3)]
    trials = [FleetTrial(c, loaded.model.end_pose, ChairParams(), 1) for c in configs]
    with pytest.raises(ValueError, match="share b_phi"):
        Fleet(loaded.model, trials, ChairCodec(loaded.config.can),
              PathReference.from_model(loaded.model))


def test_piece_stack_evaluates_as_piece_point(recording: Path) -> None:
    legs = load_path(recording, SiriusConfig()).model.recovery_order()
    stack = PieceStack(legs)
    rng = np.random.default_rng(7)
    piece = rng.integers(0, len(legs), 3000)
    r = rng.uniform(-3.0, stack.r_max[piece] + 3.0)
    knots = np.array([legs[p].knots[1 + k % (len(legs[p].knots) - 2)]
                      for k, p in enumerate(piece[:600])])
    r[:200] = knots[:200]  # exactly at knots, and an ulp either side
    r[200:400] = np.nextafter(knots[200:400], -np.inf)
    r[400:600] = np.nextafter(knots[400:600], np.inf)
    r[600:620] = stack.r_max[piece[600:620]]
    got = stack.points(piece, r)
    want = np.array([tuple(legs[p].point(float(x))) for p, x in zip(piece, r, strict=True)])
    assert_array_equal(np.column_stack(got), want)  # the same operations, bit for bit


@settings(max_examples=30, deadline=None)
@given(st.floats(-0.05, 0.05), st.floats(-0.05, 0.05), st.integers(0, 10_000))
def test_the_deviation_bound_is_never_below_the_reference_distance(
    dx: float, dy: float, seed: int
) -> None:
    model = build_model()
    reference = PathReference.from_model(model)
    vertices = _Vertices.of(model, reference, 4)
    assert vertices is not None
    stack = PieceStack(model.recovery_order())
    rng = np.random.default_rng(seed)
    leg = rng.integers(0, len(stack.pieces), 200)
    r = rng.uniform(-0.5, stack.r_max[leg] + 0.5)
    p = stack.points(leg, r)
    x, y = p.x + dx + rng.normal(0, 0.01, 200), p.y + dy + rng.normal(0, 0.01, 200)
    bound = vertices.bound(leg, r, x, y)
    exact = reference.distances(np.column_stack((x, y)))
    assert np.all(bound >= exact)
    inside = (r >= 0.0) & (r <= stack.r_max[leg])
    assert np.all(np.isinf(bound[~inside])) and np.all(np.isfinite(bound[inside]))


@functools.cache
def build_model() -> PathModel:
    return build_path(segment_samples(GEOMETRY, LEGS, dt=0.1), GEOMETRY)


@pytest.mark.slow
def test_nothing_falls_back_to_the_loop_that_the_fleet_models(
    recording: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The equality tests above compare the fleet, not the loop with itself."""
    calls: list[str] = []
    real = batch.run_trial

    def counting(chunk: Any, spec: Any, *args: Any) -> TrialResult:
        calls.append(spec.controller)
        return real(chunk, spec, *args)

    monkeypatch.setattr(batch, "run_trial", counting)
    rows = evaluate([recording], [GUARDS], controllers=("pf", "kanayama"), engine="fleet")
    assert len(rows) == 2 * GUARDS.size and calls == []  # the peers run in the fleet too


@pytest.mark.slow
def test_a_fleet_that_fails_leaves_its_trials_to_the_loop(
    recording: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    scenario = Scenario("some", initial_errors=((0.0, 0.02, 0.0),),
                        seeds=tuple(range(1, batch.FLEET_MIN + 1)))
    loop = evaluate([recording], [scenario], controllers=("pf",), engine="loop")

    def broken(self: Fleet) -> None:
        raise ValueError("signal SpeedRight has a NamedSignalConversion")

    monkeypatch.setattr(Fleet, "__post_init__", broken)
    assert_same_rows(evaluate([recording], [scenario], controllers=("pf",)), loop)
