r"""Projection uniqueness of a recorded path: curvature bounds and singular points (paper §4).

The minimal-distance projection (7), g = e_x ν_des + K_φ² e_φ ω_des = 0, stays unique in a
tube of errors around the path only while the denominator of ṙ (8),

    D(r) = ν² − ω ν e_y + K_φ² ω² − K_φ² e_φ ω' − e_x ν',          (u = u_des(r), ' = d/dr)

stays positive (Theorem 1). This module evaluates three forms of that condition on the path
model of a recording, all reported as *margins* (1 = far from the limit, 0 = on it,
negative = violated):

* **Bound (13)** in arc length: with K = ω/ν and K' = dK/ds,
  K'² < f² = δ²/K_φ² [(1 + K_φ²K²)²/ε² − K²];  margin 1 − |K'|/f.
* **The simplified SIRIUS bound**: |K'| < δ/(ε K_φ) (1 + 0.81 K_φ² K²);  margin 1 − |K'|/bound.
  It is below f — so "a little more restrictive" — for every K exactly when
  (1+x)² − (1+0.81x)² = 0.38x + 0.3439x² ≥ (ε/K_φ)² x for x = K_φ²K² ≥ 0, i.e. when
  ε ≤ √0.38 K_φ ≈ 0.616 K_φ (SIRIUS: ε/K_φ = 0.4, so it is).
* **The general uniqueness margin** (:func:`uniqueness_margin`), valid for any
  parametrisation r and at zero-radius turns, where K is undefined.

Both K-forms divide by ν, so they are evaluated only where the path is not turn-dominated,
K_φ|K| ≤ ``k_form_limit`` (default 2, i.e. radii above 12.5 cm for K_φ = 0.25 m); tighter
turns, down to zero-radius ones, are judged by the general margin alone, which never flags a
pure turn. The limit is not only about ν = 0: K' is a third derivative of the encoder
counts, and with SIRIUS's resolution (15,872 counts per wheel turn, Δ_max = 50,000 counts²)
its count-quantisation noise on a K' = 40 m⁻² clothoid reaches the size of the simplified
bound itself (≈ 6,000 m⁻²) near K = 38 m⁻¹, while the general margin, which uses ν', ω'
directly and bounds e_x by e_x,max, stays above 0.75 there.

Derivation of the general margin
--------------------------------
D is affine in the errors e = (e_x, e_y, e_φ): D(e) = D₀ + fᵀe with

    D₀ = ν² + K_φ²ω²,   f = (−ν', −ων, −K_φ²ω'),

and the projection plane is nᵀe = 0 with n = (ν, 0, K_φ²ω). The errors the supervisor
tolerates form the ellipsoid eᵀA⁻²e ≤ 1, A = diag(a_x, a_y, a_φ). Substitute e = A z: the
feasible set becomes {|z| ≤ 1, mᵀz = 0} with m = A n — a plane through the centre of the
unit ball cuts it in a unit disc — and the objective D₀ + (Af)ᵀz. A linear function on a
disc is smallest at the rim, opposite the in-plane part of its gradient,
w = Π A f with Π = I − m mᵀ/|m|²:  z* = −w/|w|, so

    min D = D₀ − |w| = D₀ − sqrt(fᵀ P f),   P = A Π A,

and, by Lagrange's identity, |w| = |m × A f| / |m| (computed that way: no cancellation).
If m = 0 (u_des = 0, a fixed point) the plane constraint is void and min D = −|A f| ≤ 0.
The margin is min D / D₀ = 1 − |m × A f| / (|m| D₀). It does not depend on the
parametrisation: for r = r(ρ), ũ = r'u and ũ' = r'²u' + r''u, so A f̃ = r'² A f − r'' m and
m̃ = r' m, hence |m̃ × A f̃|/|m̃| = r'²|m × A f|/|m| while D̃₀ = r'² D₀.
Special cases: a pure turn (ν = ν' = 0) has A f ∥ m, margin 1 whatever ω'; a line
(ω = ω' = 0) likewise, whatever ν'; a circle in arc length has margin
1 − a_y|K|/(1 + K_φ²K²) ≥ 1 − a_y/(2K_φ) (the paper's "b = 2K_φ far from e_y,max").

Relation to (13). In arc length (ν = 1, ν' = 0, ω = K, ω' = K') the plane gives
e_x = −K_φ² K e_φ; as a_x → ∞ the ellipsoid becomes the cylinder over the (e_y, e_φ)
ellipse and |w|² → a_y²K² + a_φ²K_φ⁴K'², so min D > 0 ⇔
(1 + K_φ²K²)² > a_y²K² + a_φ²K_φ⁴K'². The ellipse of (12), e_y² + (δK_φe_φ)² = ε², has
a_y = ε, a_φ = ε/(δK_φ), and the condition becomes exactly (13). For finite a_x the set is
smaller, so the general margin is never below the (13) one: (13) is its a_x → ∞ limit.
Here the ellipse axes are taken from (ε, δ, K_φ) by (12) and a_x = e_x,max; SIRIUS's
limits (e_y,max = 0.1 m = ε, e_φ,max = 0.2 rad = ε/(δK_φ)) are that same ellipse.

The least abrupt path that breaks the simplified bound
------------------------------------------------------
The paper integrates the simplified bound, dK/ds = δ/(εK_φ)(1 + 0.81K_φ²K²), K(0) = 0, to
K(s) = tan(0.9 δ s/ε)/(0.9 K_φ). Differentiating: dK/ds = (δ/(εK_φ)) sec²(0.9δs/ε) =
δ/(εK_φ)(1 + tan²) = δ/(εK_φ)(1 + 0.81K_φ²K²), so the printed formula *does* solve the ODE.
For SIRIUS (ε = 0.1 m, δ = 2, K_φ = 0.25 m) it reaches K = 100 m⁻¹ (1 cm radius) at
s = ε/(0.9δ) atan(0.9 K_φ · 100) = 8.48 cm and diverges (zero-radius turn) at
s = πε/(1.8δ) = 8.73 cm; after 6 cm it has only K = 8.3 m⁻¹ (12 cm radius). The paper's
sentence "from a straight line to a small circle of less than 1 cm radius in less than 6 cm
of advance" therefore does not match its formula: the figure is about 8.5 cm (it would be
6 cm only for δ ≈ 2.83, or ε ≈ 7.1 cm). The qualitative point stands: no joystick drive
is that abrupt. See :func:`tan_profile` and :func:`tan_profile_advance`.

Singular points (reported with sample index, time, pose and kind)
-----------------------------------------------------------------
``stop``: a labelled stop (a piece boundary); ``standstill``: an unlabelled zero-length
interval where the path model split; ``fixed_point``: u_des = 0 inside a piece (a cusp:
the chair reversed without stopping) — a violation, since replay can only pass fixed points
at piece boundaries; ``curvature_jump``: a stretch where the general margin is negative —
the curvature changes faster than the projection tolerates, typically a line running into
an in-place turn without a stop — also a violation.

Everything here is pure: arrays in, frozen dataclasses out, no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sirius_cli.config import RecoveryTuning, SiriusConfig
from sirius_cli.kinematics import body_speeds
from sirius_cli.odometry import windowed_speeds
from sirius_cli.path import InputArrays, PathModel, Piece, median
from sirius_cli.planner import braking_creep

FloatArray = NDArray[np.float64]
Pose = tuple[float, float, float]

SIMPLIFIED_FACTOR = 0.81
"""The 0.81 = 0.9² of the simplified bound."""

BOUND_SIMPLIFIED = "simplified"
BOUND_EQ13 = "eq13"
BOUND_UNIQUENESS = "uniqueness"
BOUND_FIXED_POINT = "fixed_point"
BOUND_WHEEL_SPEED = "wheel_speed"

KIND_STOP = "stop"
KIND_STANDSTILL = "standstill"
KIND_NEAR_STOP = "near_stop"
KIND_FIXED_POINT = "fixed_point"
KIND_CURVATURE_JUMP = "curvature_jump"

SIDE_START = "start"
SIDE_END = "end"
SIDE_TUBE = "tube"
WAIVABLE = (BOUND_SIMPLIFIED, BOUND_EQ13, BOUND_UNIQUENESS)
"""The bounds a fixed point's neighbourhood waives: the forms of projection uniqueness.
Fixed points inside a piece and implausible wheel speeds are never waived."""

_CANDIDATE_SPEED = 0.05  # grid minima of |u| below this fraction of the median get refined


# -- formulas over arrays -------------------------------------------------------------------------


def _arr(x: ArrayLike) -> FloatArray:
    return np.asarray(x, dtype=np.float64)


def _where(keep: ArrayLike, values: FloatArray, fill: float | Callable[[], FloatArray]
           ) -> FloatArray:
    """``np.where(keep, values, fill)`` — ``fill`` a number, or a function giving the
    alternative values (called only where some value is not kept) — the same values,
    but without the pass over every point when all are kept (the common case)."""
    keep = np.asarray(keep)
    if keep.all():
        return np.asarray(values)
    kept: FloatArray = np.where(keep, values, fill if isinstance(fill, float) else fill())
    return kept


def curvature(nu: ArrayLike, omega: ArrayLike) -> FloatArray:
    """Planar curvature K = ω_des/ν_des, m⁻¹ (±inf where ν = 0 and ω ≠ 0, nan at u = 0)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return _arr(omega) / _arr(nu)


def curvature_slope(
    nu: ArrayLike, omega: ArrayLike, dnu: ArrayLike, domega: ArrayLike
) -> FloatArray:
    """K' = dK/ds = (ω'ν − ων')/(ν²|ν|), m⁻², for any parameter r (ds = |ν| dr)."""
    nu_a = _arr(nu)
    with np.errstate(divide="ignore", invalid="ignore"):
        return (_arr(domega) * nu_a - _arr(omega) * _arr(dnu)) / (nu_a * nu_a * np.abs(nu_a))


def bound13_squared(k: ArrayLike, epsilon: float, delta: float, k_phi: float) -> FloatArray:
    """f_bound² of eq. (13): δ²/K_φ² [(1 + K_φ²K²)²/ε² − K²], m⁻⁴ (K in m⁻¹, ε and K_φ in m)."""
    k2 = _arr(k) ** 2
    return (delta / k_phi) ** 2 * ((1.0 + k_phi**2 * k2) ** 2 / epsilon**2 - k2)


def simplified_bound(k: ArrayLike, epsilon: float, delta: float, k_phi: float) -> FloatArray:
    """The SIRIUS bound on |K'|: δ/(ε K_φ) (1 + 0.81 K_φ² K²), m⁻²."""
    return delta / (epsilon * k_phi) * (1.0 + SIMPLIFIED_FACTOR * k_phi**2 * _arr(k) ** 2)


def bound_margin(k_slope: ArrayLike, limit: ArrayLike) -> FloatArray:
    """Relative margin 1 − |K'|/limit; −inf where the limit is not positive."""
    lim = _arr(limit)
    with np.errstate(divide="ignore", invalid="ignore"):
        margin = 1.0 - np.abs(_arr(k_slope)) / lim
    return _where(lim > 0.0, margin, -np.inf)


def bound13_margin(
    k: ArrayLike, k_slope: ArrayLike, epsilon: float, delta: float, k_phi: float
) -> FloatArray:
    """Margin to (13): 1 − |K'|/f_bound (−inf where f_bound² ≤ 0, i.e. ε > 2K_φ)."""
    f2 = bound13_squared(k, epsilon, delta, k_phi)
    return bound_margin(k_slope, np.sqrt(np.maximum(f2, 0.0)))


def simplified_margin(
    k: ArrayLike, k_slope: ArrayLike, epsilon: float, delta: float, k_phi: float
) -> FloatArray:
    """Margin to the simplified bound: 1 − |K'| / (δ/(εK_φ)(1 + 0.81K_φ²K²))."""
    return bound_margin(k_slope, simplified_bound(k, epsilon, delta, k_phi))


def ellipse_axes(epsilon: float, delta: float, k_phi: float) -> tuple[float, float]:
    """Semi-axes (a_y in m, a_φ in rad) of the error ellipse (12): e_y² + (δK_φe_φ)² = ε²."""
    return epsilon, epsilon / (delta * k_phi)


def projected_slack(
    nu: ArrayLike,
    omega: ArrayLike,
    dnu: ArrayLike,
    domega: ArrayLike,
    k_phi: float,
    axes: tuple[float, float, float],
) -> FloatArray:
    """sqrt(fᵀPf) = |m × A f|/|m|: how far the errors in the ellipsoid can lower D (module doc).

    ``axes`` = (a_x m, a_y m, a_φ rad); u, u' per unit r; result in (m per unit r)².
    """
    a_x, a_y, a_phi = axes
    nu_a, om = _arr(nu), _arr(omega)
    w_x, w_y, w_z = -a_x * _arr(dnu), -a_y * om * nu_a, -a_phi * k_phi**2 * _arr(domega)
    m_x, m_z = a_x * nu_a, a_phi * k_phi**2 * om
    cross2 = (m_z * w_y) ** 2 + (m_z * w_x - m_x * w_z) ** 2 + (m_x * w_y) ** 2
    m2 = m_x * m_x + m_z * m_z
    with np.errstate(divide="ignore", invalid="ignore"):
        slack2 = _where(m2 > 0.0, cross2 / m2, lambda: w_x * w_x + w_y * w_y + w_z * w_z)
    return np.sqrt(slack2)


def path_denominator(nu: ArrayLike, omega: ArrayLike, k_phi: float) -> FloatArray:
    """D₀ = ν_des² + K_φ² ω_des²: the denominator of eq. (8) with no error, on the path."""
    return _arr(nu) ** 2 + k_phi**2 * _arr(omega) ** 2


def min_denominator(
    nu: ArrayLike,
    omega: ArrayLike,
    dnu: ArrayLike,
    domega: ArrayLike,
    k_phi: float,
    axes: tuple[float, float, float],
) -> FloatArray:
    """min of D (eq. 8 denominator) over the errors on the projection plane in the ellipsoid."""
    return path_denominator(nu, omega, k_phi) - projected_slack(
        nu, omega, dnu, domega, k_phi, axes
    )


def uniqueness_margin(
    nu: ArrayLike,
    omega: ArrayLike,
    dnu: ArrayLike,
    domega: ArrayLike,
    k_phi: float,
    axes: tuple[float, float, float],
) -> FloatArray:
    """General margin min D / D₀ = 1 − sqrt(fᵀPf)/(ν² + K_φ²ω²); nan at u_des = 0."""
    d0 = path_denominator(nu, omega, k_phi)
    return _margin_of(d0, projected_slack(nu, omega, dnu, domega, k_phi, axes))


def _margin_of(d0: FloatArray, slack: FloatArray) -> FloatArray:
    """:func:`uniqueness_margin` from D₀ and the slack."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return _where(d0 > 0.0, 1.0 - slack / d0, math.nan)


def ball_axes(radius: float, k_phi: float) -> tuple[float, float, float]:
    """(a_x, a_y, a_φ) of the ball d_q ≤ ``radius`` (m): e_x² + e_y² + K_φ²e_φ² ≤ ρ², eq. (6)."""
    return radius, radius, radius / k_phi


def unique_radius(
    nu: ArrayLike, omega: ArrayLike, dnu: ArrayLike, domega: ArrayLike, k_phi: float
) -> FloatArray:
    """The largest d_q (m) for which the projection is unique: D > 0 for every error on the
    projection plane with d_q below it (inf where no error lowers D).

    The ball d_q ≤ ρ is the ellipsoid of :func:`projected_slack` with axes (ρ, ρ, ρ/K_φ), and
    the slack is linear in the axes, so min D = D₀ − ρ·slack(1) and the radius is D₀/slack(1).
    It is the tube of the paper's closing remark on §4 ("errors are maintained on a tube
    around the path"), measured in the law's own Lyapunov distance V = ½d_q², which the law
    does not let grow (Theorem 2): a chair that enters a stretch with d_q ≤ ρ keeps it.
    """
    d0 = path_denominator(nu, omega, k_phi)
    slack = projected_slack(nu, omega, dnu, domega, k_phi, ball_axes(1.0, k_phi))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(slack > 0.0, d0 / slack, np.inf)


def tan_profile(s: ArrayLike, epsilon: float, delta: float, k_phi: float) -> FloatArray:
    """The paper's least abrupt path on the simplified bound: K(s) = tan(0.9δs/ε)/(0.9K_φ)."""
    root = math.sqrt(SIMPLIFIED_FACTOR)
    return np.tan(root * delta * _arr(s) / epsilon) / (root * k_phi)


def tan_profile_advance(k: ArrayLike, epsilon: float, delta: float, k_phi: float) -> FloatArray:
    """Advance s (m) at which :func:`tan_profile` reaches curvature K: ε/(0.9δ) atan(0.9K_φK)."""
    root = math.sqrt(SIMPLIFIED_FACTOR)
    return epsilon / (root * delta) * np.arctan(root * k_phi * _arr(k))


def tan_profile_asymptote(epsilon: float, delta: float) -> float:
    """Advance (m) at which the tan profile becomes a zero-radius turn: π ε / (1.8 δ)."""
    return math.pi * epsilon / (2.0 * math.sqrt(SIMPLIFIED_FACTOR) * delta)


def simplified_crossing(k_slope: float, epsilon: float, delta: float, k_phi: float) -> float:
    """|K| below which a constant |K'| breaks the simplified bound (0 if it never does), m⁻¹.

    Solves |K'| = δ/(εK_φ)(1 + 0.81K_φ²K²) for K.
    """
    ratio = abs(k_slope) * epsilon * k_phi / delta - 1.0
    return math.sqrt(ratio / SIMPLIFIED_FACTOR) / k_phi if ratio > 0.0 else 0.0


def slow_stretch(k_nom: float, tuning: RecoveryTuning, hold: float = 0.0,
                 ) -> tuple[float, float]:
    """Motion distance next to a fixed point that the recovery covers below ``jump_speed``, m.

    Returns (arriving, leaving). ``hold``: the stretch after a fixed point over which the
    K_mov plan holds the motion below ``jump_speed`` (the braking creep,
    :func:`sirius_cli.planner.braking_creep`); leaving is at least that. Arriving, K_mov
    follows the ramp down
    (:func:`sirius_cli.recovery.ramp_down`), K² = K_min² + (K_nom² − K_min²) m / ramp_distance,
    so K ≤ v_j for m ≤ ramp_distance (v_j² − K_min²)/(K_nom² − K_min²). Leaving (after the
    start or a jump), it rises as K = K_min + (K_nom − K_min) t / T
    (:func:`sirius_cli.recovery.ramp_up`), and covers ∫K dt = T (v_j² − K_min²)/(2(K_nom − K_min))
    before reaching v_j. v_j is ``jump_speed`` capped at K_nom (a whole motion below it keeps
    the whole ramp slow). Each is at least ``jump_distance``, where the recovery jumps.
    """
    k_min = min(tuning.k_mov_min, k_nom)
    v_j = min(tuning.jump_speed, k_nom)
    if k_nom > k_min:
        arriving = tuning.ramp_distance * (v_j**2 - k_min**2) / (k_nom**2 - k_min**2)
        leaving = tuning.ramp_up_time * (v_j**2 - k_min**2) / (2.0 * (k_nom - k_min))
    else:  # K_nom ≤ K_min: no ramp, the whole motion is K_nom
        arriving = leaving = 0.0
    return max(arriving, tuning.jump_distance), max(leaving, hold, tuning.jump_distance)


def leaving_tube(tuning: RecoveryTuning) -> float:
    """The largest d_q (m) the recovery leaves a fixed point with: 2 ``jump_distance``.

    At the replay's start the error is zero (the odometry starts at the recording's end
    pose). At a jump the chair's error with respect to the next piece is its error with
    respect to the fixed point (paper Fig. 5): at most the motion distance left along the
    piece, ≤ ``jump_distance`` by the jump rule, plus its error off that piece, which the
    jump needs within ``jump_distance`` too (``docs/fixed_points.md``).
    """
    return 2.0 * tuning.jump_distance


_DEFAULTS = SiriusConfig()
_ARRIVING, _LEAVING = slow_stretch(_DEFAULTS.gains.k_mov, _DEFAULTS.recovery,
                                   braking_creep(_DEFAULTS))


# -- settings and report ----------------------------------------------------------------------


@dataclass(frozen=True)
class CheckSettings:
    """What ``sirius check`` judges a path against.

    Attributes
    ----------
    epsilon, delta, k_phi
        ε (m), δ and K_φ (m) of eqs. (12)–(13); the (e_y, e_φ) ellipse follows by (12).
    e_x_max
        a_x of the error ellipsoid, m.
    omega_limit
        K_mov/b_φ, rad/s: recorded |ω_des(t)| above it risks slippage (a warning).
    per_sample
        Grid points per sample interval at which the path is evaluated.
    k_form_limit
        The K-forms are evaluated where K_φ|K| ≤ this; tighter turns are judged by the
        general margin alone.
    fixed_point_tol
        |u_des| below this fraction of the piece's median |u_des| is a fixed point.
    max_wheel_speed
        rad/s: a recorded wheel faster than this (5 m/s at the rim of a 0.165 m wheel) is
        not a wheelchair's drive but a corrupt or foreign recording.
    neighbourhood_start, neighbourhood_end
        L, m of motion distance: a uniqueness violation that lies wholly within L of a
        piece's first sample (where the chair pulled away; the recovery arrives there) or of
        its last (where it braked; the recovery leaves from there) is waived, not refused
        (``docs/fixed_points.md``). From the recovery settings by :func:`slow_stretch`;
        0 waives nothing (the leaving one also follows the ``[chair]`` table: the braking
        creep, :func:`sirius_cli.planner.braking_creep`). On the braking side the waiver
        also needs the projection to be unique for the errors the recovery leaves a fixed
        point with:
    leaving_error, near_point
        ρ, m: on the braking side a violation is waived only if the projection is unique for
        every error with d_q ≤ ρ (:func:`unique_radius`) at every point of the stretch more
        than ``near_point`` (m of motion distance; ``jump_distance``) from the fixed point —
        closer, a non-unique projection moves the desired point no further than a jump does.
        ρ from :func:`leaving_tube`.
    tube_error
        m: anywhere else in a piece a violation of the general margin (not of the paper's
        simplified bound or (13), which are kept where they are judged) is waived only if
        the projection is unique
        for every d_q up to more than this at every point of the stretch, and the supervisor
        then holds the recovery to that d_q there (:attr:`CheckReport.tubes`): ε/2, half
        the error ellipse the bound asks uniqueness for (``docs/fixed_points.md``, "Inside
        a piece"). 0 waives nothing there.
    b_phi
        b_φ, m: the heading's weight in the motion distance √(ν² + b_φ²ω²) that measures L.
    """

    epsilon: float = 0.1
    delta: float = 2.0
    k_phi: float = 0.25
    e_x_max: float = 0.1
    omega_limit: float = 1.6
    per_sample: int = 8
    k_form_limit: float = 2.0
    fixed_point_tol: float = 1e-3
    max_wheel_speed: float = 30.0
    neighbourhood_start: float = _ARRIVING
    neighbourhood_end: float = _LEAVING
    b_phi: float = 0.25
    leaving_error: float = leaving_tube(_DEFAULTS.recovery)
    near_point: float = _DEFAULTS.recovery.jump_distance
    tube_error: float = 0.05

    @classmethod
    def from_config(cls, config: SiriusConfig) -> CheckSettings:
        """The settings of a configuration (limits, gains)."""
        limits, gains = config.limits, config.gains
        arriving, leaving = slow_stretch(gains.k_mov, config.recovery, braking_creep(config))
        return cls(
            epsilon=limits.epsilon,
            delta=limits.delta,
            k_phi=gains.k_phi,
            e_x_max=limits.e_x_max,
            omega_limit=gains.k_mov / gains.b_phi,
            neighbourhood_start=arriving,
            neighbourhood_end=leaving,
            b_phi=gains.b_phi,
            leaving_error=leaving_tube(config.recovery),
            near_point=config.recovery.jump_distance,
            tube_error=0.5 * limits.epsilon,
        )

    @property
    def axes(self) -> tuple[float, float, float]:
        """(a_x, a_y, a_φ) of the error ellipsoid: a_x = e_x,max, the rest from (12)."""
        return (self.e_x_max, *ellipse_axes(self.epsilon, self.delta, self.k_phi))


@dataclass(frozen=True)
class PieceStats:
    """Per-piece figures. Margins are minima over the piece (``None``: not evaluated there).

    ``max_abs_k`` is inf when the piece contains a zero-radius turn; ``max_abs_dk`` and the
    K-form margins cover the points with K_φ|K| ≤ k_form_limit.
    """

    index: int
    first_sample: int
    samples: int
    length: float
    duration: float
    max_abs_k: float | None
    max_abs_dk: float | None
    margin_simplified: float | None
    margin_eq13: float | None
    margin_uniqueness: float | None
    max_abs_omega: float
    omega_limit: float


@dataclass(frozen=True)
class SingularPoint:
    """A point the chair must stop at (or cannot pass): ``kind`` is one of the KIND_* names."""

    kind: str
    index: int
    t: float
    pose: Pose
    piece: int
    r: float
    labelled: bool


@dataclass(frozen=True)
class Violation:
    """A stretch of a piece where ``bound`` fails; the worst point's figures are given."""

    bound: str
    piece: int
    r_start: float
    r_end: float
    index_start: int
    index_end: int
    t_start: float
    t_end: float
    r_worst: float
    pose: Pose
    k: float | None
    dk: float | None
    limit: float | None
    margin: float | None

    def describe(self) -> str:
        """One line for the terminal."""
        where = f"piece {self.piece}, samples {self.index_start}–{self.index_end}"
        return f"{self.bound} bound fails at {where} (t {self.t_start:.2f}–{self.t_end:.2f} s)"


@dataclass(frozen=True)
class Waiver:
    """A uniqueness violation not held against the path (``docs/fixed_points.md``): it lies
    wholly in a fixed point's neighbourhood, or the recovery is held to a tube there.

    ``side``: ``"start"`` — within the neighbourhood of the piece's first sample, where the
    chair pulled away (the recovery arrives there and jumps); ``"end"`` — of its last, where
    the chair braked (the recovery leaves from there, at the replay's start or after a
    jump); ``"tube"`` — anywhere else, where the projection is still unique for every d_q
    the supervisor lets the recovery have there. ``fixed_point``: the recording's sample
    index of that point (``None`` for a tube). ``reach``: motion distance from the fixed
    point to the far end of the violated stretch, m (≤ ``neighbourhood``, L; for a tube the
    distance to the nearer end, and ``neighbourhood`` NaN). On the braking side and for a
    tube ``unique_within``: the largest d_q (m) for which the projection is unique over the
    stretch (:func:`unique_radius`; on the braking side beyond ``near_point``, ``None``: no
    error breaks it there, or the stretch lies wholly within ``near_point``), above
    ``leaving_error`` (ρ, m); on the pull-away side both are ``None``. ``certified``: the
    stretch of the piece, (r_start, r_end), over which the recovery must keep d_q within
    ``unique_within`` (the supervisor aborts beyond it: :attr:`CheckReport.tubes`): the
    braking neighbourhood, or the violated stretch; ``None`` on the pull-away side.
    """

    violation: Violation
    side: str
    fixed_point: int | None
    reach: float
    neighbourhood: float
    reason: str
    unique_within: float | None = None
    leaving_error: float | None = None
    certified: tuple[float, float] | None = None


@dataclass(frozen=True)
class Tube:
    """Where ``check`` certified a stretch of the path only for small errors: on piece
    ``piece`` between ``r_start`` and ``r_end`` (its own r) the projection is unique for
    d_q ≤ ``radius`` m (a waiver's ``unique_within``). The supervisor holds the recovery to
    it (``sirius_cli.engine``): the braking neighbourhood a leg leaves a fixed point
    through, or a stretch inside a piece whose uniqueness bound was waived for the tube."""

    piece: int
    r_start: float
    r_end: float
    radius: float


@dataclass(frozen=True)
class CheckReport:
    """The outcome of a check: the path may be recovered when :attr:`ok`."""

    pieces: tuple[PieceStats, ...]
    singular_points: tuple[SingularPoint, ...]
    violations: tuple[Violation, ...]
    warnings: tuple[str, ...]
    settings: CheckSettings = field(default_factory=CheckSettings)
    waivers: tuple[Waiver, ...] = ()

    @property
    def tubes(self) -> tuple[Tube, ...]:
        """The tubes the waivers certified (braking side and inside pieces), in order."""
        return tuple(Tube(w.violation.piece, *w.certified, w.unique_within)
                     for w in self.waivers
                     if w.certified is not None and w.unique_within is not None)

    @property
    def ok(self) -> bool:
        """No violation: every bound holds and no fixed point lies inside a piece."""
        return not self.violations

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready data (non-finite numbers become ``None``)."""
        data = asdict(self)
        data["ok"] = self.ok
        return _jsonable(data)  # type: ignore[no-any-return]


def _jsonable(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: _jsonable(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(item) for item in value]
    return value


# -- evaluating one piece ---------------------------------------------------------------------


class _Grid(NamedTuple):
    """One piece evaluated on its dense grid."""

    r: FloatArray
    u: InputArrays
    k: FloatArray
    dk: FloatArray
    k_form: NDArray[np.bool_]
    simplified: FloatArray
    eq13: FloatArray
    general: FloatArray
    speed2: FloatArray
    """D₀ = ν² + K_φ²ω² (:func:`path_denominator`)."""


def _evaluate(piece: Piece, settings: CheckSettings) -> _Grid:
    eps, delta, k_phi = settings.epsilon, settings.delta, settings.k_phi
    r, u = piece.dense_inputs(settings.per_sample)
    k = curvature(u.nu, u.omega)
    dk = curvature_slope(u.nu, u.omega, u.dnu, u.domega)
    k_form = np.abs(u.nu) * settings.k_form_limit >= k_phi * np.abs(u.omega)
    k_form &= u.nu != 0.0
    k_in, dk_in = _where(k_form, k, 0.0), _where(k_form, dk, 0.0)
    simplified = _where(k_form, simplified_margin(k_in, dk_in, eps, delta, k_phi), math.nan)
    eq13 = _where(k_form, bound13_margin(k_in, dk_in, eps, delta, k_phi), math.nan)
    d0 = path_denominator(u.nu, u.omega, k_phi)
    general = _margin_of(d0, projected_slack(u.nu, u.omega, u.dnu, u.domega, k_phi,
                                             settings.axes))
    return _Grid(r, u, k, dk, k_form, simplified, eq13, general, d0)


def _nanmin(values: FloatArray) -> float | None:
    """The least value that is not NaN; ``None`` if there is none."""
    low = float(np.fmin.reduce(values)) if values.size else math.nan  # NaN: none but NaN
    if low == 0.0:  # a signed zero: the sign of the one np.min picks
        finite = values[~np.isnan(values)]
        return float(np.min(finite))
    return None if math.isnan(low) else low


def max_turn_rate(piece: Piece) -> float:
    """Largest recorded |ω_des(t)|, rad/s: |Δφ|/Δt over the sample intervals (secants).

    Secants, not the spline's ω_des(r)·dr/dt: the interval times are quantised by the frame
    rate and the spline would amplify that jitter.
    """
    geometry = piece.geometry
    _, turned = body_speeds(np.diff(piece.theta_right), np.diff(piece.theta_left),
                            geometry.wheel_radius, geometry.half_track)
    dphi = np.abs(turned)
    dt = np.diff(piece.t)
    with np.errstate(divide="ignore", invalid="ignore"):
        rate = np.where(dt > 0.0, dphi / dt, 0.0)
    return float(np.max(rate))


def _max_abs_k(grid: _Grid) -> float:
    """max |K| on the grid; inf where ν vanishes against |u| (a zero-radius turn)."""
    nu, omega = np.abs(grid.u.nu), np.abs(grid.u.omega)
    # ν ≤ 1e-9·hypot(ν, ω) only where ν ≤ 2e-9 (ν + ω) (hypot ≤ ν + ω): hypot (20 ns a
    # point) only there
    near = np.flatnonzero(nu <= 2e-9 * (nu + omega))
    speed = np.hypot(nu[near], omega[near])
    if np.any((nu[near] <= 1e-9 * speed) & (omega[near] > 0.0)):
        return math.inf
    with np.errstate(divide="ignore", invalid="ignore"):
        k = _where(nu > 0.0, omega / nu, 0.0)
    return float(np.max(k))


def _stats(piece: Piece, grid: _Grid, settings: CheckSettings) -> PieceStats:
    """Per-piece figures of ``grid`` (with the waived stretches already masked out)."""
    dk = np.abs(grid.dk[grid.k_form & ~np.isnan(grid.general)])
    return PieceStats(
        index=piece.index,
        first_sample=piece.first_sample,
        samples=piece.last_sample - piece.first_sample + 1,
        length=piece.length,
        duration=piece.duration,
        max_abs_k=_max_abs_k(grid),
        max_abs_dk=float(np.max(dk)) if dk.size else None,
        margin_simplified=_nanmin(grid.simplified),
        margin_eq13=_nanmin(grid.eq13),
        margin_uniqueness=_nanmin(grid.general),
        max_abs_omega=max_turn_rate(piece),
        omega_limit=settings.omega_limit,
    )


def _runs(mask: NDArray[np.bool_]) -> Iterator[tuple[int, int]]:
    """Inclusive (start, end) index pairs of the True runs of ``mask``."""
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1
    yield from zip(starts.tolist(), ends.tolist(), strict=True)


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


def _violations(
    piece: Piece, grid: _Grid, margin: FloatArray, bound: str, limit: FloatArray | None
) -> list[Violation]:
    out = []
    for lo, hi in _runs(margin < 0.0):
        worst = lo + int(np.argmin(margin[lo : hi + 1]))
        r0, r1, rw = float(grid.r[lo]), float(grid.r[hi]), float(grid.r[worst])
        t0, t1 = piece.times([r0, r1]).tolist()
        k_form = bool(grid.k_form[worst])
        out.append(
            Violation(
                bound=bound,
                piece=piece.index,
                r_start=r0,
                r_end=r1,
                index_start=piece.sample_index(r0),
                index_end=piece.sample_index(r1),
                t_start=t0,
                t_end=t1,
                r_worst=rw,
                pose=piece.pose(rw),
                k=_finite(float(grid.k[worst])) if k_form else None,
                dk=_finite(float(grid.dk[worst])) if k_form else None,
                limit=None if limit is None else _finite(float(limit[worst])),
                margin=_finite(float(margin[worst])),
            )
        )
    return out


def _bound_violations(piece: Piece, grid: _Grid, settings: CheckSettings) -> list[Violation]:
    if not (np.any(grid.simplified < 0.0) or np.any(grid.eq13 < 0.0)
            or np.any(grid.general < 0.0)):
        return []  # the common case: no stretch to describe, no limits to compute
    eps, delta, k_phi = settings.epsilon, settings.delta, settings.k_phi
    k = np.where(grid.k_form, grid.k, 0.0)
    f13 = np.sqrt(np.maximum(bound13_squared(k, eps, delta, k_phi), 0.0))
    return [
        *_violations(
            piece, grid, grid.simplified, BOUND_SIMPLIFIED,
            simplified_bound(k, eps, delta, k_phi),
        ),
        *_violations(piece, grid, grid.eq13, BOUND_EQ13, f13),
        *_violations(piece, grid, grid.general, BOUND_UNIQUENESS, None),
    ]


def _speed2(piece: Piece, r: float, k_phi: float) -> float:
    point = piece.point(r)
    return point.nu**2 + k_phi**2 * point.omega**2


def _fixed_points(piece: Piece, grid: _Grid, settings: CheckSettings) -> list[float]:
    """r of the interior points where u_des vanishes (refined grid minima of |u|)."""
    k_phi = settings.k_phi
    speed2 = grid.speed2  # ν² + K_φ²ω² on the grid
    scale2 = median(speed2)
    inner = speed2[1:-1]
    is_min = (inner <= speed2[:-2]) & (inner <= speed2[2:])
    low = inner < _CANDIDATE_SPEED**2 * scale2
    found: list[float] = []
    candidates = (np.flatnonzero(is_min & low) + 1).tolist()
    if candidates:  # scipy's optimizer costs 0.3 s to import: only when there is work for it
        from scipy.optimize import minimize_scalar  # noqa: PLC0415
    for i in candidates:
        lo, hi = float(grid.r[i - 1]), float(grid.r[i + 1])
        best = minimize_scalar(
            lambda r: _speed2(piece, r, k_phi), bounds=(lo, hi), method="bounded",
            options={"xatol": 1e-10},
        )
        r_min = float(best.x)
        vanishes = _speed2(piece, r_min, k_phi) <= settings.fixed_point_tol**2 * scale2
        if vanishes and (not found or r_min - found[-1] > 1.0 / settings.per_sample):
            found.append(r_min)
    return found


def _interior_point(piece: Piece, kind: str, r: float) -> SingularPoint:
    return SingularPoint(
        kind=kind,
        index=piece.sample_index(r),
        t=float(piece.times([r])[0]),
        pose=piece.pose(r),
        piece=piece.index,
        r=r,
        labelled=False,
    )


def _fixed_point_violation(piece: Piece, r: float) -> Violation:
    index = piece.sample_index(r)
    t = float(piece.times([r])[0])
    return Violation(
        bound=BOUND_FIXED_POINT, piece=piece.index, r_start=r, r_end=r, index_start=index,
        index_end=index, t_start=t, t_end=t, r_worst=r, pose=piece.pose(r), k=None, dk=None,
        limit=None, margin=None,
    )


def _jump_points(piece: Piece, violations: Sequence[Violation]) -> list[SingularPoint]:
    return [
        _interior_point(piece, KIND_CURVATURE_JUMP, v.r_worst)
        for v in violations
        if v.bound == BOUND_UNIQUENESS
    ]


class PieceCheck(NamedTuple):
    """What :func:`check_piece` finds in one piece."""

    stats: PieceStats
    singular: list[SingularPoint]
    violations: list[Violation]
    warnings: list[str]
    waivers: list[Waiver]


def fixed_point_reach(
    metres: FloatArray, r: FloatArray, knots: FloatArray, r_start: float, r_end: float
) -> tuple[float, float]:
    """Motion distance (m) from each end of a piece to the stretch [r_start, r_end], at the
    recording's resolution: (from r = 0 to the last knot at or before r_end, from the first
    knot at or after r_start to r_max). A spline spreads a change of curvature over the
    sample interval before it, so within one interval a stretch's far end says nothing the
    samples do. ``r``, ``metres``: the table of :func:`sirius_cli.recovery.motion_distance`
    on the check's grid; ``knots``: the piece's r at its samples."""
    below = knots[max(int(np.searchsorted(knots, r_end, side="right")) - 1, 0)]
    above = knots[min(int(np.searchsorted(knots, r_start, side="left")), len(knots) - 1)]
    far = np.interp([below, above], r, metres)
    return float(far[0]), float(metres[-1] - far[1])


class _Near(NamedTuple):
    """Where a violated stretch lies with respect to its piece's ends."""

    reach: tuple[float, float]
    """Motion distance (m) from each end to the stretch (:func:`fixed_point_reach`)."""
    unique_within: float
    """min :func:`unique_radius` (m) over the stretch's grid points more than ``near_point``
    from the piece's end (inf if none)."""


def _near(grid: _Grid, violation: Violation, table: tuple[FloatArray, FloatArray],
          knots: FloatArray, settings: CheckSettings) -> _Near:
    r, metres = table
    reach = fixed_point_reach(metres, r, knots, violation.r_start, violation.r_end)
    inside = (grid.r >= violation.r_start) & (grid.r <= violation.r_end)
    inside &= metres[-1] - np.interp(grid.r, r, metres) > settings.near_point
    u = grid.u
    radius = unique_radius(u.nu[inside], u.omega[inside], u.dnu[inside], u.domega[inside],
                           settings.k_phi)
    return _Near(reach, float(np.min(radius, initial=np.inf)))


def _waiver(piece: Piece, violation: Violation, near: _Near, settings: CheckSettings,
            table: tuple[FloatArray, FloatArray]) -> Waiver | None:
    """The waiver of ``violation`` if it lies within L of one of the piece's ends (and, on
    the braking side, the projection is unique there for the errors the recovery leaves
    the fixed point with), or, anywhere else, a violation of the general margin (the only
    form judged in tight turns) where the projection is unique over the stretch for d_q
    beyond ``tube_error`` (a tube the supervisor holds the recovery to). ``table``: the piece's
    motion distance (r, m) (:func:`sirius_cli.recovery.motion_distance`)."""
    if violation.bound not in WAIVABLE:
        return None
    reach = near.reach
    if reach[0] <= settings.neighbourhood_start:
        return Waiver(
            violation=violation, side=SIDE_START, fixed_point=piece.first_sample,
            reach=reach[0], neighbourhood=settings.neighbourhood_start,
            reason=(f"within {1e3 * reach[0]:.1f} mm of the fixed point at sample "
                    f"{piece.first_sample} (the chair pulled away from it; the recovery "
                    f"arrives there and jumps), inside the "
                    f"{1e3 * settings.neighbourhood_start:.1f} mm the recovery covers there "
                    "below jump_speed"),
        )
    tube = settings.leaving_error
    unique = _finite(near.unique_within)
    within = "any error" if unique is None else f"d_q up to {1e3 * unique:.1f} mm"
    if reach[1] <= settings.neighbourhood_end:
        if near.unique_within <= tube:
            return None
        r, metres = table
        r_hold = float(np.interp(metres[-1] - settings.neighbourhood_end, metres, r))
        return Waiver(
            violation=violation, side=SIDE_END, fixed_point=piece.last_sample,
            reach=reach[1], neighbourhood=settings.neighbourhood_end, unique_within=unique,
            leaving_error=tube, certified=(r_hold, piece.r_max),
            reason=(f"within {1e3 * reach[1]:.1f} mm of the fixed point at sample "
                    f"{piece.last_sample} (the chair braked into it; the recovery leaves from "
                    f"there), inside the {1e3 * settings.neighbourhood_end:.1f} mm it crosses "
                    f"below jump_speed, and the projection is unique there for {within}"
                    f" (the recovery leaves a fixed point with d_q ≤ {1e3 * tube:.1f} mm)"),
        )
    if (violation.bound != BOUND_UNIQUENESS or settings.tube_error <= 0.0
            or near.unique_within <= settings.tube_error):
        return None  # inside a piece the paper's own bound, where it is judged, is kept
    return Waiver(
        violation=violation, side=SIDE_TUBE, fixed_point=None, reach=min(reach),
        neighbourhood=math.nan, unique_within=unique, leaving_error=settings.tube_error,
        certified=(violation.r_start, violation.r_end),
        reason=(f"the projection is unique there for {within}, more than the "
                f"{1e3 * settings.tube_error:.1f} mm (ε/2) a tube needs; the recovery is "
                "held within it"),
    )


def _waive(
    piece: Piece, grid: _Grid, found: list[Violation], settings: CheckSettings
) -> tuple[_Grid, list[Violation], list[Waiver]]:
    """Split ``found`` into kept violations and waivers; mask the waived stretches of the
    grid's margins (NaN) so the piece's minima describe what is required."""
    if max(settings.neighbourhood_start, settings.neighbourhood_end) <= 0.0 or not found:
        return grid, found, []
    from sirius_cli.recovery import motion_distance  # noqa: PLC0415  (with the controller:
    # imported only for a path that has violations to judge)

    table = motion_distance(piece, settings.b_phi, settings.per_sample)
    kept, waivers = [], []
    waived = np.zeros(len(grid.r), dtype=bool)
    for v in found:
        waiver = _waiver(piece, v, _near(grid, v, table, piece.knots, settings), settings,
                         table)
        if waiver is None:
            kept.append(v)
            continue
        waivers.append(waiver)
        waived |= (grid.r >= v.r_start) & (grid.r <= v.r_end)
    masked = [np.where(waived, np.nan, m) for m in (grid.simplified, grid.eq13, grid.general)]
    return grid._replace(simplified=masked[0], eq13=masked[1], general=masked[2]), kept, waivers


def check_piece(piece: Piece, settings: CheckSettings) -> PieceCheck:
    """Stats, interior singular points, violations, waivers and warnings of one piece."""
    grid = _evaluate(piece, settings)
    grid, violations, waivers = _waive(
        piece, grid, _bound_violations(piece, grid, settings), settings)
    stats = _stats(piece, grid, settings)
    cusps = _fixed_points(piece, grid, settings)
    singular = [_interior_point(piece, KIND_FIXED_POINT, r) for r in cusps]
    singular += _jump_points(piece, violations)
    violations += [_fixed_point_violation(piece, r) for r in cusps]
    violations += _wheel_speed_violations(piece, settings)
    warnings = []
    if stats.max_abs_omega > settings.omega_limit:
        warnings.append(
            f"piece {piece.index}: |ω_des| reached {stats.max_abs_omega:.2f} rad/s, above "
            f"K_mov/b_φ = {settings.omega_limit:.2f} rad/s (the drive may have slipped)"
        )
    return PieceCheck(stats, singular, violations, warnings, waivers)


def _wheel_speed_violations(piece: Piece, settings: CheckSettings) -> list[Violation]:
    """Sample intervals in which a wheel turned faster than ``max_wheel_speed``, each speed
    measured over at least :data:`~sirius_cli.odometry.SPEED_WINDOW` (samples that came in
    one burst of frames are no faster for it)."""
    speed = np.fmax(windowed_speeds(piece.t, piece.theta_right),
                    windowed_speeds(piece.t, piece.theta_left))
    out = []
    for k in np.flatnonzero(speed > settings.max_wheel_speed).tolist():
        r0, r1 = float(piece.knots[k]), float(piece.knots[k + 1])
        out.append(Violation(
            bound=BOUND_WHEEL_SPEED, piece=piece.index, r_start=r0, r_end=r1,
            index_start=piece.sample_indices[k], index_end=piece.sample_indices[k + 1],
            t_start=float(piece.t[k]), t_end=float(piece.t[k + 1]), r_worst=r1,
            pose=piece.pose(r1), k=None, dk=None, limit=settings.max_wheel_speed,
            margin=float(1.0 - speed[k] / settings.max_wheel_speed),
        ))
    return out


# -- boundaries between pieces ----------------------------------------------------------------


def _sample_pose(model: PathModel, index: int) -> tuple[Pose, int, float]:
    """Pose of recording sample ``index``, with the piece and r it belongs to (or ends)."""
    owner = model.pieces[0]
    for piece in model.pieces:
        last = piece.last_sample
        if piece.first_sample <= index <= last:
            r = piece.r_at_sample(index)
            return piece.pose(r), piece.index, r
        if last < index:
            owner = piece
    if index < owner.first_sample:
        return owner.start_pose, owner.index, 0.0
    return owner.end_pose, owner.index, owner.r_max


def boundary_points(model: PathModel) -> list[SingularPoint]:
    """Labelled stops, and where the path model split without a label — unlabelled
    standstills, and near stops (:func:`sirius_cli.path.near_stops`) — in time order."""
    indices = dict.fromkeys(np.flatnonzero(model.samples.stop).tolist(), KIND_STOP)
    for before, after in zip(model.pieces, model.pieces[1:], strict=False):
        kind = KIND_STANDSTILL if after.first_sample > before.last_sample else KIND_NEAR_STOP
        indices.setdefault(after.first_sample, kind)
    points = []
    for index in sorted(indices):
        pose, piece, r = _sample_pose(model, index)
        kind = indices[index]
        points.append(
            SingularPoint(kind, index, float(model.samples.t[index]), pose, piece, r,
                          kind == KIND_STOP)
        )
    return points


def check_path(model: PathModel, settings: CheckSettings | None = None) -> CheckReport:
    """Check a recorded path for recoverability (paper section 4, docs/design.md §7).

    Parameters
    ----------
    model
        The path model of the recording (:func:`sirius_cli.path.build_path`).
    settings
        Bounds and tolerances; the defaults are SIRIUS's.

    Returns
    -------
    CheckReport
        Per-piece stats, singular points (in time order), violations and warnings.
    """
    settings = settings or CheckSettings()
    results = [check_piece(piece, settings) for piece in model.pieces]
    singular = boundary_points(model) + [p for res in results for p in res.singular]
    singular.sort(key=lambda p: (p.t, p.index))
    return CheckReport(
        pieces=tuple(res.stats for res in results),
        singular_points=tuple(singular),
        violations=tuple(v for res in results for v in res.violations),
        warnings=tuple(w for res in results for w in res.warnings),
        settings=settings,
        waivers=tuple(w for res in results for w in res.waivers),
    )
