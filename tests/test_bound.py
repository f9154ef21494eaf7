"""Curvature bounds, the general uniqueness margin and singular points (issue 5)."""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from sirius_cli.batch import evaluate
from sirius_cli.bound import (
    BOUND_FIXED_POINT,
    BOUND_SIMPLIFIED,
    BOUND_UNIQUENESS,
    BOUND_WHEEL_SPEED,
    KIND_CURVATURE_JUMP,
    KIND_FIXED_POINT,
    KIND_NEAR_STOP,
    KIND_STANDSTILL,
    KIND_STOP,
    SIDE_END,
    SIDE_START,
    SIDE_TUBE,
    CheckReport,
    CheckSettings,
    _nanmin,
    ball_axes,
    bound13_margin,
    bound13_squared,
    check_path,
    curvature,
    curvature_slope,
    ellipse_axes,
    leaving_tube,
    min_denominator,
    simplified_bound,
    simplified_crossing,
    simplified_margin,
    slow_stretch,
    tan_profile,
    tan_profile_advance,
    tan_profile_asymptote,
    unique_radius,
    uniqueness_margin,
)
from sirius_cli.config import (
    ChairDynamics,
    Decimation,
    Gains,
    Limits,
    RecoveryTuning,
    RobotGeometry,
    SiriusConfig,
)
from sirius_cli.decimate import decimate
from sirius_cli.logs import read_recording
from sirius_cli.path import PathModel, build_path
from sirius_cli.planner import braking_creep, motion_coast
from sirius_cli.recorder import Recorder, record_sim
from sirius_cli.records import EncoderSample
from sirius_cli.recovery import ramp_down, ramp_up
from sirius_cli.scenarios import Scenario
from sirius_drivers import wrap_int32
from sirius_drivers.script import load_script

EPS, DELTA, KPHI = 0.1, 2.0, 0.25
SETTINGS = CheckSettings()
AXES = SETTINGS.axes
GEOMETRY = RobotGeometry()
FINE = RobotGeometry(counts_per_rev=2**22)  # isolates the model from count quantisation

finite = st.floats(-50.0, 50.0, allow_nan=False)


# -- formulas -------------------------------------------------------------------------------------


def test_curvature_and_slope_of_a_scaled_clothoid() -> None:
    """K = a s in a parameter r = s/v (ν = v): K' = a whatever v, and its sign."""
    a, v, s = 3.0, 0.02, np.linspace(0.1, 2.0, 7)
    nu, omega = np.full_like(s, v), a * s * v  # ω per unit r = K ds/dr
    assert_allclose(curvature(nu, omega), a * s)
    assert_allclose(curvature_slope(nu, omega, 0.0 * s, a * v * v + 0.0 * s), a)
    # Driving backwards (ν < 0) keeps |K'|.
    assert_allclose(np.abs(curvature_slope(-nu, -omega, 0.0 * s, -a * v * v + 0 * s)), a)


def test_curvature_of_pure_turn_is_infinite() -> None:
    assert np.isinf(curvature(0.0, 1.0))
    assert np.isnan(curvature(0.0, 0.0))


def test_bounds_at_zero_curvature() -> None:
    """Both bounds are δ/(εK_φ) = 80 m⁻² on a straight line."""
    assert_allclose(np.sqrt(bound13_squared(0.0, EPS, DELTA, KPHI)), 80.0)
    assert_allclose(simplified_bound(0.0, EPS, DELTA, KPHI), 80.0)
    assert_allclose(simplified_margin(0.0, 40.0, EPS, DELTA, KPHI), 0.5)
    assert_allclose(bound13_margin(0.0, -120.0, EPS, DELTA, KPHI), -0.5)


def test_simplified_bound_below_bound13_for_sirius() -> None:
    k = np.geomspace(1e-3, 1e4, 2000)
    simplified = simplified_bound(k, EPS, DELTA, KPHI)
    assert np.all(simplified**2 <= bound13_squared(k, EPS, DELTA, KPHI))


def test_simplified_bound_stricter_only_below_0_616_kphi() -> None:
    """(1+x)² − (1+0.81x)² ≥ (ε/K_φ)² x for all x ⇔ ε ≤ √0.38 K_φ (module docstring)."""
    k = np.geomspace(1e-3, 1e3, 4000)
    for ratio, stricter in ((0.6, True), (0.63, False)):
        eps = ratio * KPHI
        below = simplified_bound(k, eps, DELTA, KPHI) ** 2 <= bound13_squared(k, eps, DELTA, KPHI)
        assert bool(np.all(below)) is stricter


def test_bound13_margin_negative_when_ellipse_too_big() -> None:
    """ε > 2K_φ: a circle of K = 1/K_φ meets the ellipse even with K' = 0."""
    assert bound13_squared(4.0, 0.6, DELTA, KPHI) < 0
    assert bound13_margin(4.0, 0.0, 0.6, DELTA, KPHI) == -np.inf


def test_clothoid_200_crossing_figure() -> None:
    """200 = 80 (1 + 0.81 K_φ² K²) ⇒ K = sqrt(1.5/0.050625) = 5.443 m⁻¹ (issue: "about 5.4")."""
    k = simplified_crossing(200.0, EPS, DELTA, KPHI)
    assert_allclose(k, math.sqrt(1.5 / (0.81 * KPHI**2)))
    assert_allclose(k, 5.4433, atol=1e-4)
    assert_allclose(simplified_bound(k, EPS, DELTA, KPHI), 200.0)
    assert simplified_crossing(40.0, EPS, DELTA, KPHI) == 0.0  # K' = 40 never breaks it


def test_tan_profile_solves_the_bound_ode() -> None:
    """d/ds tan(0.9δs/ε)/(0.9K_φ) = δ/(εK_φ)(1 + 0.81K_φ²K²): the profile is on the bound."""
    s = np.linspace(0.0, 0.085, 200_001)
    k = tan_profile(s, EPS, DELTA, KPHI)
    slope = np.gradient(k, s)
    inner = slice(1, -1)
    assert_allclose(slope[inner], simplified_bound(k, EPS, DELTA, KPHI)[inner], rtol=1e-5)
    assert_allclose(simplified_margin(k, slope, EPS, DELTA, KPHI)[inner], 0.0, atol=1e-5)


def test_tan_profile_figures_for_sirius() -> None:
    """1 cm radius after 8.48 cm, K → ∞ at 8.73 cm; the paper's "less than 6 cm" is wrong."""
    s_100 = float(tan_profile_advance(100.0, EPS, DELTA, KPHI))
    assert_allclose(s_100, 0.1 / 1.8 * math.atan(22.5))
    assert_allclose(s_100, 0.0848, atol=5e-5)
    assert_allclose(tan_profile_asymptote(EPS, DELTA), 0.08727, atol=5e-6)
    assert_allclose(tan_profile(s_100, EPS, DELTA, KPHI), 100.0)
    assert s_100 > 0.06
    assert_allclose(tan_profile(0.06, EPS, DELTA, KPHI), 8.3165, atol=1e-4)


def test_default_limits_are_the_ellipse_of_eq12() -> None:
    """e_y,max = ε and e_φ,max = ε/(δK_φ): (12)'s ellipse e_y² + (δK_φe_φ)² = ε²."""
    limits, gains = Limits(), Gains()
    a_y, a_phi = ellipse_axes(limits.epsilon, limits.delta, gains.k_phi)
    assert_allclose((a_y, a_phi), (limits.e_y_max, limits.e_phi_max))
    angle = np.linspace(0.0, 2 * np.pi, 13)
    e_y, e_phi = a_y * np.cos(angle), a_phi * np.sin(angle)
    assert_allclose(e_y**2 + (limits.delta * gains.k_phi * e_phi) ** 2, limits.epsilon**2)
    assert SETTINGS.axes == (limits.e_x_max, a_y, a_phi)


def brute_min_denominator(
    nu: float, omega: float, dnu: float, domega: float, axes: tuple[float, float, float]
) -> float:
    """min D on the rim of the ellipse ∩ plane, by sampling it (independent of the closed form)."""
    a = np.array(axes)
    m = a * np.array([nu, 0.0, KPHI**2 * omega])
    basis = np.linalg.svd(m[None, :])[2][1:]  # orthonormal basis of m⊥ (z-space)
    angle = np.linspace(0.0, 2 * np.pi, 20_001)
    z = np.cos(angle)[:, None] * basis[0] + np.sin(angle)[:, None] * basis[1]
    e = z * a
    d = (
        nu**2 - omega * nu * e[:, 1] + KPHI**2 * omega**2
        - KPHI**2 * e[:, 2] * domega - e[:, 0] * dnu
    )
    return float(d.min())


@settings(max_examples=60, deadline=None)
@given(nu=finite, omega=finite, dnu=finite, domega=finite)
def test_closed_form_matches_brute_force(
    nu: float, omega: float, dnu: float, domega: float
) -> None:
    if math.hypot(nu, omega) < 1e-3:
        return
    exact = float(min_denominator(nu, omega, dnu, domega, KPHI, AXES))
    brute = brute_min_denominator(nu, omega, dnu, domega, AXES)
    scale = 1.0 + abs(nu) ** 2 + abs(omega) ** 2 + abs(dnu) + abs(domega)
    assert brute >= exact - 1e-9 * scale
    assert brute - exact <= 1e-6 * scale


@settings(max_examples=100, deadline=None)
@given(
    nu=finite, omega=finite, dnu=finite, domega=finite,
    rate=st.floats(0.05, 20.0), accel=st.floats(-20.0, 20.0),
)
def test_margin_independent_of_parametrisation(
    nu: float, omega: float, dnu: float, domega: float, rate: float, accel: float
) -> None:
    """r = r(ρ): ũ = r'u, ũ' = r'²u' + r''u leaves min D / D₀ unchanged."""
    if math.hypot(nu, omega) < 1e-3:
        return
    before = uniqueness_margin(nu, omega, dnu, domega, KPHI, AXES)
    after = uniqueness_margin(
        rate * nu, rate * omega, rate**2 * dnu + accel * nu, rate**2 * domega + accel * omega,
        KPHI, AXES,
    )
    assert_allclose(after, before, rtol=1e-7, atol=1e-7)


@settings(max_examples=100, deadline=None)
@given(omega=st.floats(-50, 50).filter(lambda w: abs(w) > 1e-6), domega=finite)
def test_pure_turn_never_flagged(omega: float, domega: float) -> None:
    assert_allclose(uniqueness_margin(0.0, omega, 0.0, domega, KPHI, AXES), 1.0)


@settings(max_examples=50, deadline=None)
@given(nu=st.floats(-5, 5).filter(lambda v: abs(v) > 1e-6), dnu=finite)
def test_line_never_flagged(nu: float, dnu: float) -> None:
    assert_allclose(uniqueness_margin(nu, 0.0, dnu, 0.0, KPHI, AXES), 1.0)


def test_circle_margin_closed_form() -> None:
    """Arc length, constant K: margin = 1 − a_y|K|/(1 + K_φ²K²), smallest 0.8 at K = 1/K_φ."""
    k = np.geomspace(0.01, 1000.0, 500)
    margin = uniqueness_margin(1.0, k, 0.0, 0.0, KPHI, AXES)
    assert_allclose(margin, 1.0 - EPS * k / (1.0 + KPHI**2 * k**2))
    assert_allclose(margin.min(), 0.8, atol=1e-4)


def test_fixed_point_margin_undefined() -> None:
    assert np.isnan(uniqueness_margin(0.0, 0.0, 0.1, 0.2, KPHI, AXES))
    a_x, _, a_phi = AXES
    expected = -math.hypot(a_x * 0.1, a_phi * KPHI**2 * 0.2)  # −|A f|: no plane constraint
    assert_allclose(min_denominator(0.0, 0.0, 0.1, 0.2, KPHI, AXES), expected)


@settings(max_examples=200, deadline=None)
@given(k=st.floats(-200, 200), dk=st.floats(-5000, 5000))
def test_general_margin_tends_to_bound13(k: float, dk: float) -> None:
    """Arc length: as e_x,max → ∞, min D → D₀ − sqrt(ε²K² + ε²K_φ²K'²/δ²), sign = (13)'s."""
    axes = (1e9, *ellipse_axes(EPS, DELTA, KPHI))
    d0 = 1.0 + KPHI**2 * k**2
    limit = d0 - math.sqrt(EPS**2 * k**2 + (EPS * KPHI * dk / DELTA) ** 2)
    assert_allclose(min_denominator(1.0, k, 0.0, dk, KPHI, axes), limit, rtol=1e-6, atol=1e-6)
    f2 = float(bound13_squared(k, EPS, DELTA, KPHI))
    # min D > 0 ⇔ K'² < f² (same inequality multiplied by the positive δ²/(ε²K_φ²))
    if abs(limit) > 1e-6 * d0:
        assert (limit > 0) == (dk**2 < f2)
    # For finite e_x,max the ellipsoid is smaller, so the margin is at least (13)'s limit.
    smaller = [float(min_denominator(1.0, k, 0.0, dk, KPHI, (a, *axes[1:]))) for a in (0.1, 1, 10)]
    assert smaller[0] >= smaller[1] - 1e-9 >= smaller[2] - 2e-9 >= limit - 3e-9


# -- paths from exact wheel-angle histories, decimated as `record` would ---------------------------

Shape = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]  # u ∈ (0, 1] → (Δs, Δφ)


def line(length: float) -> Shape:
    return lambda u: (length * u, 0.0 * u)


def arc(radius: float, angle: float) -> Shape:
    return lambda u: (radius * abs(angle) * u, angle * u)


def spin(angle: float) -> Shape:
    return lambda u: (0.0 * u, angle * u)


def pause() -> Shape:
    return lambda u: (0.0 * u, 0.0 * u)


def clothoid(slope: float, k_end: float) -> Shape:
    """K = slope · s from 0 to k_end: φ = slope s²/2."""
    length = k_end / slope
    return lambda u: (length * u, 0.5 * slope * (length * u) ** 2)


def tan_shape(s_end: float) -> Shape:
    """The paper's tan profile: φ(s) = ∫K ds = −ln cos(0.9δs/ε) / (0.81 δ K_φ/ε)."""
    a, b = 0.9 * DELTA / EPS, 0.9 * KPHI
    return lambda u: (s_end * u, -np.log(np.cos(a * s_end * u)) / (a * b))


def drive(
    segments: list[tuple[float, Shape]],
    config: Decimation | None = None,
    rate: float = 500.0,
    offset: int = 2**31 - 40_000,
    geometry: RobotGeometry = GEOMETRY,
) -> list[EncoderSample]:
    """Exact wheel angles θ = (s ± dφ)/R of (duration, shape) segments, read as int32 counts
    at ``rate`` frames/s starting near the int32 wrap, through the recorder's decimator."""
    t, s, phi = [np.zeros(1)], [np.zeros(1)], [np.zeros(1)]
    for duration, shape in segments:
        u = np.arange(1, max(2, round(duration * rate)) + 1) / max(2, round(duration * rate))
        ds, dphi = shape(u)
        t.append(t[-1][-1] + duration * u)
        s.append(s[-1][-1] + ds)
        phi.append(phi[-1][-1] + dphi)
    tt, ss, pp = (np.concatenate(x) for x in (t, s, phi))
    c, wheel, half = geometry.counts_per_rad, geometry.wheel_radius, geometry.half_track
    right = np.round(c * (ss + half * pp) / wheel).astype(np.int64) + offset
    left = np.round(c * (ss - half * pp) / wheel).astype(np.int64) + offset
    raw_r = [wrap_int32(n) for n in right.tolist()]
    raw_l = [wrap_int32(n) for n in left.tolist()]
    return decimate(tt.tolist(), raw_r, raw_l, config or Decimation())


def check(
    segments: list[tuple[float, Shape]],
    config: Decimation | None = None,
    rate: float = 500.0,
    geometry: RobotGeometry = GEOMETRY,
) -> tuple[PathModel, CheckReport]:
    model = build_path(drive(segments, config, rate, geometry=geometry), geometry)
    return model, check_path(model, SETTINGS)


def check_with(segments: list[tuple[float, Shape]], **changes: float,
               ) -> tuple[PathModel, CheckReport]:
    model = build_path(drive(segments), GEOMETRY)
    return model, check_path(model, dataclasses.replace(SETTINGS, **changes))


def kinds(report: CheckReport) -> list[str]:
    return [p.kind for p in report.singular_points]


def test_straight_line_passes() -> None:
    _, report = check([(10.0, line(3.0))])
    assert report.ok, report.violations
    (piece,) = report.pieces
    assert_allclose(piece.length, 3.0, atol=1e-3)
    assert piece.max_abs_k == 0.0
    assert piece.margin_simplified == 1.0


def test_circle_passes() -> None:
    _, report = check([(10.0, arc(0.5, 2 * math.pi))])
    assert report.ok, report.violations


def test_circle_curvature_and_margins() -> None:
    _, report = check([(10.0, arc(0.5, 2 * math.pi))])
    (piece,) = report.pieces
    assert piece.max_abs_k is not None
    assert_allclose(piece.max_abs_k, 2.0, rtol=0.1)
    assert piece.max_abs_dk is not None
    assert not report.violations


def test_pure_turn_passes() -> None:
    _, report = check([(5.0, spin(2 * math.pi))])
    assert report.ok, report.violations
    (piece,) = report.pieces
    assert piece.max_abs_k == math.inf
    assert piece.margin_simplified is None
    assert piece.margin_uniqueness is not None and piece.margin_uniqueness > 0.99
    assert_allclose(piece.max_abs_omega, 2 * math.pi / 5.0, rtol=0.1)


def test_line_stop_turn_stop_line_passes() -> None:
    segments = [(5.0, line(2.0)), (1.0, pause()), (3.0, spin(math.pi / 2)), (1.0, pause()),
                (5.0, line(2.0))]
    _, report = check(segments)
    assert report.ok, report.violations


def test_line_stop_turn_stop_line_structure() -> None:
    segments = [(5.0, line(2.0)), (1.0, pause()), (3.0, spin(math.pi / 2)), (1.0, pause()),
                (5.0, line(2.0))]
    model, report = check(segments)
    assert len(report.pieces) == 3
    stops = [p for p in report.singular_points if p.kind == KIND_STOP]
    assert len(stops) == 2
    assert all(p.labelled for p in stops)
    assert_allclose(stops[0].pose, (2.0, 0.0, 0.0), atol=2e-3)
    assert_allclose(stops[1].pose, (2.0, 0.0, math.pi / 2), atol=2e-3)
    assert [bool(model.samples.stop[p.index]) for p in stops] == [True, True]
    turn = report.pieces[1]
    assert turn.max_abs_k == math.inf
    assert turn.margin_uniqueness is not None and turn.margin_uniqueness > 0.5
    assert not report.violations


def test_clothoid_40_passes_simplified_bound() -> None:
    _, report = check([(10.0, clothoid(40.0, 100.0))])
    assert not [v for v in report.violations if v.bound == BOUND_SIMPLIFIED]
    (piece,) = report.pieces
    assert piece.margin_simplified is not None
    assert_allclose(piece.margin_simplified, 0.5, atol=0.1)  # 1 − 40/80 at K = 0


def test_clothoid_200_fails_simplified_bound_below_5_4() -> None:
    model, report = check([(10.0, clothoid(200.0, 100.0))])
    (piece,) = model.pieces
    runs = [v for v in report.violations if v.bound == BOUND_SIMPLIFIED]
    first = runs[0]
    assert first.r_start == 0.0
    k_end = abs(curvature(piece.point(first.r_end).nu, piece.point(first.r_end).omega))
    assert_allclose(k_end, simplified_crossing(200.0, EPS, DELTA, KPHI), rtol=0.08)
    # Past the crossing, up to the K-form limit, the bound holds (piece-end intervals aside).
    assert all(v.r_start > piece.r_max - 2 for v in runs[1:])


def test_line_into_turn_without_stop_fails() -> None:
    _, report = check([(5.0, line(2.0)), (3.0, spin(math.pi / 2))])
    assert not report.ok
    jumps = [p for p in report.singular_points if p.kind == KIND_CURVATURE_JUMP]
    assert jumps
    assert_allclose(jumps[0].pose[:2], (2.0, 0.0), atol=0.03)
    assert any(v.bound == BOUND_UNIQUENESS and v.r_end < 195 for v in report.violations)


def test_reversal_without_stop_is_a_near_stop() -> None:
    """Forward, a pause shorter than the stop time, back: not labelled, but the slow interval
    of the reversal is a near stop; the path splits there and may be recovered."""
    model, report = check([(5.0, line(2.0)), (0.3, pause()), (5.0, line(-1.0))])
    assert report.ok, report.violations
    assert len(report.pieces) == 2
    (point,) = [p for p in report.singular_points if p.kind == KIND_NEAR_STOP]
    assert not point.labelled
    assert point.index == model.pieces[1].first_sample == model.pieces[0].last_sample
    assert_allclose(point.pose, (2.0, 0.0, 0.0), atol=0.011)  # within one sample (1 cm)
    assert_allclose(point.t, 5.0, atol=0.1)


def test_reversal_without_near_stops_is_a_fixed_point() -> None:
    """The same drive with near stops off: u_des = 0 inside one piece, refused."""
    model = build_path(drive([(5.0, line(2.0)), (0.3, pause()), (5.0, line(-1.0))]), GEOMETRY,
                       near_stop_speed=0.0)
    report = check_path(model, SETTINGS)
    assert len(report.pieces) == 1
    cusps = [p for p in report.singular_points if p.kind == KIND_FIXED_POINT]
    assert len(cusps) == 1
    assert not cusps[0].labelled
    assert_allclose(cusps[0].pose, (2.0, 0.0, 0.0), atol=0.011)  # within one sample (1 cm)
    assert_allclose(cusps[0].t, 5.0, atol=0.1)
    assert any(v.bound == BOUND_FIXED_POINT for v in report.violations)


def test_unlabelled_standstill_is_a_singular_point() -> None:
    """A zero-length interval without a stop label (another recorder's file): reported."""
    samples = drive([(5.0, line(2.0))])
    k = len(samples) // 2
    still = EncoderSample(samples[k].t + 0.01, samples[k].n_right, samples[k].n_left, False)
    shifted = [EncoderSample(s.t + 0.02, s.n_right, s.n_left, s.stop) for s in samples[k + 1 :]]
    model = build_path([*samples[: k + 1], still, *shifted], GEOMETRY)
    report = check_path(model, SETTINGS)
    (point,) = [p for p in report.singular_points if p.kind == KIND_STANDSTILL]
    assert point.index == k + 1
    assert not point.labelled
    assert_allclose(point.pose[0], model.pieces[0].end_pose[0])


def test_tan_profile_sits_on_simplified_bound() -> None:
    """Decimated finely enough to resolve 8 cm, the tan profile's margin is ≈ 0 throughout."""
    s_end = float(tan_profile_advance(1.0 / (0.25 * KPHI), EPS, DELTA, KPHI))  # K_φK = 4
    # A 2²²-count encoder and Δ_max for ≈ 1 mm steps: about 80 samples over the 8 cm.
    model, _ = check([(4.0, tan_shape(s_end))], Decimation(delta_max=30_000_000), 20_000, FINE)
    (piece,) = model.pieces
    r, u = piece.dense()
    inner = (r > 3) & (r < piece.r_max - 3)
    k = curvature(u.nu, u.omega)[inner]
    margin = simplified_margin(k, curvature_slope(u.nu, u.omega, u.dnu, u.domega)[inner],
                               EPS, DELTA, KPHI)
    assert k.max() > 10.0
    assert abs(float(np.median(margin))) < 0.02
    assert np.percentile(np.abs(margin), 90) < 0.1


def test_report_to_dict_is_json() -> None:
    _, report = check([(5.0, line(2.0)), (1.0, pause()), (3.0, spin(math.pi / 2))])
    data = report.to_dict()
    text = json.dumps(data, allow_nan=False)
    back = json.loads(text)
    assert back["ok"] == report.ok
    assert len(back["pieces"]) == len(report.pieces)
    assert back["pieces"][1]["max_abs_k"] is None  # inf → null
    assert KIND_STOP in [p["kind"] for p in back["singular_points"]]
    assert back["settings"]["epsilon"] == EPS


def test_settings_from_config() -> None:
    config = SiriusConfig().with_overrides({"gains.k_mov": 0.5, "limits.epsilon": 0.05})
    s = CheckSettings.from_config(config)
    assert (s.epsilon, s.delta, s.k_phi) == (0.05, 2.0, 0.25)
    assert_allclose(s.omega_limit, 2.0)


def test_an_impossible_wheel_speed_is_a_violation() -> None:
    """A 10⁹-count jump in 10 ms is no wheelchair drive: a corrupt or foreign recording."""
    samples = [EncoderSample(0.01 * k, 150 * k, 150 * k) for k in range(40)]
    samples.append(EncoderSample(0.40, 150 * 39 + 10**9, 150 * 39 + 10**9))
    samples += [EncoderSample(0.40 + 0.01 * k, 150 * (39 + k) + 10**9, 150 * (39 + k) + 10**9)
                for k in range(1, 20)]
    model = build_path(samples, RobotGeometry())
    report = check_path(model, SETTINGS)
    speeding = [v for v in report.violations if v.bound == BOUND_WHEEL_SPEED]
    assert len(speeding) == 1 and speeding[0].index_start == 39
    assert not report.ok
    fine = check_path(build_path(samples[:40], RobotGeometry()), SETTINGS)
    assert not [v for v in fine.violations if v.bound == BOUND_WHEEL_SPEED]


def test_frames_that_came_in_a_burst_are_no_speeding() -> None:
    """A stalled adapter delivers the frames it held at once: two samples at one instant,
    150 counts apart, are an ordinary 1.5 rad/s drive measured over the window — and a
    corrupt jump in the same burst is still one."""
    times = [0.01 * k for k in range(40)]
    times[20] = times[21]  # frame 20 came late, together with frame 21
    samples = [EncoderSample(t, 150 * k, 150 * k) for k, t in enumerate(times)]
    report = check_path(build_path(samples, RobotGeometry()), SETTINGS)
    assert not [v for v in report.violations if v.bound == BOUND_WHEEL_SPEED]
    jump = [EncoderSample(s.t, s.n_right + (10**9 if k > 20 else 0), s.n_left)
            for k, s in enumerate(samples)]
    report = check_path(build_path(jump, RobotGeometry()), SETTINGS)
    speeding = [v for v in report.violations if v.bound == BOUND_WHEEL_SPEED]
    assert [v.index_start for v in speeding] == [20]


# -- the neighbourhood of a fixed point (docs/fixed_points.md) ------------------------------------

CURL = math.radians(1.0)  # the faster motor stops first: the chair pivots on that wheel


def curl(angle: float) -> Shape:
    """A pivot about one wheel: P_o on a circle of radius d (K = ±1/d), as an uneven chair
    brakes or pulls away."""
    return arc(GEOMETRY.half_track, angle)


def braking_curl(angle: float) -> list[tuple[float, Shape]]:
    """A line that curls by ``angle`` as it stops, then a stop and a line on."""
    return [(5.0, line(2.0)), (0.2, curl(angle)), (1.0, pause()), (5.0, line(2.0))]


def waived_settings(**changes: float) -> CheckSettings:
    return dataclasses.replace(SETTINGS, **changes)


def spin_into_stop(degrees: float) -> list[tuple[float, Shape]]:
    """A line that runs into an in-place turn of ``degrees`` without a stop, then stops."""
    return [(5.0, line(2.0)), (0.1 * degrees, spin(math.radians(degrees))), (1.0, pause()),
            (5.0, line(2.0))]


def pivot_angle(motion: float) -> float:
    """The pivot about one wheel (rad) whose motion distance √(ν² + b_φ²ω²) is ``motion``, m."""
    return motion / math.hypot(GEOMETRY.half_track, SETTINGS.b_phi)


def test_slow_stretch_is_where_the_ramps_are_below_jump_speed() -> None:
    tuning, k_nom = RecoveryTuning(), Gains().k_mov
    arriving, leaving = slow_stretch(k_nom, tuning)
    assert_allclose(float(ramp_down(arriving, k_nom, tuning)), tuning.jump_speed)
    t = np.linspace(0.0, tuning.ramp_up_time, 200_001)
    k = np.asarray(ramp_up(t, k_nom, tuning))
    slow = k <= tuning.jump_speed
    covered = float(np.sum(0.5 * (k[1:] + k[:-1]) * np.diff(t) * slow[1:]))
    assert_allclose(leaving, covered, rtol=1e-3)
    assert_allclose((arriving, leaving), (0.0143, 0.0107), atol=1e-4)  # the ramps alone
    assert SETTINGS.neighbourhood_start == arriving


def test_leaving_neighbourhood_is_the_braking_creep_the_plan_holds() -> None:
    """Leaving, the K_mov plan holds the motion below jump_speed over the chair's braking
    creep: 24.8 mm with the defaults (v_j (τ_m + d) = 23 mm straight, more on a pivot, where
    the wheel's limit binds), longer than the ramp-up's 10.7 mm, so that is the
    neighbourhood; it follows the [chair] table."""
    config = SiriusConfig()
    assert_allclose(braking_creep(config), 0.0248, atol=1e-4)
    assert braking_creep(config) > 0.1 * (0.2 + 0.03)
    assert_allclose(SETTINGS.neighbourhood_end, braking_creep(config))
    assert CheckSettings.from_config(config) == SETTINGS
    slow = SiriusConfig().with_overrides({"chair.motor_lag": 0.35, "chair.delay": 0.045})
    assert_allclose(CheckSettings.from_config(slow).neighbourhood_end, 0.1 * 0.395, rtol=1e-4)
    weak = SiriusConfig().with_overrides({"chair.motor_lag": 0.1, "chair.max_wheel_accel": 1.5})
    assert CheckSettings.from_config(weak).neighbourhood_end > 1.8 * 0.1 * (0.1 + 0.03)
    assert slow_stretch(0.4, RecoveryTuning(), 0.005)[1] == slow_stretch(0.4, RecoveryTuning())[1]


def test_slow_stretch_is_at_least_jump_distance() -> None:
    tuning = RecoveryTuning(jump_distance=0.05)
    assert slow_stretch(0.4, tuning) == (0.05, 0.05)
    assert slow_stretch(0.05, RecoveryTuning(k_mov_min=0.05)) == (0.01, 0.01)


def test_leaving_tube_is_twice_jump_distance() -> None:
    assert leaving_tube(RecoveryTuning()) == 0.02
    assert SETTINGS.leaving_error == 0.02
    assert SETTINGS.near_point == RecoveryTuning().jump_distance
    wide = SiriusConfig().with_overrides({"recovery.jump_distance": 0.02})
    settings = CheckSettings.from_config(wide)
    assert (settings.leaving_error, settings.near_point) == (0.04, 0.02)


@settings(max_examples=200, deadline=None)
@given(finite, finite, finite, finite, st.floats(1e-3, 0.5))
def test_unique_radius_is_where_the_ball_margin_vanishes(
    nu: float, omega: float, dnu: float, domega: float, scale: float
) -> None:
    """Inside the radius the margin over the ball d_q ≤ ρ is positive, outside negative."""
    radius = float(unique_radius(nu, omega, dnu, domega, KPHI))
    if not radius < 1e3 or nu**2 + omega**2 < 1e-6:  # no error within reach breaks it
        return
    inside = uniqueness_margin(nu, omega, dnu, domega, KPHI, ball_axes(radius * 0.99, KPHI))
    outside = uniqueness_margin(nu, omega, dnu, domega, KPHI, ball_axes(radius * 1.01, KPHI))
    assert float(inside) > 0.0 > float(outside)
    # the ball's a_φ = ρ/K_φ: its errors are exactly those with d_q ≤ ρ (eq. 6)
    a_x, a_y, a_phi = ball_axes(scale, KPHI)
    assert_allclose((a_x, a_y, KPHI * a_phi), (scale, scale, scale))


def test_braking_curl_is_waived_and_reported() -> None:
    """The issue's chair: about 1° of curl over the last 5 mm before a stop."""
    model, report = check(braking_curl(-CURL))
    assert report.ok, report.violations
    assert report.waivers
    stop = model.pieces[0].last_sample
    for waiver in report.waivers:
        assert waiver.side == SIDE_END
        assert waiver.fixed_point == stop
        assert waiver.reach <= waiver.neighbourhood == SETTINGS.neighbourhood_end
        assert waiver.violation.piece == 0
        assert f"sample {stop}" in waiver.reason
        assert waiver.leaving_error == SETTINGS.leaving_error
        assert waiver.unique_within is None or waiver.unique_within > waiver.leaving_error
        assert "unique" in waiver.reason
    assert {w.violation.bound for w in report.waivers} >= {BOUND_UNIQUENESS}
    assert not [p for p in report.singular_points if p.kind == KIND_CURVATURE_JUMP]
    assert report.pieces[0].margin_uniqueness is not None
    assert report.pieces[0].margin_uniqueness > 0.0  # the waived stretch is left out


def test_braking_curl_is_refused_without_a_neighbourhood() -> None:
    """The guard: the same path with no neighbourhood fails (the curl is a real violation of
    the ellipsoid-wide requirement)."""
    model = build_path(drive(braking_curl(-CURL)), GEOMETRY)
    report = check_path(model, waived_settings(neighbourhood_start=0.0, neighbourhood_end=0.0))
    assert not report.ok
    assert not report.waivers
    assert any(v.bound == BOUND_UNIQUENESS for v in report.violations)


def test_starting_pull_is_waived_on_the_start_side() -> None:
    segments = [(5.0, line(2.0)), (1.0, pause()), (0.2, curl(CURL)), (5.0, line(2.0))]
    model, report = check(segments)
    assert report.ok, report.violations
    assert report.waivers
    assert {w.side for w in report.waivers} == {SIDE_START}
    assert {w.fixed_point for w in report.waivers} == {model.pieces[1].first_sample}
    assert all(w.unique_within is None and w.leaving_error is None for w in report.waivers)


def test_curl_longer_than_the_neighbourhood_is_refused() -> None:
    """A pivot of 1.5 L (35 mm) into a stop: longer than the creep the recovery crosses
    slowly. Refused by its length, whatever the tube says."""
    segments = braking_curl(-pivot_angle(1.5 * SETTINGS.neighbourhood_end))
    _, report = check(segments)
    assert not report.ok
    assert any(v.bound == BOUND_UNIQUENESS and v.piece == 0 for v in report.violations)
    assert [p for p in report.singular_points if p.kind == KIND_CURVATURE_JUMP]
    _, untubed = check_with(segments, leaving_error=0.0)
    assert not untubed.ok  # the length alone refuses it


def test_gentle_curl_longer_than_the_neighbourhood_is_refused_by_its_length() -> None:
    """A 4 cm clothoid into a pivot (K from 0 to 1/d) just before a stop: the projection
    there is unique for d_q up to 39 mm, well above the tube, but the violation reaches
    38 mm from the stop, past L. The guard: a naively widened neighbourhood passes it."""
    segments = [(5.0, line(2.0)), (0.3, clothoid(1.0 / (GEOMETRY.half_track * 0.04),
                                                  1.0 / GEOMETRY.half_track)),
                (1.0, pause()), (5.0, line(2.0))]
    _, report = check(segments)
    assert not report.ok
    assert any(v.bound == BOUND_UNIQUENESS and v.piece == 0 for v in report.violations)
    _, wider = check_with(segments, neighbourhood_end=3.0 * SETTINGS.neighbourhood_end)
    assert wider.ok, wider.violations
    assert all(w.reach > SETTINGS.neighbourhood_end for w in wider.waivers)
    assert all(w.unique_within is None or w.unique_within > SETTINGS.leaving_error
               for w in wider.waivers)


def test_abrupt_curl_inside_the_neighbourhood_is_refused_by_the_tube() -> None:
    """A line into a 2° in-place turn without a stop, 10 mm before the stop: within L, but
    the projection there stays unique only for d_q up to 7 mm, less than the 20 mm the
    recovery may leave a fixed point with. Waiving by length alone would let it pass."""
    segments = spin_into_stop(2.0)
    model, report = check(segments)
    assert not report.ok
    kept = [v for v in report.violations if v.bound == BOUND_UNIQUENESS and v.piece == 0]
    assert kept
    piece = model.pieces[0]
    assert all(piece.knots[-1] - v.r_end < 1.0 for v in kept)  # at the stop, not mid-piece
    _, untubed = check_with(segments, leaving_error=0.0)
    assert untubed.ok, untubed.violations  # within L: the tube is what refuses it
    _, near = check_with(segments, near_point=SETTINGS.neighbourhood_end)
    assert near.ok  # and so is judging it beyond jump_distance from the fixed point


def test_short_turn_into_a_stop_is_refused() -> None:
    """A line running into an in-place turn without a stop, 6° (26 mm) before a stop."""
    _, report = check(spin_into_stop(6.0))
    assert not report.ok
    assert any(v.bound == BOUND_UNIQUENESS and v.piece == 0 for v in report.violations)


def test_line_into_turn_mid_piece_is_not_waived() -> None:
    _, report = check([(5.0, line(2.0)), (3.0, spin(math.pi / 2)), (1.0, pause()),
                       (5.0, line(1.0))])
    assert not report.ok
    mid = [v for v in report.violations if v.bound == BOUND_UNIQUENESS and v.piece == 0]
    assert mid
    assert all(w.violation not in mid for w in report.waivers)


def test_sharp_clothoid_mid_piece_is_refused() -> None:
    """K' = 400 m⁻² (five times the simplified bound at K = 0) in the middle of a piece,
    driven on at the speed of the line (1 cm in 30 ms: no near stop)."""
    segments = [(3.0, line(1.0)), (0.03, clothoid(400.0, 4.0)), (3.0, arc(0.25, 1.0)),
                (1.0, pause()), (3.0, line(1.0))]
    _, report = check(segments)
    assert not report.ok
    assert any(v.bound == BOUND_SIMPLIFIED and v.piece == 0 for v in report.violations)
    assert not [w for w in report.waivers if w.violation.bound == BOUND_SIMPLIFIED
                and w.violation.r_end < 150]


def ramp(k_start: float, slope: float, k_end: float) -> Shape:
    """Curvature from ``k_start`` to ``k_end`` at K' = ``slope`` m⁻²."""
    length = (k_end - k_start) / slope
    return lambda u: (length * u, k_start * length * u + 0.5 * slope * (length * u) ** 2)


def tightening_turn() -> list[tuple[float, Shape]]:
    """A tight turn (K = 8 m⁻¹) that tightens to K = 12 at K' = 1000 m⁻² in the middle of a
    piece: a chair whose motors differ does this when its user steers on in a turn."""
    return [(3.0, line(1.0)), (2.0, ramp(0.0, 20.0, 8.0)), (1.0, arc(1.0 / 8.0, 0.5)),
            (0.5, ramp(8.0, 1000.0, 12.0)), (1.0, arc(1.0 / 12.0, 0.5)), (1.0, pause()),
            (3.0, line(1.0))]


def test_a_mild_violation_inside_a_piece_is_held_to_a_tube() -> None:
    """The tightening turn breaks uniqueness for some errors of the ellipse, but not for
    d_q up to more than ε/2 (59 mm): check passes it and certifies that tube for the
    supervisor (docs/fixed_points.md, "Inside a piece")."""
    segments = tightening_turn()
    _, report = check(segments)
    assert report.ok, report.violations
    tubes = [w for w in report.waivers if w.side == SIDE_TUBE]
    assert tubes and all(w.fixed_point is None for w in tubes)
    assert all(w.unique_within is not None and w.unique_within > SETTINGS.tube_error
               for w in tubes)
    assert {(t.r_start, t.r_end) for t in report.tubes} >= {w.certified for w in tubes}
    narrowest = min(t.radius for t in report.tubes)
    assert narrowest == min(w.unique_within for w in tubes if w.unique_within is not None)
    _, untubed = check_with(segments, tube_error=0.0)
    assert not untubed.ok  # the guard: without tubes inside pieces it is refused
    _, stricter = check_with(segments, tube_error=narrowest)
    assert not stricter.ok  # and so it is where the tube is narrower than asked for


def test_waivers_in_the_json_report() -> None:
    _, report = check(braking_curl(-CURL))
    data = json.loads(json.dumps(report.to_dict(), allow_nan=False))
    assert data["ok"] is True
    assert data["waivers"]
    first = data["waivers"][0]
    assert set(first) == {"violation", "side", "fixed_point", "reach", "neighbourhood", "reason",
                          "unique_within", "leaving_error", "certified"}
    assert first["leaving_error"] == SETTINGS.leaving_error
    assert first["violation"]["bound"] in {"simplified", "eq13", "uniqueness"}
    assert data["settings"]["neighbourhood_end"] == SETTINGS.neighbourhood_end


# -- a sluggish chair's pauses: near stops --------------------------------------------------------

SLUGGISH = {"motor_tau": 0.4, "motor_tau_left": 0.45, "delay": 0.04, "max_wheel_accel": 15.0,
            "max_wheel_accel_left": 18.0}
"""A simulated chair whose motors lag 0.4 / 0.45 s: two seconds after the joystick is released
it still creeps, and the bathroom drive's pauses are not labelled as stops."""
SLUGGISH_TABLE = ChairDynamics(motor_lag=0.4, motor_lag_left=0.45, delay=0.04,
                               max_wheel_accel=15.0, max_wheel_accel_left=18.0)
BATHROOM = Path(__file__).resolve().parents[1] / "sample_logs" / "bathroom.toml"


def sluggish_bathroom(tmp_path: Path) -> tuple[Path, SiriusConfig]:
    config = dataclasses.replace(SiriusConfig(), chair=SLUGGISH_TABLE)
    target = tmp_path / "bathroom.mcap"
    with Recorder(target, config) as recorder:
        record_sim(load_script(BATHROOM), recorder, seed=1, **SLUGGISH)
    return target, config


def test_a_sluggish_chairs_unlabelled_pauses_are_near_stops(tmp_path: Path) -> None:
    """Through the door, a pause the chair creeps through, a turn on the spot: the line runs
    into the pivot inside one piece and is refused, unless the pause is a near stop."""
    target, config = sluggish_bathroom(tmp_path)
    samples = read_recording(target).samples
    settings = CheckSettings.from_config(config)
    unsplit = check_path(build_path(samples, config.geometry, near_stop_speed=0.0), settings)
    assert not unsplit.ok
    assert any(v.bound == BOUND_UNIQUENESS for v in unsplit.violations)
    report = check_path(build_path(samples, config.geometry), settings)
    assert report.ok, report.violations
    assert KIND_NEAR_STOP in kinds(report)


@pytest.mark.slow
def test_a_sluggish_chair_recovers_through_its_near_stops(tmp_path: Path) -> None:
    target, config = sluggish_bathroom(tmp_path)
    chair = {f"chair.{k}": v for k, v in SLUGGISH.items()}
    model = {f"model.{f.name}": getattr(SLUGGISH_TABLE, f.name)
             for f in dataclasses.fields(SLUGGISH_TABLE)}
    trial = Scenario("sluggish", axes=tuple((k, (v,)) for k, v in (chair | model).items()),
                     seeds=(1,))
    (row,) = evaluate([target], [trial], controllers=("pf",), config=config)
    assert row.outcome == "completed", row.reason
    pieces = build_path(read_recording(target).samples, config.geometry).pieces
    assert row.jumps == len(pieces) - 1 == 2  # through the near stop as at the labelled one
    assert row.end_distance_true < 0.01


@settings(max_examples=200, deadline=None)
@given(st.lists(st.sampled_from([math.nan, 0.0, -0.0, math.inf, -math.inf, 1.5, -2.25])
                | st.floats(allow_nan=True), max_size=20))
def test_the_least_of_the_margins_is_that_of_the_values_not_nan(values: list[float]) -> None:
    array = np.array(values, dtype=np.float64)
    finite = array[~np.isnan(array)]
    want = float(np.min(finite)) if finite.size else None
    got = _nanmin(array)
    assert got == want and (want is None or math.copysign(1.0, got) == math.copysign(1.0, want))


# -- a chair braking at its acceleration limit: the curl of a pivot -------------------------------

BRAKING_AT_THE_LIMIT = {"motor_tau": 0.083, "motor_tau_left": 0.108, "delay": 0.035,
                        "max_wheel_accel": 2.9, "max_wheel_accel_left": 2.1}
"""Random chair 2 of seed 7 in ``benchmarks/unseen_chairs.py``: its wheels shed speed at 2.9
and 2.1 rad/s², so when it brakes into a stop the left wheel runs on alone, a pivot whose
share of jump_speed is a 1.5× faster wheel."""
LONG_MIXED = Path(__file__).resolve().parents[1] / "sample_logs" / "long_mixed.toml"


@pytest.mark.slow
def test_a_braking_curl_on_a_pivot_is_inside_the_creep(tmp_path: Path) -> None:
    """The creep is the longest braking of a motion of jump_speed, however the wheels share
    it (planner.curl_creep): 26.6 mm on this chair, where braking straight covers 19.9 mm
    and one of long_mixed's stops curls 24.8 mm."""
    table = ChairDynamics(motor_lag=0.083, motor_lag_left=0.108, delay=0.035,
                          max_wheel_accel=2.9, max_wheel_accel_left=2.1)
    config = dataclasses.replace(SiriusConfig(), chair=table)
    target = tmp_path / "long_mixed.mcap"
    with Recorder(target, config) as recorder:
        record_sim(load_script(LONG_MIXED), recorder, seed=1, **BRAKING_AT_THE_LIMIT)
    model = build_path(read_recording(target).samples, config.geometry)
    settings = CheckSettings.from_config(config)
    assert_allclose(settings.neighbourhood_end, 0.0266, atol=1e-4)
    report = check_path(model, settings)
    assert report.ok, report.violations
    assert max(w.reach for w in report.waivers if w.side == SIDE_END) > 0.0199
    straight = dataclasses.replace(settings,
                                   neighbourhood_end=motion_coast(0.1, config, table.delay))
    assert not check_path(model, straight).ok
