"""The paper's path follower (sections 3–5; docs/design.md §6): projection, ṙ, exigency ∩ law.

Errors live in the path frame at the projected point q_des(r) (paper section 2)::

    e = R(φ_des) (q − q_des),      e_φ wrapped to (−π, π].

**Projection (7).** With the robot "frozen" (u = 0) the errors vary with r as
e_x' = −ν_des + ω_des e_y, e_y' = −ω_des e_x, e_φ' = −ω_des, so

    ∂(½ d_q²)/∂r = −g,        g(r) = e_x ν_des(r) + K_φ² e_φ ω_des(r),
    dg/dr = −D,               D(r) = ν² − ω ν e_y + K_φ² ω² − K_φ² e_φ ω' − e_x ν'

(ν, ω, ν', ω' the path's u_des(r) and its r-derivative). D is the denominator of (8) and the
second derivative of ½ d_q²: D > 0 is a local minimum. Newton's step is therefore
r ← r − g/(dg/dr) = r + g/D, seeded by the previous r plus ṙ dt. D ≤ a small threshold is the
loss of uniqueness of Theorem 1 and is reported (:attr:`Status.UNIQUENESS_LOST`), as is a
Newton iteration that does not settle within a few steps; neither is guessed past.

**ṙ (8).** Differentiating g = 0 in time with q moving: ṙ = (ν ν_des cos e_φ + K_φ² ω ω_des)/D.

**Motion exigency (5)** ν² + b_φ² ω² = K_mov², a circle of radius K_mov in the plane
(ν, w = b_φ ω). **Control law (14a)** a ν + b ω = c with a = e_x cos e_φ + e_y sin e_φ,
b = K_φ² e_φ, c = −(a²/τ_xy + K_φ² e_φ²/τ_φ): a line in that plane, normal N = (a, b/b_φ).
Along the projection V = ½ d_q² has V̇ = a ν + b ω (the r-term is −g ṙ = 0), so *every* point
of the line, and in particular both of its intersections with the circle, gives the same
V̇ = c ≤ 0: the choice between them cannot change the decay of V, only the progress along the
path and the smoothness of the command.

**Switching rule 14a → 14b.** The line (14a) degenerates (a = b = c = 0) exactly where
e_x = e_φ = 0 — the nonholonomic set where V̇ must vanish whatever u is — even with e_y ≠ 0.
Near it N = O(s) and c = O(s²) in the distance s from that set, so the line passes O(s) from
the origin and its direction tends to that of (14b)
(ν_des e_y − K_φ² ω_des) ν + K_φ² ν_des ω = 0 (derived from (14a) with the projection (7)
e_x ν_des = −K_φ² e_φ ω_des, dividing by s). The direction of N computed from (14a) is
reliable while |N| is large against the error in e_x: the projection is polished to O(r_tol²)
(see :func:`project`), leaving the rounding of q − q_des (≈ 1e-15 |q| m), so (14a) is used
while |N| = ‖(a, K_φ² e_φ/b_φ)‖ ≥ ``n_min`` (1e-8 m) and (14b) below. At the switch the two lines
differ by an offset |c|/|N| ≈ n_min/τ and an angle O(e_φ) — velocity jumps below 1e-8 m/s.

**Choice of intersection.** Of the two points p0 ± t T (p0 the foot of the line, T its unit
direction), take the one with the larger σ ṙ, i.e. that moves r the commanded way σ; as ṙ D
is the linear form M·p with M = (ν_des cos e_φ, K_φ² ω_des/b_φ), that is the sign of σ M·T.
Near the path T ∥ M (with b_φ = K_φ exactly), so the rule is decisive; only when the line is
within ``choice_band`` (relative) of perpendicular to M — both points then move r almost
alike — the previous command decides (the point nearer to it), for continuity. Where the line
misses the circle (|c| > K_mov |N|) the command is the circle point of most negative V̇,
−K_mov N/|N|, which is also the limit of both intersections at tangency: continuous.
Commands are always on the circle (or zero when K_mov = 0): never outside the ellipse.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Generic, NamedTuple, Protocol

import numpy as np

from sirius_cli import elementwise as ew
from sirius_cli.config import Gains, RobotGeometry
from sirius_cli.elementwise import Code, R, R_co, Truth
from sirius_cli.kinematics import wheel_speeds, wrap_angle
from sirius_cli.path import Piece

Pose = tuple[float, float, float]


class Point(Protocol[R_co]):
    """The path q_des(r), u_des(r) and its r-derivatives at one r (floats:
    :class:`~sirius_cli.path.PathPoint`) or at one r per trial (arrays:
    :class:`~sirius_cli.path.PathArrays`)."""

    @property
    def x(self) -> R_co: ...
    @property
    def y(self) -> R_co: ...
    @property
    def phi(self) -> R_co: ...
    @property
    def nu(self) -> R_co: ...
    @property
    def omega(self) -> R_co: ...
    @property
    def dnu(self) -> R_co: ...
    @property
    def domega(self) -> R_co: ...
    def __iter__(self) -> Iterator[R_co]:
        """The fields in the order above (x, y, φ, ν, ω, ν', ω')."""
        ...


class GainsLike(Protocol[R_co]):
    """K_φ, b_φ, τ_xy, τ_φ: floats (:class:`~sirius_cli.config.Gains`) or one per trial."""

    @property
    def k_phi(self) -> R_co: ...
    @property
    def b_phi(self) -> R_co: ...
    @property
    def tau_xy(self) -> R_co: ...
    @property
    def tau_phi(self) -> R_co: ...


class Status(IntEnum):
    """Outcome of one controller step; anything but ``OK`` commands zero speed."""

    OK = 0
    UNIQUENESS_LOST = 1
    """D ≤ threshold (Theorem 1): the projection is not locally unique here."""
    NO_CONVERGENCE = 2
    """Newton's iteration for (7) did not settle within ``max_iter`` steps."""
    FIXED_POINT = 3
    """u_des = 0 with vanishing errors: neither (14a) nor (14b) defines a direction."""
    END = 4
    """A peer controller reached the end of its path (goal reached)."""


class Law(IntEnum):
    """Which branch produced the command."""

    HOLD = 0
    """Zero command (K_mov = 0, or a failure status)."""
    LINE_14A = 1
    """The line (14a) intersected with the ellipse (5)."""
    LIMIT_14B = 2
    """The limit line (14b) intersected with the ellipse (5)."""
    DESCENT = 3
    """(14a) misses the ellipse: the ellipse point of most negative V̇."""
    ROTATE = 4
    """Peer controllers: rotate in place."""
    TRACK = 5
    """Peer controllers: their own tracking law."""


@dataclass(frozen=True)
class SolverSettings:
    """Numerical settings of the projection and of the law's branch choices.

    Attributes
    ----------
    r_tol
        Newton has converged when its step |g/D| ≤ r_tol (units of r).
    max_iter
        Newton steps allowed before :attr:`Status.NO_CONVERGENCE`.
    d_min_rel, d_min_abs
        Uniqueness is lost when D ≤ d_min_rel (ν_des² + K_φ² ω_des²) + d_min_abs, i.e. when
        D falls to 1 % of its value on the path (ṙ would be amplified 100-fold).
    n_min
        m: (14b) replaces (14a) when ‖(a, b/b_φ)‖ < n_min (see the module docstring).
    choice_band
        Relative band |σ M·T| ≤ choice_band ‖M‖ in which the previous command, not the
        progress, picks the intersection.
    """

    r_tol: float = 1e-9
    max_iter: int = 8
    d_min_rel: float = 1e-2
    d_min_abs: float = 1e-12
    n_min: float = 1e-8
    choice_band: float = 0.05


class ControllerState(NamedTuple):
    """What a controller carries from one step to the next.

    ``r``: the path parameter of the last step; ``r_dot``: its rate, 1/s (from (8) for the
    path follower); ``nu, omega``: the last command, m/s and rad/s.
    """

    r: float
    r_dot: float = 0.0
    nu: float = 0.0
    omega: float = 0.0

    @classmethod
    def after(cls, step: StepResult[float]) -> ControllerState:
        """The state to pass to the step after ``step``."""
        return cls(step.r, step.r_dot, step.nu, step.omega)


class Projection(NamedTuple, Generic[R_co]):
    """The projection (7) of a pose on a piece: r, q_des(r), the errors, g, D and status.

    Floats (and a :class:`Status`) for one pose; from :func:`newton` over arrays, one array
    element per trial (the status and the iteration count int arrays).
    """

    r: R_co
    des: Point[R_co]
    e_x: R_co
    e_y: R_co
    e_phi: R_co
    g: R_co
    D: R_co
    status: Code
    iterations: Code


class StepResult(NamedTuple, Generic[R_co]):
    """One controller step: where on the path, the errors, the command and its status.

    Errors in m, m, rad; ``d_q`` eq. (6) in m; ``nu, omega`` the command (m/s, rad/s);
    ``r_dot`` from (8) with that command; ``D`` the denominator of (8) (NaN for peers that do
    not project); ``des`` the path point q_des(r), u_des(r). Floats for one step; arrays of
    one element per trial from :func:`step_values` (status and law as int arrays).
    """

    r: R_co
    r_dot: R_co
    e_x: R_co
    e_y: R_co
    e_phi: R_co
    d_q: R_co
    nu: R_co
    omega: R_co
    D: R_co
    status: Code
    law: Code
    des: Point[R_co]

    @property
    def ok(self) -> bool:
        """Whether the step succeeded (its command is usable)."""
        return self.status is Status.OK


def step_wheels(step: StepResult[R], geometry: RobotGeometry) -> tuple[R, R]:
    """A step's command as wheel angular speeds (θ̇_R, θ̇_L), rad/s: θ̇ = (ν ± d ω)/R.

    A function, not a method: mypy cannot check a method of a NamedTuple generic in a
    constrained type variable (:data:`~sirius_cli.elementwise.R`).
    """
    return wheel_speeds(step.nu, step.omega, geometry.wheel_radius, geometry.half_track)


class Controller(Protocol):
    """The interface shared by the path follower and its peers (:mod:`sirius_cli.peers`)."""

    def start(
        self, piece: Piece, q: Pose, sigma: int, k_mov: float, r_guess: float | None = None
    ) -> ControllerState:
        """The state before the first step for a robot at ``q``."""
        ...

    def step(
        self, piece: Piece, q: Pose, prev: ControllerState, dt: float, sigma: int, k_mov: float
    ) -> StepResult[float]:
        """One control step at pose ``q``, ``dt`` seconds after the step that gave ``prev``."""
        ...


# -- pure formulas, over floats (one replay) or arrays (one value per batch trial) ---------------


def path_errors(x: R, y: R, phi: R, des: Point[R]) -> tuple[R, R, R]:
    """e = R(φ_des)(q − q_des) (paper section 2), e_φ wrapped to (−π, π]; m, m, rad."""
    c, s = ew.cos(des.phi), ew.sin(des.phi)
    dx, dy = x - des.x, y - des.y
    return c * dx + s * dy, c * dy - s * dx, wrap_angle(phi - des.phi)


def distance(e_x: R, e_y: R, e_phi: R, k_phi: R | float) -> R:
    """d_q = sqrt(e_x² + e_y² + K_φ² e_φ²), eq. (6), m."""
    return ew.sqrt(e_x * e_x + e_y * e_y + k_phi * k_phi * e_phi * e_phi)


def projection_residual(e_x: R, e_phi: R, nu_des: R, omega_des: R, k_phi: R | float) -> R:
    """g = e_x ν_des + K_φ² e_φ ω_des: zero on the projection (7); g = −∂(½ d_q²)/∂r."""
    return e_x * nu_des + k_phi * k_phi * e_phi * omega_des


def projection_slope(e_x: R, e_y: R, e_phi: R, des: Point[R], k_phi: R | float) -> R:
    """D = −dg/dr, the denominator of (8): ν² − ω ν e_y + K_φ²ω² − K_φ² e_φ ω' − e_x ν'."""
    k2 = k_phi * k_phi
    nu, om = des.nu, des.omega
    return nu * nu - om * nu * e_y + k2 * om * om - k2 * e_phi * des.domega - e_x * des.dnu


def r_rate(nu: R, omega: R, e_phi: R, des: Point[R], D: R, k_phi: R | float) -> R:
    """ṙ = (ν ν_des cos e_φ + K_φ² ω ω_des) / D, eq. (8), in units of r per second."""
    return (nu * des.nu * ew.cos(e_phi) + k_phi * k_phi * omega * des.omega) / D


def law_line(
    e_x: R, e_y: R, e_phi: R, k_phi: R | float, tau_xy: R | float, tau_phi: R | float
) -> tuple[R, R, R]:
    """(a, b, c) of the control law (14a) a ν + b ω = c; a in m, b in m² , c in m²/s."""
    a = e_x * ew.cos(e_phi) + e_y * ew.sin(e_phi)
    b = k_phi * k_phi * e_phi
    return a, b, -(a * a / tau_xy + b * e_phi / tau_phi)


def limit_line(e_y: R, nu_des: R, omega_des: R, k_phi: R | float) -> tuple[R, R]:
    """(a, b) of the limit law (14b) (ν_des e_y − K_φ² ω_des) ν + K_φ² ν_des ω = 0."""
    k2 = k_phi * k_phi
    return nu_des * e_y - k2 * omega_des, k2 * nu_des


def lyapunov_rate(
    nu: float, omega: float, e_x: float, e_y: float, e_phi: float, k_phi: float
) -> float:
    """V̇ of V = ½ d_q² on the projection: (e_x cos e_φ + e_y sin e_φ) ν + K_φ² e_φ ω, m²/s."""
    a = e_x * math.cos(e_phi) + e_y * math.sin(e_phi)
    return a * nu + k_phi * k_phi * e_phi * omega


def exigency(nu: R, omega: R, b_phi: R | float) -> R:
    """sqrt(ν² + b_φ² ω²), the left side of the motion exigency (5), m/s."""
    return ew.hypot(nu, b_phi * omega)


def circle_cut(a: R, b: R, c: R, radius: R | float) -> tuple[R, R, R, R, Truth]:
    """Where a p_1 + b p_2 = c meets the circle |p| = radius: (p0_1, p0_2, t, ‖(a, b)‖, hit).

    p0 is the foot of the line and t the half chord, so the points are p0 ± t T with
    T = (−b, a)/‖(a, b)‖; ``hit`` is False where the line misses the circle (or (a, b) = 0),
    and the other values are then meaningless (but finite). Floats or arrays.
    """
    nn = a * a + b * b
    hit = (nn != 0.0) & (c * c <= radius * radius * nn)
    k = c / ew.select(nn != 0.0, nn, 1.0)
    t = ew.sqrt(ew.maximum(radius * radius - c * k, 0.0))
    return k * a, k * b, t, ew.sqrt(nn), hit


def line_circle(
    a: float, b: float, c: float, radius: float
) -> tuple[tuple[float, float, float], float] | None:
    """:func:`circle_cut` for floats: ``((p0_1, p0_2, t), ‖(a, b)‖)``, ``None`` on a miss."""
    x0, y0, t, norm, hit = circle_cut(a, b, c, radius)
    return ((x0, y0, t), norm) if hit else None


def pick_on_circle(
    normal: tuple[R, R, R],
    radius: R | float,
    progress: tuple[R, R],
    previous: tuple[R, R],
    band: float,
) -> tuple[R, R, Truth]:
    """The command p = (ν, b_φ ω) on the circle for the line N·p = c (module docstring).

    Parameters
    ----------
    normal
        (N_1, N_2, c): the line in the (ν, b_φ ω) plane, N ≠ 0.
    radius
        K_mov, m/s.
    progress
        σ M: σ ṙ D = σ M·p is to be made large.
    previous
        The previous command (ν, b_φ ω), for continuity inside the band.
    band
        Relative ambiguity band of σ M·T.

    Returns
    -------
    (p_1, p_2, hit): the point and whether the line met the circle (else steepest descent).
    Floats, or arrays of one value per trial.
    """
    n1, n2, c = normal
    x0, y0, t, norm, hit = circle_cut(n1, n2, c, radius)
    safe = ew.select(norm != 0.0, norm, 1.0)
    tx, ty = -n2 / safe, n1 / safe
    q = progress[0] * tx + progress[1] * ty
    side = previous[0] * tx + previous[1] * ty
    ambiguous = ew.fabs(q) <= band * ew.hypot(progress[0], progress[1])
    q = ew.select(ambiguous & (side != 0.0), side, q)
    sign = ew.select(q < 0.0, -1.0, 1.0)
    p1 = ew.select(hit, x0 + sign * t * tx, -radius * n1 / safe)
    p2 = ew.select(hit, y0 + sign * t * ty, -radius * n2 / safe)
    return p1, p2, hit


# -- the projection ------------------------------------------------------------------------------


def _uniqueness_floor(des: Point[R], k_phi: R | float, settings: SolverSettings) -> R:
    scale = des.nu * des.nu + k_phi * k_phi * des.omega * des.omega
    return settings.d_min_rel * scale + settings.d_min_abs


def project(
    piece: Piece, q: Pose, r_seed: float, k_phi: float, settings: SolverSettings
) -> Projection[float]:
    """Solve the projection (7) g(r) = 0 by Newton's method r ← r + g/D from ``r_seed``.

    Every iterate must have D above the uniqueness floor (else
    :attr:`Status.UNIQUENESS_LOST`). Once a step |g/D| ≤ ``r_tol`` it is still applied and the
    errors are evaluated once more at the final r, so their residual is O(r_tol²) (rounding):
    the direction of (14a) near e_x = e_φ = 0 depends on e_x to that precision.
    """
    proj = newton(piece.point, q, r_seed, k_phi, settings)
    return proj._replace(status=Status(int(proj.status)))


_RUNNING = -1


def newton(
    evaluate: Callable[[R], Point[R]], q: tuple[R, R, R], r_seed: R, k_phi: R | float,
    settings: SolverSettings,
) -> Projection[R]:
    """:func:`project` over floats or arrays (one projection per trial, in lock step).

    ``evaluate`` gives the path at r (:meth:`Piece.point` for a float, a stacked table for
    arrays of r). Returns a :class:`Projection` whose fields are floats or arrays, its
    status an int (or an int array) of :class:`Status`.
    """
    r = r_seed
    converged: Truth = ew.fabs(r_seed) < 0.0  # all False (NaN too), of the shape of r
    status: Code = ew.select_code(converged, _RUNNING, _RUNNING)
    kept: tuple[R, Point[R], R, R, R, R, R, Code] | None = None
    for it in range(1, settings.max_iter + 2):
        des = evaluate(r)
        e_x, e_y, e_phi = path_errors(q[0], q[1], q[2], des)
        g = projection_residual(e_x, e_phi, des.nu, des.omega, k_phi)
        d = projection_slope(e_x, e_y, e_phi, des, k_phi)
        running: Truth = status == _RUNNING  # to numpy's stubs, array == int is untyped
        lost = running & (_uniqueness_floor(des, k_phi, settings) >= d)
        finished = lost | (running & converged)
        fresh: tuple[R, Point[R], R, R, R, R, R, Code] = (r, des, e_x, e_y, e_phi, g, d, it)
        if kept is None:
            kept = fresh
        elif not ew.is_array(running):
            kept = fresh if running else kept
        elif running.all():
            kept = fresh
        else:
            kept = ew.select_fields(running, fresh, kept)
        status = ew.select_code(lost, int(Status.UNIQUENESS_LOST),
                                ew.select_code(finished, int(Status.OK), status))
        going: Truth = status == _RUNNING
        if not ew.any_true(going):
            return Projection(*kept[:7], status, kept[7])
        step: R = g / ew.select(going, d, 1.0)
        converged = ew.select_truth(going, ew.fabs(step) <= settings.r_tol, converged)
        r = ew.select(going, r + step, r)
    assert kept is not None  # the loop ran (max_iter + 1 ≥ 1 times)
    unsettled: Truth = status == _RUNNING
    return Projection(*kept[:7], ew.select_code(unsettled, int(Status.NO_CONVERGENCE), status),
                      kept[7])


def initial_projection(
    piece: Piece,
    q: Pose,
    k_phi: float,
    settings: SolverSettings,
    r_range: tuple[float, float] | None = None,
    per_sample: int = 8,
) -> Projection[float]:
    """The global minimum of d_q over ``r_range`` (default the piece), refined by Newton.

    For the start of a replay and for jumps between pieces (the range may reach into the
    prolongation). A grid of ``per_sample`` points per unit r is searched, then
    :func:`project` refines the best grid point.
    """
    lo, hi = r_range if r_range is not None else (0.0, piece.r_max)
    r = np.linspace(lo, hi, max(int(per_sample * (hi - lo)), 1) + 1)
    p = piece.points(r)
    n = len(r)
    e_x, e_y, e_phi = path_errors(np.full(n, q[0]), np.full(n, q[1]), np.full(n, q[2]), p)
    d2 = distance(e_x, e_y, e_phi, k_phi)
    return project(piece, q, float(r[int(np.argmin(d2))]), k_phi, settings)


def start_r(r: R, status: Code, r_guess: R) -> R:
    """Where a follower starts from a Newton projection seeded at ``r_guess``: its r, or
    ``r_guess`` itself where it failed (the first step's guards then decide)."""
    ok: Truth = status == int(Status.OK)
    return ew.select(ok, r, r_guess)


# -- the law ---------------------------------------------------------------------------------------


def law_normal(
    e_x: R, e_y: R, e_phi: R, des: Point[R], gains: GainsLike[R], settings: SolverSettings
) -> tuple[R, R, R, Code]:
    """The line N·(ν, b_φ ω) = c to intersect: (14a), or (14b) near e_x = e_φ = 0.

    Returns (N_1, N_2, c, law) with ``law`` a :class:`Law` value (int).
    """
    a, b, c = law_line(e_x, e_y, e_phi, gains.k_phi, gains.tau_xy, gains.tau_phi)
    nb = b / gains.b_phi
    strong = a * a + nb * nb >= settings.n_min * settings.n_min
    la, lb = limit_line(e_y, des.nu, des.omega, gains.k_phi)
    return (ew.select(strong, a, la), ew.select(strong, nb, lb / gains.b_phi),
            ew.select(strong, c, 0.0),
            ew.select_code(strong, int(Law.LINE_14A), int(Law.LIMIT_14B)))


def command_values(
    e_x: R, e_y: R, e_phi: R, des: Point[R], gains: GainsLike[R], sigma: int, k_mov: R,
    prev: tuple[R, R], settings: SolverSettings,
) -> tuple[R, R, Code, Code]:
    """:func:`command` over floats or arrays: (ν, ω, law, status) with law, status as ints.

    ``prev`` is the previous command (ν, ω).
    """
    n1, n2, c, law = law_normal(e_x, e_y, e_phi, des, gains, settings)
    b_phi, k_phi = gains.b_phi, gains.k_phi
    hold = k_mov <= 0.0
    fixed = ew.negate(hold) & (n1 == 0.0) & (n2 == 0.0)
    progress = (sigma * des.nu * ew.cos(e_phi), sigma * k_phi * k_phi * des.omega / b_phi)
    nu, w, hit = pick_on_circle((n1, ew.select(fixed, 1.0, n2), c), k_mov, progress,
                                (prev[0], b_phi * prev[1]), settings.choice_band)
    zero = hold | fixed
    law = ew.select_code(zero, int(Law.HOLD), ew.select_code(hit, law, int(Law.DESCENT)))
    status = ew.select_code(fixed, int(Status.FIXED_POINT), int(Status.OK))
    return ew.select(zero, 0.0, nu), ew.select(zero, 0.0, w / b_phi), law, status


def command(
    proj: Projection[float],
    gains: Gains,
    sigma: int,
    k_mov: float,
    prev: ControllerState,
    settings: SolverSettings,
) -> tuple[float, float, Law, Status]:
    """(ν, ω) from the motion exigency (5) ∩ law (14a)/(14b) at a converged projection."""
    nu, omega, law, status = command_values(proj.e_x, proj.e_y, proj.e_phi, proj.des, gains,
                                            sigma, k_mov, (prev.nu, prev.omega), settings)
    return nu, omega, Law(int(law)), Status(int(status))


def step_values(
    proj: Projection[R], gains: GainsLike[R], sigma: int, k_mov: R, prev: tuple[R, R],
    settings: SolverSettings,
) -> StepResult[R]:
    """:func:`control_step` after the projection, over floats or arrays.

    ``proj``: from :func:`newton`. Returns a :class:`StepResult` of floats or arrays (status
    and law as ints): a zero command wherever the projection or the law failed.
    """
    r, des, e_x, e_y, e_phi, _g, d, status, _it = proj
    nu, omega, law, law_status = command_values(e_x, e_y, e_phi, des, gains, sigma, k_mov,
                                                prev, settings)
    projected: Truth = status == int(Status.OK)
    status = ew.select_code(projected, law_status, status)
    ok: Truth = status == int(Status.OK)
    nu, omega = ew.select(ok, nu, 0.0), ew.select(ok, omega, 0.0)
    law = ew.select_code(ok, law, int(Law.HOLD))
    r_dot = ew.select(ok, r_rate(nu, omega, e_phi, des, ew.select(ok, d, 1.0), gains.k_phi), 0.0)
    d_q = distance(e_x, e_y, e_phi, gains.k_phi)
    return StepResult._make((r, r_dot, e_x, e_y, e_phi, d_q, nu, omega, d, status, law, des))


def control_step(
    piece: Piece,
    q: Pose,
    prev: ControllerState,
    dt: float,
    gains: Gains,
    sigma: int,
    k_mov: float,
    settings: SolverSettings | None = None,
) -> StepResult[float]:
    """One step of the path follower: projection (7), law (14) ∩ exigency (5), ṙ (8).

    Parameters
    ----------
    piece
        The path piece being followed.
    q
        The robot pose (X, Y, φ), m, m, rad.
    prev
        The previous step's state; the Newton seed is prev.r + prev.r_dot dt.
    dt
        Time since the previous step, s (0 for the first step).
    gains
        K_φ, b_φ (m), τ_xy, τ_φ (s); ``gains.k_mov`` is not used, ``k_mov`` is.
    sigma
        +1 to follow the piece towards increasing r, −1 towards decreasing r (replay).
    k_mov
        Whole motion of the exigency (5), m/s (ramps near fixed points).
    settings
        Solver settings; defaults when ``None``.

    Returns
    -------
    StepResult
        With ``status`` OK, or the reason for a zero command (uniqueness lost, no
        convergence, fixed point).
    """
    cfg = settings if settings is not None else SolverSettings()
    proj = newton(piece.point, q, prev.r + prev.r_dot * dt, gains.k_phi, cfg)
    result = step_values(proj, gains, sigma, k_mov, (prev.nu, prev.omega), cfg)
    return result._replace(status=Status(int(result.status)), law=Law(int(result.law)))


@dataclass(frozen=True)
class PathFollower:
    """The paper's controller on the :class:`Controller` interface."""

    gains: Gains = field(default_factory=Gains)
    settings: SolverSettings = field(default_factory=SolverSettings)

    def start(
        self, piece: Piece, q: Pose, sigma: int, k_mov: float, r_guess: float | None = None
    ) -> ControllerState:
        """Projection of the start pose: global over the piece, or Newton from ``r_guess``."""
        k_phi = self.gains.k_phi
        if r_guess is None:
            proj = initial_projection(piece, q, k_phi, self.settings)
        else:
            proj = project(piece, q, r_guess, k_phi, self.settings)
        if r_guess is None:
            return ControllerState(proj.r)
        return ControllerState(float(start_r(proj.r, int(proj.status), r_guess)))

    def step(
        self, piece: Piece, q: Pose, prev: ControllerState, dt: float, sigma: int, k_mov: float
    ) -> StepResult[float]:
        """:func:`control_step` with this follower's gains and settings."""
        return control_step(piece, q, prev, dt, self.gains, sigma, k_mov, self.settings)
