"""The path follower (paper sections 3–6): formulas by hand, sign conventions, acceptance runs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from sirius_cli.config import Gains, RobotGeometry
from sirius_cli.control import (
    ControllerState,
    Law,
    PathFollower,
    Projection,
    SolverSettings,
    Status,
    command,
    control_step,
    distance,
    exigency,
    initial_projection,
    law_line,
    limit_line,
    line_circle,
    lyapunov_rate,
    newton,
    path_errors,
    pick_on_circle,
    project,
    projection_residual,
    projection_slope,
    r_rate,
    step_values,
)
from sirius_cli.path import PathPoint, Piece, PieceStack
from sirius_cli.plant import SimResult, simulate
from tests.conftest import circle_piece, line_piece, piece_from, spin_piece

GEO = RobotGeometry()
FINE = RobotGeometry(counts_per_rev=2**22)
PAPER = Gains(k_mov=0.5, tau_xy=0.5, tau_phi=0.5)  # section 6, "Simulation Results"
CFG = SolverSettings()
K_PHI = PAPER.k_phi


# -- paths from analytic wheel-angle histories, through the path model -----------------------------


def smooth_piece(v: tuple[float, float, float], k: tuple[float, float, float, float],
                 duration: float = 30.0, geo: RobotGeometry = FINE) -> Piece:
    """Speed v0 + v1 sin(f1 t), curvature k0 + k1 sin(f2 t + p); wheel angles integrated finely."""
    t = np.linspace(0.0, duration, int(duration * 200) + 1)
    speed = v[0] + v[1] * np.sin(v[2] * t)
    turn = (k[0] + k[1] * np.sin(k[2] * t + k[3])) * speed
    step = t[1] - t[0]
    wheels = []
    for sign in (1.0, -1.0):
        rate = (speed + sign * geo.half_track * turn) / geo.wheel_radius
        wheels.append(np.concatenate(([0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * step))))
    return piece_from(t[::20], wheels[0][::20], wheels[1][::20], geo)


def pose_at(des: PathPoint, e_x: float, e_y: float, e_phi: float) -> tuple[float, float, float]:
    """The pose whose path-frame errors at ``des`` are (e_x, e_y, e_φ)."""
    c, s = math.cos(des.phi), math.sin(des.phi)
    return des.x + c * e_x - s * e_y, des.y + s * e_x + c * e_y, des.phi + e_phi


def bound13_margin(piece: Piece, k_phi: float = K_PHI, eps: float = 0.1,
                   delta: float = 2.0) -> float:
    """min over the piece of f_bound² − K'², bound (13) with K' = dK/ds."""
    _, p = piece.dense(8)
    curv = p.omega / p.nu
    slope = (p.domega * p.nu - p.omega * p.dnu) / p.nu**3
    bound = delta**2 / k_phi**2 * ((1 + k_phi**2 * curv**2) ** 2 / eps**2 - curv**2)
    return float(np.min(bound - slope**2))


# -- formulas by hand ------------------------------------------------------------------------------


POINT = PathPoint(1.0, 2.0, math.pi / 2, 0.5, 2.0, -0.4, 0.3)
SMOOTH = smooth_piece((0.4, 0.1, 0.7), (0.8, 0.6, 0.9, 1.0))


def test_errors_are_the_pose_in_the_path_frame() -> None:
    # path frame at (1, 2) facing +Y: t = +Y, n = −X
    assert_allclose(path_errors(1.5, 1.0, math.pi / 2 + 0.3, POINT), (-1.0, -0.5, 0.3),
                    atol=1e-15)
    assert_allclose(path_errors(1.0, 2.0, math.pi / 2 - 0.3 + 4 * math.pi, POINT)[2], -0.3,
                    atol=1e-12)
    assert path_errors(1.0, 2.0, math.pi / 2 + math.pi, POINT)[2] == pytest.approx(math.pi)


def test_residual_slope_and_rate_by_hand() -> None:
    # g = e_x ν + K²e_φ ω = 0.05 + 0.0625·0.2·2
    assert projection_residual(0.1, 0.2, 0.5, 2.0, 0.25) == pytest.approx(0.075)
    # D = ν² − ω ν e_y + K²ω² − K² e_φ ω' − e_x ν' = .25 − .1 + .25 − .00375 + .04
    assert projection_slope(0.1, 0.1, 0.2, POINT, 0.25) == pytest.approx(0.43625)
    # ṙ = (ν ν_des cos e_φ + K² ω ω_des)/D = (0.2 + 0.125)/0.5
    assert r_rate(0.4, 1.0, 0.0, POINT, 0.5, 0.25) == pytest.approx(0.65)
    assert distance(0.3, 0.4, 2.0, 0.25) == pytest.approx(math.sqrt(0.25 + 0.25))


def test_law_lines_by_hand() -> None:
    a, b, c = law_line(0.0, -0.3, 0.5, 0.25, 0.5, 0.5)
    assert a == pytest.approx(-0.3 * math.sin(0.5))
    assert b == pytest.approx(0.03125)
    assert c == pytest.approx(-(a * a / 0.5 + 0.0625 * 0.25 / 0.5))
    assert limit_line(0.1, 0.5, 2.0, 0.25) == pytest.approx((0.05 - 0.125, 0.03125))
    assert lyapunov_rate(0.2, 1.0, 0.0, -0.3, 0.5, 0.25) == pytest.approx(a * 0.2 + b)
    assert exigency(0.3, 1.6, 0.25) == pytest.approx(0.5)


def test_g_and_d_are_minus_the_r_derivatives_of_half_d2_and_g() -> None:
    piece = SMOOTH
    q = pose_at(piece.point(40.0), 0.02, -0.05, 0.1)

    def parts(r: float) -> tuple[float, float, float]:
        des = piece.point(r)
        e = path_errors(*q, des)
        half_d2 = 0.5 * distance(*e, K_PHI) ** 2
        return half_d2, projection_residual(e[0], e[2], des.nu, des.omega, K_PHI), \
            projection_slope(*e, des, K_PHI)

    h = 1e-5
    for r in (38.3, 40.0, 41.7):
        (v_up, g_up, _), (v_dn, g_dn, _), (_, g, d) = parts(r + h), parts(r - h), parts(r)
        assert_allclose(-(v_up - v_dn) / (2 * h), g, rtol=1e-6, atol=1e-12)
        assert_allclose(-(g_up - g_dn) / (2 * h), d, rtol=1e-5, atol=1e-12)


def test_r_rate_is_the_projections_speed() -> None:
    piece = SMOOTH
    q = pose_at(piece.point(60.0), 0.0, 0.04, -0.2)
    proj = initial_projection(piece, q, K_PHI, CFG, (50.0, 70.0))
    nu, omega, dt = 0.3, -0.8, 1e-6
    moved = (q[0] + dt * nu * math.cos(q[2]), q[1] + dt * nu * math.sin(q[2]), q[2] + dt * omega)
    after = project(piece, moved, proj.r, K_PHI, CFG)
    rate = r_rate(nu, omega, proj.e_phi, proj.des, proj.D, K_PHI)
    assert_allclose((after.r - proj.r) / dt, rate, rtol=1e-4)


def test_14a_tends_to_14b_as_the_errors_vanish_on_the_projection() -> None:
    nu, om, e_y = 0.05, 0.03, 0.08
    lim = np.array(limit_line(e_y, nu, om, K_PHI))
    for s, tol in ((1e-2, 2e-2), (1e-4, 2e-4), (1e-6, 2e-6)):
        e_phi = -s
        e_x = -K_PHI**2 * e_phi * om / nu  # the projection (7)
        a, b, _ = law_line(e_x, e_y, e_phi, K_PHI, 0.5, 0.5)
        line = np.array([a, b])
        cos = abs(line @ lim) / np.linalg.norm(line) / np.linalg.norm(lim)
        assert 1.0 - cos < tol


# -- the line ∩ circle choice ----------------------------------------------------------------------


def test_line_circle_by_hand() -> None:
    (x0, y0, t), norm = line_circle(1.0, 0.0, 0.3, 0.5)  # type: ignore[misc]
    assert_allclose((x0, y0, t, norm), (0.3, 0.0, 0.4, 1.0))
    assert line_circle(1.0, 0.0, -0.6, 0.5) is None
    assert line_circle(0.0, 0.0, 0.0, 0.5) is None


def test_pick_goes_the_commanded_way_or_descends() -> None:
    line = (1.0, 0.0, 0.3)
    assert_allclose(pick_on_circle(line, 0.5, (0.0, 1.0), (0.0, 0.0), 0.05), (0.3, 0.4, True))
    assert_allclose(pick_on_circle(line, 0.5, (0.0, -1.0), (0.0, 0.0), 0.05), (0.3, -0.4, True))
    # the line misses: steepest descent −K_mov N/|N| (V̇ = −0.5, the most negative possible)
    assert_allclose(pick_on_circle((2.0, 0.0, -1.2), 0.5, (0.0, 1.0), (0.0, 0.0), 0.05),
                    (-0.5, 0.0, False))
    # progress ⊥ the line: the previous command decides, for continuity
    assert_allclose(pick_on_circle(line, 0.5, (1.0, 0.0), (0.3, -0.39), 0.05),
                    (0.3, -0.4, True))
    assert_allclose(pick_on_circle(line, 0.5, (1.0, 0.0), (0.3, 0.39), 0.05), (0.3, 0.4, True))


errors = st.floats(-0.3, 0.3)


@settings(max_examples=200, deadline=None)
@given(errors, errors, st.floats(-1.5, 1.5), st.floats(0.05, 1.0), st.floats(0.1, 1.0))
def test_both_intersections_give_the_same_vdot_on_the_ellipse(
    e_x: float, e_y: float, e_phi: float, k_mov: float, b_phi: float
) -> None:
    a, b, c = law_line(e_x, e_y, e_phi, K_PHI, 0.5, 0.3)
    assume(a * a + b * b > 1e-12)
    cut = line_circle(a, b / b_phi, c, k_mov)
    assume(cut is not None)
    assert cut is not None
    (x0, y0, t), norm = cut
    tx, ty = -b / b_phi / norm, a / norm
    for sign in (1.0, -1.0):
        nu, omega = x0 + sign * t * tx, (y0 + sign * t * ty) / b_phi
        assert_allclose(lyapunov_rate(nu, omega, e_x, e_y, e_phi, K_PHI), c, atol=1e-12)
        assert_allclose(exigency(nu, omega, b_phi), k_mov, rtol=1e-9)
        assert c <= 0.0


# -- projection and step statuses ------------------------------------------------------------------


def test_newton_converges_fast_and_polishes_the_residual() -> None:
    piece = SMOOTH
    q = pose_at(piece.point(80.0), 0.0, 0.05, 0.15)
    best = initial_projection(piece, q, K_PHI, CFG, (70.0, 90.0))
    near = project(piece, q, best.r + 0.05, K_PHI, CFG)
    assert near.status is Status.OK and near.iterations <= 4
    assert_allclose(near.r, best.r, atol=1e-9)
    assert abs(near.g / near.D) < 1e-12


def test_uniqueness_lost_past_the_second_convergence_solution() -> None:
    # circle K = 2/m, e_φ = 0: D = ν²(1 − K e_y + K²K_φ²) vanishes at e_y = K_φ²K + 1/K
    piece = circle_piece(0.5, geo=FINE)
    des = piece.point(30.0)
    inside = pose_at(des, 0.0, 0.5, 0.0)  # the centre: projection fine (e_φ = 0)
    res = control_step(piece, inside, ControllerState(30.0), 0.0, PAPER, 1, 0.5)
    assert res.ok and abs(res.e_phi) < 1e-9
    e_lim = K_PHI**2 * 2.0 + 0.5
    beyond = pose_at(des, 0.0, e_lim + 0.02, 0.0)
    res = control_step(piece, beyond, ControllerState(30.0), 0.0, PAPER, 1, 0.5)
    assert res.status is Status.UNIQUENESS_LOST
    assert (res.nu, res.omega, res.law) == (0.0, 0.0, Law.HOLD)
    floor = CFG.d_min_rel * (des.nu**2 + K_PHI**2 * des.omega**2)
    assert floor >= res.D


def test_no_convergence_is_reported_not_guessed() -> None:
    piece = SMOOTH
    q = pose_at(piece.point(80.0), 0.0, 0.05, 0.15)
    tight = SolverSettings(max_iter=1)
    res = control_step(piece, q, ControllerState(78.0), 0.0, PAPER, 1, 0.5, tight)
    assert res.status is Status.NO_CONVERGENCE and (res.nu, res.omega) == (0.0, 0.0)


def test_fixed_point_and_zero_motion() -> None:
    still = PathPoint(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    proj = Projection(0.0, still, 0.0, 0.0, 0.0, 0.0, 1.0, Status.OK, 1)
    assert command(proj, PAPER, 1, 0.5, ControllerState(0.0), CFG) == (
        0.0, 0.0, Law.HOLD, Status.FIXED_POINT)
    piece = line_piece()
    res = control_step(piece, (1.0, 0.1, 0.2), ControllerState(20.0), 0.0, PAPER, 1, 0.0)
    assert res.ok and (res.nu, res.omega, res.law) == (0.0, 0.0, Law.HOLD)


@pytest.mark.parametrize("sigma", [1, -1])
def test_on_the_path_the_command_is_the_path_direction(sigma: int) -> None:
    line, circle, spin = line_piece(), circle_piece(0.5, geo=FINE), spin_piece()
    res = control_step(line, line.pose(30.0), ControllerState(30.0), 0.0, PAPER, sigma, 0.5)
    assert res.law is Law.LIMIT_14B
    assert_allclose((res.nu, res.omega), (sigma * 0.5, 0.0), atol=1e-12)
    assert np.sign(res.r_dot) == sigma
    res = control_step(circle, circle.pose(20.0), ControllerState(20.0), 0.0, PAPER, sigma, 0.5)
    assert_allclose(res.omega / res.nu, res.des.omega / res.des.nu, rtol=1e-9)
    assert_allclose(res.omega / res.nu, 2.0, rtol=1e-4)
    assert np.sign(res.r_dot) == sigma and np.sign(res.nu) == sigma
    res = control_step(spin, spin.pose(40.0), ControllerState(40.0), 0.0, PAPER, sigma, 0.5)
    assert_allclose((res.nu, res.omega), (0.0, sigma * 0.5 / 0.25), atol=1e-12)


@settings(max_examples=150, deadline=None)
@given(st.floats(5.0, 130.0), errors, errors, st.floats(-0.6, 0.6), st.sampled_from([1, -1]),
       st.floats(0.05, 0.8))
def test_commands_never_leave_the_ellipse(
    r: float, e_x: float, e_y: float, e_phi: float, sigma: int, k_mov: float
) -> None:
    piece = SMOOTH
    q = pose_at(piece.point(r), e_x, e_y, e_phi)
    res = control_step(piece, q, ControllerState(r), 0.0, PAPER, sigma, k_mov)
    if res.ok:
        assert_allclose(exigency(res.nu, res.omega, PAPER.b_phi), k_mov, rtol=1e-9)
        assert abs(projection_residual(res.e_x, res.e_phi, res.des.nu, res.des.omega,
                                       K_PHI)) < 1e-12
    else:
        assert (res.nu, res.omega) == (0.0, 0.0)


# -- acceptance: paper section 6 -------------------------------------------------------------------


def run_line(e_phi0: float, sigma: int = 1, paper_rk2: bool = True) -> SimResult:
    """The paper's Fig. 6 start: e_y(0) = −0.3 m, e_φ(0) = ``e_phi0`` on the X axis."""
    piece = line_piece()
    start = 60.0 if sigma < 0 else 0.0
    q0 = pose_at(piece.point(start), 0.0, -0.3, e_phi0)
    return simulate(PathFollower(PAPER), piece, q0, 0.01, 7.0, sigma=sigma, k_mov=0.5,
                    r0=start, closed_loop_rk2=paper_rk2)


@pytest.mark.parametrize("paper_rk2", [True, False])
def test_line_with_large_initial_errors(paper_rk2: bool) -> None:
    sim = run_line(0.5, paper_rk2=paper_rk2)
    assert sim.final is Status.OK
    assert np.max(np.abs(sim.e_x)) < 1e-9
    assert abs(sim.e_y[-1]) < 1e-3
    assert np.all(np.abs(sim.e_y[sim.t >= 5.0]) < 1e-3)
    rise = np.max(np.diff(sim.d_q))
    # V non-increasing: exactly with the paper's closed-loop RK2; within the zero-order
    # hold's O(dt²) (about 1e-8 m here) when each command is held for the step
    assert rise <= (1e-12 if paper_rk2 else 1e-7)
    assert_allclose(sim.nu**2 + (PAPER.b_phi * sim.omega) ** 2, 0.25, rtol=1e-9)
    assert np.max(np.abs(np.diff(sim.nu))) < 0.05  # continuous commands


def test_heading_away_the_follower_starts_in_reverse() -> None:
    # paper, Fig. 6: "the robot begins the following in reverse direction ... r decreases too"
    res = run_line(-0.5)
    assert res.nu[0] < 0 and res.r_dot[0] < 0
    assert res.r[-1] > res.r[0] and res.nu[-1] > 0.49
    assert abs(res.e_y[-1]) < 1e-3


def test_replay_direction_sigma_minus_one() -> None:
    res = run_line(0.5, sigma=-1)
    assert abs(res.e_y[-1]) < 1e-3 and res.nu[-1] < -0.49
    assert np.all(res.r_dot[100:] < 0)


def test_zero_radius_turn_converges_with_e_phi_zero() -> None:
    piece = spin_piece()
    phi0 = 1.0  # the robot's heading; the projection must pick φ_des = φ0
    e_x0, e_y0 = -0.03, -0.1
    q0 = (math.cos(phi0) * e_x0 - math.sin(phi0) * e_y0,
          math.sin(phi0) * e_x0 + math.cos(phi0) * e_y0, phi0)
    start = initial_projection(piece, q0, K_PHI, CFG)
    assert_allclose((start.e_x, start.e_y, start.e_phi), (e_x0, e_y0, 0.0), atol=1e-9)
    res = simulate(PathFollower(PAPER), piece, q0, 0.01, 7.0, k_mov=0.5, closed_loop_rk2=True)
    assert res.final is Status.OK
    assert np.max(np.abs(res.e_phi)) < 1e-9
    assert res.d_q[-1] < 1e-3 and np.max(np.diff(res.d_q)) <= 1e-12
    assert np.all(np.diff(res.r) > 0) and res.r[-1] > piece.r_max  # through both turns
    assert abs(res.nu[-1]) < 1e-3 and res.omega[-1] == pytest.approx(2.0, abs=1e-5)


# -- the property: random smooth paths within bound (13), starts with d_q(0) < 2K_φ ----------------


@pytest.mark.slow
@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.tuples(st.floats(0.2, 0.5), st.floats(0.0, 0.1), st.floats(0.1, 1.0)),
    st.tuples(st.floats(-1.0, 1.0), st.floats(0.0, 0.5), st.floats(0.1, 1.0),
              st.floats(0.0, 6.3)),
    st.floats(100.0, 200.0), st.floats(0.0, 0.8), st.floats(0.0, 2 * math.pi),
    st.sampled_from([1, -1]),
)
def test_random_paths_converge_with_v_non_increasing(
    v: tuple[float, float, float], k: tuple[float, float, float, float], r0: float,
    size: float, angle: float, sigma: int,
) -> None:
    piece = smooth_piece(v, k)
    assume(bound13_margin(piece) > 0.0)
    des = piece.point(r0)
    e_y, e_phi = size * 2 * K_PHI * math.cos(angle), size * 2 * math.sin(angle)
    e_x = -K_PHI**2 * e_phi * des.omega / des.nu  # on the projection (7) at r0
    scale = min(1.0, 0.8 * 2 * K_PHI / max(distance(e_x, e_y, e_phi, K_PHI), 1e-12))
    q0 = pose_at(des, e_x * scale, e_y * scale, e_phi * scale)
    res = simulate(PathFollower(PAPER), piece, q0, 0.01, 12.0, sigma=sigma, k_mov=0.5, r0=r0,
                   closed_loop_rk2=True)
    assert res.final is Status.OK
    assert res.d_q[0] < 2 * K_PHI
    # integration tolerance (observed ≤ 1e-8) on the smooth piece; where the run crosses into
    # the constant-curvature prolongation K' jumps, outside the premise of this property
    inside = (res.r[1:] > 0.0) & (res.r[1:] < piece.r_max) & (res.r[:-1] > 0.0)
    assert np.max(np.diff(res.d_q)[inside], initial=0.0) <= 1e-7
    assert res.d_q[-1] < 1e-3
    _, p = piece.dense(4)
    curvature = p.omega[p.omega != 0.0] / p.nu[p.omega != 0.0]  # K = 0: only e_y,lim = 0
    second = np.min(np.abs(K_PHI**2 * curvature + 1.0 / curvature), initial=np.inf)  # ≥ 2K_φ
    assert np.max(np.abs(res.e_y)) < second and abs(res.e_y[-1]) < 1e-3


def test_sampled_control_settles_at_its_hold_floor() -> None:
    piece = SMOOTH
    q0 = pose_at(piece.point(100.0), 0.0, 0.2, 0.3)
    sampled = simulate(PathFollower(PAPER), piece, q0, 0.01, 12.0, r0=100.0)
    paper = simulate(PathFollower(PAPER), piece, q0, 0.01, 12.0, r0=100.0,
                     closed_loop_rk2=True)
    assert sampled.final is Status.OK and paper.final is Status.OK
    assert sampled.d_q[-1] < 1e-3
    assert np.median(paper.d_q[-200:]) < 0.2 * np.median(sampled.d_q[-200:])


# -- one implementation: the same formulas over arrays (the batch engine) -------------------------


def test_a_step_over_arrays_equals_one_step_per_trial() -> None:
    """newton + step_values on arrays give control_step's result for every element: the
    batch engine (sirius_cli.fleet) and a replay share these functions."""
    rng = np.random.default_rng(3)
    n = 400
    r0 = rng.uniform(5.0, 140.0, n)
    errors = rng.normal(0.0, [0.05, 0.05, 0.3], (n, 3))
    errors[:20] = rng.normal(0.0, 1.5, (20, 3))  # far off: uniqueness lost, descent
    errors[20:40] *= 1e-9  # on the path: the limit law (14b)
    poses = np.array([pose_at(SMOOTH.point(float(r)), *e) for r, e in zip(r0, errors,
                                                                              strict=True)])
    prev = np.column_stack((r0 + rng.normal(0, 0.2, n), rng.normal(0, 1.0, n),
                            rng.normal(0, 0.3, n), rng.normal(0, 0.5, n)))
    k_mov = rng.uniform(0.0, 0.5, n)
    k_mov[40:50] = 0.0  # hold
    sigma = -1
    dt = 0.01
    path = PieceStack((SMOOTH,)).at(np.zeros(n, dtype=np.intp))
    q = (poses[:, 0], poses[:, 1], poses[:, 2])
    proj = newton(path, q, prev[:, 0] + prev[:, 1] * dt, K_PHI, CFG)
    got = step_values(proj, PAPER, sigma, k_mov, (prev[:, 2], prev[:, 3]), CFG)
    statuses, laws = set(), set()
    for i in range(n):
        state = ControllerState(*map(float, prev[i]))
        want = control_step(SMOOTH, tuple(poses[i]), state, dt, PAPER, sigma, float(k_mov[i]),
                            CFG)
        mine = [float(np.asarray(v)[i]) for k, v in enumerate(got) if k != 11]
        theirs = [float(v) for k, v in enumerate(want) if k != 11]
        assert_allclose(mine, theirs, rtol=0, atol=1e-12, err_msg=f"trial {i}")
        assert_allclose([float(c[i]) for c in got[11]], list(want.des), rtol=0, atol=1e-12)
        statuses.add(want.status)
        laws.add(want.law)
    assert Status.UNIQUENESS_LOST in statuses and Status.OK in statuses
    assert {Law.HOLD, Law.LINE_14A, Law.LIMIT_14B, Law.DESCENT} <= laws
