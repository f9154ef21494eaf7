"""The recovery engine on chairs that lag, wait and cannot accelerate at will (issue 15).

Each test replays a real recording (made by ``sirius record``'s recorder on the simulated
chair) on a simulated chair with a motor lag, a command delay and an acceleration limit,
through the same engine ``sirius replay`` and ``sirius batch`` run, and compares the
recovery with the chair model (the ``[chair]`` table) against the kinematic one.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_array_equal

from sirius_cli import elementwise as ew
from sirius_cli.batch import (
    TrialLog,
    evaluate,
    load_path,
    plan_trial,
    refuse_failing,
    simulate_trial,
)
from sirius_cli.bound import Tube
from sirius_cli.config import ChairDynamics, RecoveryTuning, SiriusConfig
from sirius_cli.control import PathFollower, StepResult
from sirius_cli.dynamics import motor_response
from sirius_cli.engine import (
    COMPLETED,
    MotionTables,
    PaperFollower,
    Recovery,
    RecoveryEngine,
    Settings,
    _drive,
    follower_for,
)
from sirius_cli.kinematics import arc_step, offset_pose
from sirius_cli.path import PathModel
from sirius_cli.peers import Kanayama, PurePursuit, PursuitParams
from sirius_cli.recorder import Recorder, record_sim
from sirius_cli.recovery import StepOutput
from sirius_cli.replay import Reading, ReplayOutcome, run_link
from sirius_cli.scenarios import Scenario
from sirius_cli.trial import SimLink
from sirius_drivers.chair import ChairParams
from sirius_drivers.script import load_script

STRESS = Path(__file__).resolve().parents[1] / "sample_logs" / "stress"
LAGGING = ChairDynamics(motor_lag=0.25, delay=0.03, max_wheel_accel=2.5)
"""An ordinary powered wheelchair with a person in it (issue 15)."""
KINEMATIC = ChairDynamics(motor_lag=0.0, delay=0.0, max_wheel_accel=1e4, max_wheel_speed=200)
"""The model of a chair that obeys at once: no inner loop, no plan (the recovery of old)."""
UNGUARDED = RecoveryTuning(mismatch_time=60.0)
"""Without the model-mismatch guard, as the recovery of old (a kinematic model is a wrong
``[chair]`` for a lagging chair, which the guard rightly stops)."""


def record(script: str, folder: Path, chair: ChairDynamics = LAGGING) -> Path:
    """Drive a stress script on the simulated ``chair`` and record it as ``sirius record``."""
    path = folder / f"{script}.mcap"
    params = ChairParams.from_dynamics(chair)
    with Recorder(path, replace(SiriusConfig(), chair=chair)) as recorder:
        record_sim(load_script(STRESS / f"{script}.toml"), recorder, seed=1,
                   motor_tau=params.motor_tau, delay=params.delay,
                   max_wheel_accel=params.max_wheel_accel)
    return path


@pytest.fixture(scope="module")
def arc(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Half a turn on a 5 cm radius, recorded on the lagging chair."""
    return record("arc_r5_left", tmp_path_factory.mktemp("engine"))


@pytest.fixture(scope="module")
def turns(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Out, half a turn on the spot, back alongside: three pieces, two jumps."""
    return record("line_spin_line", tmp_path_factory.mktemp("engine"))


def recover(path: Path, model: ChairDynamics, chair: ChairParams | None = None,
            tuning: RecoveryTuning | None = None) -> tuple[ReplayOutcome, TrialLog]:
    """One replay of ``path`` on the lagging simulated chair (or ``chair``) with ``model``."""
    config = replace(SiriusConfig(), chair=model, recovery=tuning or RecoveryTuning())
    loaded = load_path(path, config)
    plan = plan_trial(loaded.model, loaded.config, PathFollower(loaded.config.gains),
                      chair=chair or ChairParams.from_dynamics(LAGGING), seed=2)
    log = TrialLog()
    return simulate_trial(plan, log), log


def max_e_y(log: TrialLog) -> float:
    return max(abs(s.e_y) for s in log.states)


def rest_distance(log: TrialLog) -> float:
    """Where the chair came to rest (the run's last true pose) from the start, m."""
    return float(np.hypot(log.truth[-1].x, log.truth[-1].y))


def test_the_inner_loop_keeps_a_lagging_chair_on_a_tight_arc(arc: Path) -> None:
    modelled, with_model = recover(arc, LAGGING)
    kinematic, without = recover(arc, KINEMATIC, tuning=UNGUARDED)
    assert modelled.outcome == kinematic.outcome == COMPLETED
    assert max_e_y(with_model) < 0.005
    assert max_e_y(without) > 3 * max_e_y(with_model)


def test_a_long_command_delay_is_predicted_away(tmp_path: Path) -> None:
    # 60 ms at 0.4 m/s is 2.4 cm of travel: stepped on the odometry pose, the law acts on a
    # pose the chair has left (max |e_y| 1.5 cm on this S); on the pose 60 ms ahead, 0.5 cm
    slow = ChairDynamics(motor_lag=0.1, delay=0.06, max_wheel_accel=15.0)
    path = record("reverse_s", tmp_path, slow)
    outcome, log = recover(path, slow, ChairParams.from_dynamics(slow))
    assert outcome.outcome == COMPLETED
    assert max_e_y(log) < 0.008


@pytest.mark.slow
def test_a_lagging_chair_comes_to_rest_on_the_start(turns: Path) -> None:
    outcome, log = recover(turns, LAGGING)
    assert outcome.outcome == COMPLETED and outcome.jumps == 2 and outcome.rested
    assert rest_distance(log) < 0.01
    _, old = recover(turns, KINEMATIC, tuning=UNGUARDED)
    assert rest_distance(old) > rest_distance(log) + 0.005  # it coasted past before


@pytest.mark.parametrize(("chair", "script", "within"), [
    # 0.5 rad/s² brakes for longer than its lag: the end prediction must include the ramp
    # (v²/2A), or the zero command comes late (1.0 cm past the start without it in the end
    # prediction, 1.35 cm with the plan and ramps unaware of it too)
    pytest.param(ChairDynamics(motor_lag=0.01, delay=0.03, max_wheel_accel=0.5),
                 "line_spin_line", 0.008, id="weak-in-acceleration", marks=pytest.mark.slow),
    # the remaining distance is of the pose a delay ahead, so the coast adds no travel during
    # the delay, and the zero command goes at the step whose predicted rest is nearest the
    # start (end_tolerance), not the first within rest_distance: 1.0 mm from the start, 3.8 mm
    # short with the delay counted twice, 3.0 mm short at the first step within 3 mm
    pytest.param(ChairDynamics(motor_lag=0.1, delay=0.08, max_wheel_accel=2.5),
                 "reverse_s", 0.0015, id="nearest-step-after-a-long-delay"),
    # motors lagging 0.38/0.41 s brake over v·τ, longer than the ramp's own stop: the last
    # leg's K_mov is held to the speed whose braking ends on the start, or the chair is still
    # faster than jump_speed when its predicted rest reaches the start and rolls on (0.79 cm)
    pytest.param(ChairDynamics(motor_lag=0.38, motor_lag_left=0.41, delay=0.04,
                               max_wheel_accel=3.0),
                 "line_spin_line", 0.005, id="sluggish", marks=pytest.mark.slow),
])
def test_the_chair_comes_to_rest_on_the_start(tmp_path: Path, chair: ChairDynamics,
                                              script: str, within: float) -> None:
    path = record(script, tmp_path, chair)
    outcome, log = recover(path, chair, ChairParams.from_dynamics(chair))
    assert outcome.outcome == COMPLETED and outcome.rested
    assert rest_distance(log) < within


def test_the_inner_loop_leads_each_wheel_by_its_own_lag(tmp_path: Path) -> None:
    # a chair whose left motor lags 0.3 s and right 0.2 s: with its own lag per wheel the arc
    # is followed to 0.01 cm; a table of the mean lag leads one wheel too much and the other
    # too little (0.39 cm)
    uneven = ChairDynamics(motor_lag=0.2, motor_lag_left=0.3, delay=0.04, max_wheel_accel=3.0)
    path = record("arc_r5_left", tmp_path, uneven)
    mean = ChairDynamics(motor_lag=0.25, delay=0.04, max_wheel_accel=3.0)
    chair = ChairParams.from_dynamics(uneven)
    assert chair.taus == (0.2, 0.3)
    own, with_own = recover(path, uneven, chair)
    _, with_mean = recover(path, mean, chair)
    assert own.outcome == COMPLETED
    assert max_e_y(with_own) < 0.001
    assert max_e_y(with_mean) > 3 * max_e_y(with_own)


def test_the_commands_lead_the_law_and_never_ask_past_the_limits(arc: Path) -> None:
    _, log = recover(arc, LAGGING)
    law = np.array([[s.wheel_right, s.wheel_left] for s in log.states])
    sent = np.array([[s.command_right, s.command_left] for s in log.states])
    lead = np.abs(sent - law)
    assert lead.max() > 0.01  # the inner loop acts
    cap = LAGGING.max_wheel_accel * (LAGGING.motor_lag + LAGGING.delay)
    assert lead.max() <= cap + 1e-9
    assert np.abs(sent).max() <= LAGGING.max_wheel_speed + 1e-9


def test_a_kinematic_model_sends_the_laws_speeds_exactly(arc: Path) -> None:
    _, log = recover(arc, ChairDynamics(motor_lag=0.0, delay=0.0))
    for s in log.states:
        assert (s.command_right, s.command_left) == (s.wheel_right, s.wheel_left)


def test_a_blocked_wheel_aborts_on_the_model_mismatch(turns: Path) -> None:
    blocked = ChairParams.from_dynamics(LAGGING, max_wheel_accel_left=1e-6)
    outcome, _ = recover(turns, LAGGING, blocked)
    assert outcome.outcome == "aborted"
    assert "the left wheel turns at" in outcome.reason and "chair model" in outcome.reason
    # without the guard the same chair is caught later, by an error limit (or not at all)
    patient = RecoveryTuning(mismatch_time=60.0)
    late, _ = recover(turns, LAGGING, blocked, patient)
    assert "chair model" not in late.reason
    assert late.duration > outcome.duration


def test_a_wrong_chair_table_aborts_on_the_model_mismatch(turns: Path) -> None:
    weak = ChairParams.from_dynamics(LAGGING, max_wheel_accel=0.3)  # not the table's 2.5
    outcome, _ = recover(turns, LAGGING, weak)
    assert outcome.outcome == "aborted" and "chair model" in outcome.reason


def test_a_kinematic_table_for_a_lagging_chair_is_a_mismatch(turns: Path) -> None:
    outcome, _ = recover(turns, KINEMATIC)
    assert outcome.outcome == "aborted" and "chair model" in outcome.reason


@pytest.mark.slow
def test_a_model_half_or_one_and_a_half_the_chair_still_recovers(turns: Path) -> None:
    for scale in (0.5, 1.5):
        model = ChairDynamics(motor_lag=LAGGING.motor_lag * scale, delay=LAGGING.delay * scale,
                              max_wheel_accel=LAGGING.max_wheel_accel * scale)
        outcome, log = recover(turns, model)
        assert outcome.outcome == COMPLETED, (scale, outcome.reason)
        assert max_e_y(log) < 0.03 and rest_distance(log) < 0.03


@pytest.mark.slow
def test_batch_reports_the_same_rest_as_the_replay_loop(turns: Path) -> None:
    scenario = Scenario("lag", axes=(("chair.motor_tau", (0.25,)), ("chair.delay", (0.03,)),
                                     ("chair.max_wheel_accel", (2.5,))), seeds=(2,))
    config = replace(SiriusConfig(), chair=LAGGING)
    fleet = evaluate([turns], [scenario], controllers=("pf",), config=config)
    loop = evaluate([turns], [scenario], controllers=("pf",), config=config, engine="loop")
    assert fleet[0].end_distance_true == pytest.approx(loop[0].end_distance_true, abs=1e-9)
    assert fleet[0].end_distance_true < 0.01


def test_the_plan_never_asks_the_wheels_for_more_than_their_share(turns: Path) -> None:
    config = replace(SiriusConfig(), chair=LAGGING)
    loaded = load_path(turns, config)
    engine = RecoveryEngine(loaded.model, [loaded.config], PaperFollower())
    k = engine.tables.plans[0]
    assert k.max() <= config.gains.k_mov + 1e-12
    assert k.min() >= config.recovery.k_mov_min - 1e-12


@dataclass
class Bursty:
    """A link whose every ``every``-th encoder frame comes late, together with the next:
    stamped a microsecond before it (an adapter's batch, a loop catching up after a stall)."""

    inner: SimLink
    every: int = 15
    count: int = 0
    queue: list[Reading] = field(default_factory=list)

    def receive(self, timeout: float) -> Reading | None:
        if self.queue:
            return self.queue.pop(0)
        reading = self.inner.receive(timeout)
        if reading is None or reading.counts is None:
            return reading
        self.count += 1
        if self.count % self.every:
            return reading
        following = self.inner.receive(timeout)
        while following is not None and following.counts is None:
            following = self.inner.receive(timeout)
        if following is None:
            return reading
        self.queue.append(following)
        return reading._replace(t=following.t - 1e-6)

    def command(self, wheel_right: float, wheel_left: float) -> None:
        self.inner.command(wheel_right, wheel_left)

    def stop(self) -> bool:
        return self.inner.stop()


@pytest.mark.slow
def test_frames_that_come_in_bursts_do_not_upset_the_recovery(turns: Path) -> None:
    """Two encoder frames a microsecond apart carry the counts of a whole period: a wheel
    speed estimated over that gap was hundreds of rad/s, the pose predicted ahead hundreds of
    metres off, and the replay aborted (seen on a loaded bus). The speed is measured over at
    least SPEED_WINDOW, so such bursts change nothing that matters."""
    config = replace(SiriusConfig(), chair=LAGGING)
    loaded = load_path(turns, config)
    outcomes = []
    for every in (10**9, 15):  # never, then every 15th frame
        plan = plan_trial(loaded.model, loaded.config, PathFollower(loaded.config.gains),
                          chair=ChairParams.from_dynamics(LAGGING), seed=2)
        inner = SimLink.open(plan.chair)
        log = TrialLog()
        outcome = run_link(Bursty(inner, every), plan.recovery, plan.start, log,
                           truth=inner.truth, clock=lambda link=inner: link.node.chair.t)
        outcomes.append((outcome, max_e_y(log)))
    (smooth, smooth_e_y), (bursty, bursty_e_y) = outcomes
    assert smooth.outcome == bursty.outcome == COMPLETED, bursty.reason
    assert bursty_e_y < smooth_e_y + 0.005


UNEVEN = {"motor_tau": 0.15, "motor_tau_left": 0.3, "delay": 0.02, "max_wheel_accel": 4.0,
          "radius_scale_left": 0.996}
"""Issue 19's chair: the faster motor stops first, and the chair curls into each stop."""


@pytest.fixture(scope="module")
def curled(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, tuple[Tube, ...]]:
    """five_pieces recorded on the uneven chair, and the leaving tubes ``check`` gives it."""
    path = tmp_path_factory.mktemp("curled") / "five_pieces.mcap"
    here = Path(__file__).resolve().parents[1] / "sample_logs" / "five_pieces.toml"
    config = replace(SiriusConfig(), chair=LAGGING)
    with Recorder(path, config) as recorder:
        record_sim(load_script(here), recorder, seed=1, **UNEVEN)
    loaded = load_path(path, config)
    return path, refuse_failing(loaded.model, loaded.config, str(path), force=False).tubes


def pushed(path: Path, tubes: tuple[Tube, ...], offset: float,
           when: Callable[[StepOutput], bool]) -> str:
    """Recover ``path`` on a chair that obeys at once (the law's ν, ω integrated exactly),
    pushed ``offset`` m sideways after each step ``when`` picks; the reason it ended."""
    config = replace(SiriusConfig(), chair=KINEMATIC, recovery=UNGUARDED)
    loaded = load_path(path, config)
    recovery = Recovery(loaded.model, PathFollower(loaded.config.gains), loaded.config, tubes)
    q, dt = loaded.model.end_pose, 0.01
    for k in range(30_000):
        out = recovery.step(k * dt, q)
        if out.done:
            return out.abort or "completed"
        assert out.state is not None
        q = arc_step(*q, out.state.nu * dt, out.state.omega * dt)
        if when(out):
            q = offset_pose(q, (0.0, offset, 0.0))
    raise AssertionError("the recovery did not end")


def kicked(path: Path, tubes: tuple[Tube, ...], offset: float) -> str:
    """:func:`pushed` at each jump."""
    return pushed(path, tubes, offset, lambda out: any(e.kind == "jump" for e in out.events))


@pytest.mark.slow
def test_a_chair_off_a_waived_start_by_more_than_its_tube_aborts(
        curled: tuple[Path, tuple[Tube, ...]]) -> None:
    """Where ``check`` waived the uniqueness bound next to a fixed point, it certified the
    leg's start only for d_q within the tube's radius (docs/fixed_points.md): a chair pushed
    further than that off the path at a jump aborts there, naming the tube; one pushed less
    goes on. Without tubes (a path where nothing was waived) the same push is not judged."""
    path, tubes = curled
    assert tubes, "the uneven chair's braking curls are waived"
    smallest = min(t.radius for t in tubes)
    far = kicked(path, tubes, smallest + 0.01)
    assert "within which sirius check found the path unique there" in far, far
    assert kicked(path, tubes, 0.005) == "completed"
    assert "found the path unique" not in kicked(path, (), smallest + 0.01)


def pushed_in(path: Path, tubes: tuple[Tube, ...], offset: float) -> str:
    """:func:`pushed` once, as the recovery enters the first tube's stretch."""
    tube, done = tubes[0], []

    def entering(out: StepOutput) -> bool:
        state = out.state
        inside = (state is not None and state.piece == tube.piece
                  and tube.r_start <= state.r <= tube.r_end)
        if inside and not done:
            done.append(True)
            return True
        return False

    return pushed(path, tubes, offset, entering)


@pytest.mark.slow
def test_a_chair_off_a_tube_inside_a_piece_aborts_there() -> None:
    """Where check held a stretch inside a piece to a tube (``bound.SIDE_TUBE``), the
    supervisor aborts a chair whose d_q there exceeds the tube's radius, naming it, and
    lets one within it go on; the same push without the tube is not judged."""
    path = Path(__file__).resolve().parents[1] / "sample_logs" / "five_pieces.mcap"
    loaded = load_path(path, SiriusConfig())
    piece = loaded.model.pieces[2]
    middle = 0.5 * piece.r_max
    tube = (Tube(piece.index, middle - 2.0, middle + 2.0, 0.03),)
    far = pushed_in(path, tube, 0.05)
    assert f"on piece {piece.index}: beyond the 3.0 cm within which sirius check found the " \
           "path unique there" in far, far
    assert pushed_in(path, tube, 0.01) == "completed"
    assert pushed_in(path, (Tube(piece.index, middle - 2.0, middle + 2.0, math.inf),),
                     0.05) == "completed"


# -- the peers in the engine ---------------------------------------------------------------------


PEERS = (Kanayama(), pytest.param(PurePursuit(PursuitParams(resolution=0.25)),
                                  marks=pytest.mark.slow))
"""The peers; pure pursuit on a coarser grid than its default (the same code, sooner)."""


def _fields(values: StepResult, j: int | None) -> list[float]:
    """A step's numbers (the path point's too) of the trial at ``j`` (None: one trial's)."""
    flat = [*values[:9], values.status, values.law, *values.des]
    return [float(v if j is None else np.asarray(v)[j]) for v in flat]


@pytest.mark.parametrize("peer", PEERS, ids=("kanayama", "pure-pursuit"))
def test_a_batch_of_peers_steps_as_its_replays(peer: Kanayama | PurePursuit,
                                               three_pieces: PathModel) -> None:
    """Three trials of a peer stepped together over arrays (those still going, a subset once
    some end) give the values each gives stepped alone over floats, bit for bit; through
    the jumps between the three pieces and the end."""
    model = three_pieces
    config = replace(SiriusConfig(), chair=KINEMATIC, recovery=UNGUARDED)
    offsets = [(0.0, -0.02, 0.0), (0.0, 0.0, 0.04), (0.0, 0.03, -0.1)]
    starts = [offset_pose(model.end_pose, o) for o in offsets]
    batch = RecoveryEngine(model, [config] * len(starts), follower_for(peer))
    alone = [RecoveryEngine(model, [config], follower_for(peer)) for _ in starts]
    poses, live, dt, jumped = [list(q) for q in starts], list(range(len(starts))), 0.01, 0
    for k in range(3000):
        ids = np.array(live, dtype=np.intp)
        q = tuple(np.array([poses[i][c] for i in live]) for c in range(3))
        many = batch.step(ids, k * dt, q)  # type: ignore[arg-type]
        for j, i in enumerate(live):
            one = alone[i].step(0, k * dt, (poses[i][0], poses[i][1], poses[i][2]))
            assert_array_equal(_fields(one.values, None), _fields(many.values, j), str((k, i)))
            assert (one.done, one.jumped) == (bool(many.done[j]), bool(many.jumped[j]))
            assert batch.reason(many, j) == alone[i].reason(one, 0) if one.done else True
            jumped += bool(one.jumped)
            nu, omega = float(one.values.nu), float(one.values.omega)
            poses[i] = list(arc_step(*poses[i], nu * dt, omega * dt))
        live = [i for j, i in enumerate(live) if not many.done[j]]
        if not live:
            break
    assert not live and jumped > 0


WHEEL_SPEEDS = st.one_of(st.sampled_from([0.0, -0.0, 1e-300, -2.5]),
                         st.floats(-20.0, 20.0, allow_subnormal=True))


@settings(max_examples=100, deadline=None)
@given(speeds=st.lists(WHEEL_SPEEDS, min_size=12, max_size=12),
       commands=st.lists(WHEEL_SPEEDS, min_size=12, max_size=12),
       lags=st.lists(st.sampled_from([0.0, 0.05, 0.2, 1.5]), min_size=2, max_size=2),
       delays=st.lists(st.sampled_from([0.0, 0.03]), min_size=2, max_size=2),
       accels=st.lists(st.sampled_from([0.5, 3.0, 1e4]), min_size=2, max_size=2),
       dts=st.lists(st.sampled_from([0.0, 1e-6, 0.01, 0.05]), min_size=2, max_size=2))
def test_the_drive_model_is_the_motor_response_without_brake_bit_for_bit(
        speeds: list[float], commands: list[float], lags: list[float], delays: list[float],
        accels: list[float], dts: list[float]) -> None:
    """The engine's six drives per trial (model, fast, slow for each wheel) advance as the
    chair's own :func:`motor_response` with no brake — bit for bit, the sign of a zero too —
    and a drive of no lag takes its command at once (once any time has passed)."""
    configs = [replace(SiriusConfig(), chair=ChairDynamics(motor_lag=lag, delay=delay,
                                                           max_wheel_accel=accel))
               for lag, delay, accel in zip(lags, delays, accels, strict=True)]
    s = Settings.of(configs)
    speed = np.array(speeds).reshape(6, 2)
    command = np.array(commands).reshape(6, 2)
    dt = np.array(dts)
    lagged = s.drive_lag > 0.0
    after, _ = motor_response(speed, command, dt, np.where(lagged, s.drive_lag, 1.0),
                              s.drive_accel, 0.0)
    expected = np.where(lagged, after, np.where(dt > 0.0, command, speed))
    got = _drive(speed, command, dt, s)
    assert got.tobytes() == expected.tobytes()


def test_settings_of_some_trials_are_their_columns_gathered() -> None:
    """Settings.take gathers every column at once from a stack: each column is that of the
    trials taken, bit for bit, rows of wheels and drives included, by indices or a mask, and
    a take of a take too."""
    configs = [replace(SiriusConfig(), chair=ChairDynamics(motor_lag=0.1 * (1 + i % 3),
                                                           delay=0.01 * i))
               for i in range(12)]
    s = Settings.of(configs)
    for rows in (np.array([3, 7, 7, 1, 11]), np.arange(12) % 3 == 0):
        some = s.take(rows)
        for name, column in s.columns.items():
            assert some.columns[name].tobytes() == np.asarray(column)[..., rows].tobytes()
            assert getattr(some, name) is some.columns[name]
        again = some.take(np.array([0, 2]))
        for name, column in some.columns.items():
            assert again.columns[name].tobytes() == np.asarray(column)[..., [0, 2]].tobytes()


@pytest.fixture(scope="module")
def tables() -> MotionTables:
    """The motion tables of a sample recording's legs (three pieces)."""
    sample = Path(__file__).resolve().parents[1] / "sample_logs" / "bathroom.mcap"
    loaded = load_path(sample, SiriusConfig())
    return RecoveryEngine(loaded.model, [loaded.config], PaperFollower()).tables


@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_a_motion_table_lookup_from_any_hint_finds_the_searched_interval(
        tables: MotionTables, data: st.DataObject) -> None:
    """The engine looks each trial's r up from the interval of its last r: a hint that
    holds r is the answer, any other (another leg's, off the table, one interval off) is
    searched again — the same intervals as a search from nothing, and so the same
    remaining distance, bit for bit."""
    legs = len(tables.grids.grids)
    n = 16
    leg = np.array(data.draw(st.lists(st.integers(0, legs - 1), min_size=n, max_size=n)))
    end = tables.grids.end[leg]
    share = np.array(data.draw(st.lists(st.floats(-0.2, 1.2), min_size=n, max_size=n)))
    r = share * end
    cells = len(tables.grids.values)
    hint = np.array(data.draw(st.lists(st.integers(-1, cells), min_size=n, max_size=n)))
    searched = tables.interval(leg, r)
    near = np.clip(searched + np.array(data.draw(st.lists(st.integers(-1, 1), min_size=n,
                                                          max_size=n))), 0, cells - 2)
    for guess in (hint, near, searched):
        found = tables.interval(leg, r, guess.astype(np.intp))
        assert np.array_equal(found, searched)
        again, fresh = tables.remaining(leg, r, found), tables.remaining(leg, r)
        assert ew.as_array(again).tobytes() == ew.as_array(fresh).tobytes()
