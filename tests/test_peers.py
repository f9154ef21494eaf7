"""Peer controllers: Kanayama's tracking and pure pursuit, against the path follower (§6)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

from sirius_cli import peers
from sirius_cli.config import Gains, RobotGeometry
from sirius_cli.control import Controller, ControllerState, Law, PathFollower, Status
from sirius_cli.path import PathPoint, Piece, PieceStack, build_path
from sirius_cli.peers import (
    Kanayama,
    KanayamaGains,
    PurePursuit,
    PursuitParams,
    carrot,
    grid_rows,
    kanayama_law,
    nearest_xy,
    onto_ellipse,
    piece_rows,
    reference_rate,
    robot_frame_errors,
    stack_rows,
)
from sirius_cli.plant import SimResult, path_errors_along, simulate
from tests.conftest import circle_piece, line_piece, segment_samples, spin_piece

GEO = RobotGeometry()
PAPER = Gains(k_mov=0.5, tau_xy=0.5, tau_phi=0.5)








LINE = line_piece()
SPIN = spin_piece()


# -- formulas by hand ------------------------------------------------------------------------------


def test_robot_frame_errors_and_kanayama_law_by_hand() -> None:
    ref = PathPoint(1.0, 1.0, math.pi / 2 + 0.2, 0.0, 0.0, 0.0, 0.0)
    # robot at the origin facing +Y: the reference is 1 m ahead and 1 m to the right
    x_e, y_e, th_e = robot_frame_errors((0.0, 0.0, math.pi / 2), ref)
    assert_allclose((x_e, y_e, th_e), (1.0, -1.0, 0.2), atol=1e-15)
    gains = KanayamaGains()
    v, w = kanayama_law(0.5, 0.1, (0.01, -0.02, 0.2), gains)
    assert v == pytest.approx(0.5 * math.cos(0.2) + 20.0 * 0.01)
    assert w == pytest.approx(0.1 + 0.5 * (6.0 * -0.02 + 3.2 * math.sin(0.2)))


def test_reference_moves_on_the_exigency() -> None:
    line = LINE.point(10.0)
    assert reference_rate(line, 1, 0.5, 0.25) * line.nu == pytest.approx(0.5)
    spin = SPIN.point(10.0)
    assert reference_rate(spin, -1, 0.5, 0.25) * spin.omega == pytest.approx(-2.0)
    assert onto_ellipse(1.0, 4.0, 0.5, 0.25) == pytest.approx((0.5 / math.sqrt(2),
                                                               2.0 / math.sqrt(2)))
    assert onto_ellipse(0.1, 0.2, 0.5, 0.25) == (0.1, 0.2)


def test_carrot_is_lookahead_away_and_the_end_when_none() -> None:
    params = PursuitParams(lookahead=0.6)
    r = carrot(LINE, (0.0, 0.0, 0.0), 0.0, 1, params)
    assert LINE.point(r).x == pytest.approx(0.6, abs=1e-6)
    assert carrot(LINE, (11.9, 0.0, 0.0), 238.0, 1, params) == LINE.r_max
    r_back = carrot(LINE, (6.0, 0.0, math.pi), 120.0, -1, params)
    assert LINE.point(r_back).x == pytest.approx(5.4, abs=1e-6)
    assert carrot(SPIN, (0.05, 0.0, 0.0), 3.0, 1, params) == SPIN.r_max  # no XY extent
    nearest = LINE.point(nearest_xy(LINE, 2.02, 0.3, 30.0, 50.0, 0.05)).x
    assert nearest == pytest.approx(2.02, abs=1.5e-3)  # the grid step is 0.05 r ≈ 2.5 mm


CIRCLE = circle_piece(0.4)
"""A circle smaller than the lookahead: from inside it, the distance along the path is not
monotonic, and from its centre no point is at L."""


@settings(max_examples=80, deadline=None)
@given(data=st.data(), rounds=st.sampled_from([peers.TRACE_ROUNDS, 1, 3]),
       lookahead=st.sampled_from([0.3, 0.6, 0.8]), resolution=st.sampled_from([0.05, 0.37]))
def test_the_traced_carrot_is_the_scanned_one_bit_for_bit(
        data: st.DataObject, rounds: int, lookahead: float, resolution: float) -> None:
    """The carrot search skips the grid points its rate bound vouches for, and gives the
    point-by-point scan's carrot exactly (trials cut short of rounds are scanned on)."""
    stack = PieceStack((LINE, SPIN, CIRCLE))
    n = 24
    legs = np.array(data.draw(st.lists(st.integers(0, 2), min_size=n, max_size=n)))
    near = np.array(data.draw(st.lists(st.floats(0.0, 1.0), min_size=n, max_size=n)))
    off = np.array(data.draw(st.lists(st.floats(-0.6, 0.6), min_size=2 * n, max_size=2 * n)))
    sigma = data.draw(st.sampled_from([-1, 1]))
    r_near = near * stack.r_max[legs]
    rows = stack_rows(stack, legs)
    px, py = rows(np.arange(n), r_near[:, None])
    x, y = px[:, 0] + off[:n], py[:, 0] + off[n:]
    x[legs == 2] = np.where(near[legs == 2] < 0.2, 0.0, x[legs == 2])  # some at the centre
    y[legs == 2] = np.where(near[legs == 2] < 0.2, 0.4, y[legs == 2])
    end = stack.r_max[legs] if sigma > 0 else 0.0 * stack.r_max[legs]
    params = PursuitParams(lookahead=lookahead, resolution=resolution)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(peers, "TRACE_ROUNDS", rounds)
        got = peers.carrot_rows(rows, x, y, r_near, sigma, end, params)
    todo = np.flatnonzero(sigma * (end - r_near) > 0.0)
    want = end.copy()
    want[todo] = peers._scan(rows, x, y, r_near[todo], sigma, end, params, todo)
    assert got.tobytes() == want.tobytes()


# -- line with large initial errors: PF vs Kanayama (paper Fig. 6) ---------------------------------


def run(controller: Controller, piece: Piece, q0: tuple[float, float, float],
        t_end: float = 7.0, r0: float | None = 0.0, sigma: int = 1) -> SimResult:
    """A closed-loop RK2 run at K_mov = 0.5 m/s, dt = 10 ms (paper section 6)."""
    return simulate(controller, piece, q0, 0.01, t_end, sigma=sigma, k_mov=0.5, r0=r0,
                    closed_loop_rk2=True)


def overshoot(res: SimResult) -> float:
    """Largest excursion past the line (the start is at Y < 0)."""
    return float(np.max(res.y))


def test_kanayama_is_pulled_by_its_reference_the_follower_is_not() -> None:
    q0 = (0.0, -0.3, 0.5)
    pf, tt = run(PathFollower(PAPER), LINE, q0), run(Kanayama(), LINE, q0)
    assert pf.final is Status.OK and tt.final is Status.OK
    assert tt.x[-1] == pytest.approx(3.5, abs=0.01)  # 7 s × 0.5 m/s
    assert LINE.point(tt.r[-1]).x == pytest.approx(3.5, abs=1e-3)  # its reference, at K_mov
    assert pf.x[-1] < tt.x[-1] - 0.05
    assert overshoot(pf) < overshoot(tt)
    # "in the end the TT method introduces more oscillations than PF"
    late = pf.t >= 3.5
    assert np.max(np.abs(pf.y[late])) < 0.5 * np.max(np.abs(tt.y[late]))
    assert abs(pf.y[-1]) < 1e-3 and abs(pf.y[-1]) < 0.1 * abs(tt.y[-1])
    # the follower stays on the ellipse; the reference pulls Kanayama far beyond it
    assert np.max(np.hypot(pf.nu, 0.25 * pf.omega)) <= 0.5 + 1e-12
    assert np.max(np.abs(tt.nu)) > 2.0


def test_heading_away_kanayama_still_oscillates_more_late() -> None:
    q0 = (0.0, -0.3, -0.5)
    pf, tt = run(PathFollower(PAPER), LINE, q0), run(Kanayama(), LINE, q0)
    late = pf.t >= 3.5
    assert np.max(np.abs(pf.y[late])) < 0.5 * np.max(np.abs(tt.y[late]))
    assert tt.x[-1] == pytest.approx(3.5, abs=0.01) and pf.x[-1] < 3.4


def test_saturated_kanayama_stays_on_the_ellipse() -> None:
    res = run(Kanayama(KanayamaGains(saturate=True)), LINE, (0.0, -0.3, 0.5))
    sizes = np.hypot(res.nu, 0.25 * res.omega)
    assert np.max(sizes) <= 0.5 + 1e-12


# -- pure pursuit ----------------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize(("sigma", "start"), [(1, 0.0), (-1, 200.0)])
def test_pure_pursuit_follows_a_line_either_way(sigma: int, start: float) -> None:
    x0 = LINE.point(start).x
    res = run(PurePursuit(), LINE, (x0, -0.3, 0.5), t_end=10.0, r0=None, sigma=sigma)
    assert res.final is Status.OK
    assert abs(res.y[-1]) < 1e-3
    assert res.nu[-1] == pytest.approx(sigma * 0.5, abs=1e-3)  # reverses when σ ν_des < 0
    assert np.all(np.hypot(res.nu, 0.25 * res.omega) <= 0.5 + 1e-12)


@pytest.mark.slow
def test_pure_pursuit_rotates_in_place_when_facing_away() -> None:
    res = run(PurePursuit(), LINE, (1.0, 0.0, 2.5), t_end=3.0, r0=None)
    assert res.law[0] == Law.ROTATE and res.nu[0] == 0.0
    assert res.omega[0] == pytest.approx(-1.8)
    assert np.any(res.law == Law.TRACK)
    plain = run(PurePursuit(PursuitParams(rotate=False)), LINE, (1.0, 0.0, 2.5), 3.0, None)
    assert not np.any(plain.law == Law.ROTATE)


# -- the zero-radius turn (paper Fig. 7) -----------------------------------------------------------


def turn_start() -> tuple[float, float, float]:
    phi0, e_x, e_y = 1.0, -0.03, -0.1
    return (math.cos(phi0) * e_x - math.sin(phi0) * e_y,
            math.sin(phi0) * e_x + math.cos(phi0) * e_y, phi0)


def path_distance(res: SimResult) -> np.ndarray:
    """d_q (6) of every pose against the turn, by the projection (7)."""
    errs = path_errors_along(SPIN, res.x, res.y, res.phi, 10.0, PAPER)
    return errs.d_q


@pytest.mark.slow
def test_only_rotate_in_place_lets_pure_pursuit_do_a_zero_radius_turn() -> None:
    q0 = turn_start()
    pf = run(PathFollower(PAPER), SPIN, q0, r0=None)
    plain = run(PurePursuit(PursuitParams(rotate=False)), SPIN, q0, r0=None)
    shim = run(PurePursuit(), SPIN, q0, r0=None)
    # the follower converges while it turns through both turns of the path
    assert pf.final is Status.OK and path_distance(pf)[-1] < 1e-3
    assert pf.r[-1] > SPIN.r_max
    # plain pure pursuit: ω = v κ, so it never turns without driving; it circles P_o
    turning = np.abs(plain.omega) > 1e-6
    assert np.all(np.abs(plain.nu[turning]) > 0.05)
    assert np.min(path_distance(plain)[-200:]) > 0.01
    assert np.max(np.hypot(plain.x, plain.y)[-200:]) < 0.15  # it stays near P_o, circling
    # with rotate-in-place it rotates to the final heading once within the goal tolerance
    assert shim.final is Status.END and np.any(shim.law == Law.ROTATE)
    end_heading = SPIN.end_pose[2]
    assert abs(math.remainder(shim.phi[-1] - end_heading, 2 * math.pi)) <= 0.05 + 0.02
    assert 0.01 < math.hypot(shim.x[-1], shim.y[-1]) <= 0.05  # no correction inside tolerance
    # ... the short way: it never follows the two turns the path contains
    assert np.max(shim.phi) - np.min(shim.phi) < 2 * math.pi
    assert np.max(pf.phi) - np.min(pf.phi) > 4 * math.pi - 1.0


def test_kanayama_cannot_correct_position_on_a_zero_radius_turn() -> None:
    # v_r = 0 on a pure turn: ω = ω_r ignores y_e, only x_e is corrected by v = K_x x_e
    res = run(Kanayama(), SPIN, turn_start(), r0=None)
    assert res.final is Status.OK
    assert math.hypot(res.x[-1], res.y[-1]) > 0.01
    assert_allclose(res.omega, 2.0, rtol=1e-9)


# -- one implementation over floats and arrays -----------------------------------------------------


@settings(max_examples=300, deadline=None)
@given(st.floats(-50.0, 300.0), st.floats(-50.0, 300.0), st.integers(2, 90))
def test_grid_rows_are_numpys_linspace(lo: float, hi: float, n: int) -> None:
    rows, valid = grid_rows(np.array([lo, hi, lo]), np.array([hi, lo, lo]), np.array([n, 2, n]))
    assert_array_equal(rows[0], np.linspace(lo, hi, n))
    assert_array_equal(rows[1][valid[1]], np.linspace(hi, lo, 2))
    assert_array_equal(rows[2], np.linspace(lo, lo, n))
    assert valid.sum(axis=1).tolist() == [n, 2, n] and np.all(rows[1][~valid[1]] == lo)


TURN = build_path(segment_samples(GEO, [("line", 1.0, 100), ("spin", math.pi / 2, 60),
                                        ("line", 0.8, 80)]), GEO)
STACK = PieceStack(TURN.recovery_order())
PEERS = (Kanayama(), Kanayama(KanayamaGains(saturate=True)), PurePursuit(),
         PurePursuit(PursuitParams(rotate=False)))
"""Controllers of every branch: with and without saturation, rotation."""

poses_near = st.tuples(st.integers(0, 2), st.floats(0.0, 1.0), st.floats(-0.4, 0.4),
                       st.floats(-0.4, 0.4), st.floats(-3.5, 3.5), st.floats(0.0, 1.0))
"""A trial: leg, where on it (share of r_max), offsets (m, m, rad), the share of K_mov."""


@settings(max_examples=40, deadline=None)
@example(PurePursuit(), [(0, 0.0, 0.0, 0.0, 0.0, 1.0), (0, 0.0, 0.01, 0.0, 1.0, 1.0),
                         (2, 0.5, 0.1, 0.0, 3.0, 0.5), (1, 0.5, 0.0, 0.0, 0.0, 0.5)], 0.01)
@given(st.sampled_from(PEERS), st.lists(poses_near, min_size=1, max_size=6),
       st.sampled_from([0.0, 0.01, 0.03]))
def test_a_peers_step_over_arrays_is_its_step_of_each_trial(
    peer: Kanayama | PurePursuit, trials: list[tuple[int, float, float, float, float, float]],
    dt: float,
) -> None:
    """Trials near the path, far off it, facing away, at the ends (pure pursuit: stopping,
    rotating and pursuing in one step): the array step of many gives, in each element, the
    float step of that trial alone, bit for bit; and the :class:`Controller`'s step."""
    legs = np.array([t[0] for t in trials], dtype=np.intp)
    r = np.array([t[1] * STACK.pieces[t[0]].r_max for t in trials])
    at = STACK.points(legs, r)
    q = (at.x + np.array([t[2] for t in trials]), at.y + np.array([t[3] for t in trials]),
         at.phi + np.array([t[4] for t in trials]))
    k_mov = 0.5 * np.array([t[5] for t in trials])
    many = peer.values(STACK.at(legs), stack_rows(STACK, legs), STACK.r_max[legs], q, r,
                       np.full(len(trials), dt), -1, k_mov)
    for j, leg in enumerate(legs.tolist()):
        piece = STACK.pieces[leg]
        one = peer.values(piece.point, piece_rows(piece), piece.r_max,
                          (float(q[0][j]), float(q[1][j]), float(q[2][j])), float(r[j]), dt,
                          -1, float(k_mov[j]))
        assert_array_equal([*one[:11], *one.des],
                           [np.asarray(v)[j] for v in (*many[:11], *many.des)])
        step = peer.step(piece, (float(q[0][j]), float(q[1][j]), float(q[2][j])),
                         ControllerState(float(r[j])), dt, -1, float(k_mov[j]))
        assert_array_equal([*step[:11], *step.des], [*one[:11], *one.des])
        assert isinstance(step.status, Status) and isinstance(step.law, Law)
