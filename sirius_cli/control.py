"""The paper's path follower (sections 3–5, DESIGN §6): projection, ṙ, motion exigency ∩ law.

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
from dataclasses import dataclass, field
from enum import IntEnum
from typing import NamedTuple, Protocol

import numpy as np

from sirius_cli.config import Gains, RobotGeometry
from sirius_cli.kinematics import wheel_speeds, wrap_angle
from sirius_cli.path import PathPoint, Piece

Pose = tuple[float, float, float]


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


class Projection(NamedTuple):
    """The projection (7) of a pose on a piece: r, q_des(r), the errors, g, D and status."""

    r: float
    des: PathPoint
    e_x: float
    e_y: float
    e_phi: float
    g: float
    D: float
    status: Status
    iterations: int


class StepResult(NamedTuple):
    """One controller step: where on the path, the errors, the command and its status.

    Errors in m, m, rad; ``d_q`` eq. (6) in m; ``nu, omega`` the command (m/s, rad/s);
    ``r_dot`` from (8) with that command; ``D`` the denominator of (8) (NaN for peers that do
    not project); ``des`` the path point q_des(r), u_des(r).
    """

    r: float
    r_dot: float
    e_x: float
    e_y: float
    e_phi: float
    d_q: float
    nu: float
    omega: float
    D: float
    status: Status
    law: Law
    des: PathPoint

    @property
    def ok(self) -> bool:
        """Whether the step succeeded (its command is usable)."""
        return self.status is Status.OK

    @property
    def state(self) -> ControllerState:
        """The state to pass to the next step."""
        return ControllerState(self.r, self.r_dot, self.nu, self.omega)

    def wheels(self, geometry: RobotGeometry) -> tuple[float, float]:
        """The command as wheel angular speeds (θ̇_R, θ̇_L), rad/s: θ̇ = (ν ± d ω)/R."""
        return wheel_speeds(self.nu, self.omega, geometry.wheel_radius, geometry.half_track)


class Controller(Protocol):
    """The interface shared by the path follower and its peers (:mod:`sirius_cli.peers`)."""

    def start(
        self, piece: Piece, q: Pose, sigma: int, k_mov: float, r_guess: float | None = None
    ) -> ControllerState:
        """The state before the first step for a robot at ``q``."""
        ...

    def step(
        self, piece: Piece, q: Pose, prev: ControllerState, dt: float, sigma: int, k_mov: float
    ) -> StepResult:
        """One control step at pose ``q``, ``dt`` seconds after the step that gave ``prev``."""
        ...


# -- pure formulas over floats ------------------------------------------------------------------


def path_errors(x: float, y: float, phi: float, des: PathPoint) -> tuple[float, float, float]:
    """e = R(φ_des)(q − q_des) (paper section 2), e_φ wrapped to (−π, π]; m, m, rad."""
    c, s = math.cos(des.phi), math.sin(des.phi)
    dx, dy = x - des.x, y - des.y
    return c * dx + s * dy, c * dy - s * dx, wrap_angle(phi - des.phi)


def distance(e_x: float, e_y: float, e_phi: float, k_phi: float) -> float:
    """d_q = sqrt(e_x² + e_y² + K_φ² e_φ²), eq. (6), m."""
    return math.sqrt(e_x * e_x + e_y * e_y + k_phi * k_phi * e_phi * e_phi)


def projection_residual(
    e_x: float, e_phi: float, nu_des: float, omega_des: float, k_phi: float
) -> float:
    """g = e_x ν_des + K_φ² e_φ ω_des: zero on the projection (7); g = −∂(½ d_q²)/∂r."""
    return e_x * nu_des + k_phi * k_phi * e_phi * omega_des


def projection_slope(e_x: float, e_y: float, e_phi: float, des: PathPoint, k_phi: float) -> float:
    """D = −dg/dr, the denominator of (8): ν² − ω ν e_y + K_φ²ω² − K_φ² e_φ ω' − e_x ν'."""
    k2 = k_phi * k_phi
    nu, om = des.nu, des.omega
    return nu * nu - om * nu * e_y + k2 * om * om - k2 * e_phi * des.domega - e_x * des.dnu


def r_rate(nu: float, omega: float, e_phi: float, des: PathPoint, D: float, k_phi: float) -> float:
    """ṙ = (ν ν_des cos e_φ + K_φ² ω ω_des) / D, eq. (8), in units of r per second."""
    return (nu * des.nu * math.cos(e_phi) + k_phi * k_phi * omega * des.omega) / D


def law_line(
    e_x: float, e_y: float, e_phi: float, k_phi: float, tau_xy: float, tau_phi: float
) -> tuple[float, float, float]:
    """(a, b, c) of the control law (14a) a ν + b ω = c; a in m, b in m² , c in m²/s."""
    a = e_x * math.cos(e_phi) + e_y * math.sin(e_phi)
    b = k_phi * k_phi * e_phi
    return a, b, -(a * a / tau_xy + b * e_phi / tau_phi)


def limit_line(e_y: float, nu_des: float, omega_des: float, k_phi: float) -> tuple[float, float]:
    """(a, b) of the limit law (14b) (ν_des e_y − K_φ² ω_des) ν + K_φ² ν_des ω = 0."""
    k2 = k_phi * k_phi
    return nu_des * e_y - k2 * omega_des, k2 * nu_des


def lyapunov_rate(
    nu: float, omega: float, e_x: float, e_y: float, e_phi: float, k_phi: float
) -> float:
    """V̇ of V = ½ d_q² on the projection: (e_x cos e_φ + e_y sin e_φ) ν + K_φ² e_φ ω, m²/s."""
    a = e_x * math.cos(e_phi) + e_y * math.sin(e_phi)
    return a * nu + k_phi * k_phi * e_phi * omega


def exigency(nu: float, omega: float, b_phi: float) -> float:
    """sqrt(ν² + b_φ² ω²), the left side of the motion exigency (5), m/s."""
    return math.hypot(nu, b_phi * omega)


def line_circle(
    a: float, b: float, c: float, radius: float
) -> tuple[tuple[float, float, float], float] | None:
    """Intersections of a p_1 + b p_2 = c with the circle |p| = radius.

    Returns ``((p0_1, p0_2, t), …)``: the foot p0 of the line and the half chord t, so the
    points are p0 ± t T with T = (−b, a)/‖(a, b)‖; the second item is ‖(a, b)‖. ``None``
    when the line misses the circle (or (a, b) = 0).
    """
    nn = a * a + b * b
    if nn == 0.0 or c * c > radius * radius * nn:
        return None
    k = c / nn
    return (k * a, k * b, math.sqrt(max(radius * radius - c * k, 0.0))), math.sqrt(nn)


def pick_on_circle(
    normal: tuple[float, float, float],
    radius: float,
    progress: tuple[float, float],
    previous: tuple[float, float],
    band: float,
) -> tuple[float, float, bool]:
    """The command p = (ν, b_φ ω) on the circle for the line N·p = c (module docstring).

    Parameters
    ----------
    normal
        (N_1, N_2, c): the line in the (ν, b_φ ω) plane.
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
    """
    n1, n2, c = normal
    cut = line_circle(n1, n2, c, radius)
    if cut is None:
        norm = math.hypot(n1, n2)
        return -radius * n1 / norm, -radius * n2 / norm, False
    (x0, y0, t), norm = cut
    tx, ty = -n2 / norm, n1 / norm
    q = progress[0] * tx + progress[1] * ty
    if abs(q) <= band * math.hypot(*progress):
        side = previous[0] * tx + previous[1] * ty
        q = side if side != 0.0 else q
    sign = -1.0 if q < 0.0 else 1.0
    return x0 + sign * t * tx, y0 + sign * t * ty, True


# -- the projection ------------------------------------------------------------------------------


def _uniqueness_floor(des: PathPoint, k_phi: float, settings: SolverSettings) -> float:
    scale = des.nu * des.nu + k_phi * k_phi * des.omega * des.omega
    return settings.d_min_rel * scale + settings.d_min_abs


def project(
    piece: Piece, q: Pose, r_seed: float, k_phi: float, settings: SolverSettings
) -> Projection:
    """Solve the projection (7) g(r) = 0 by Newton's method r ← r + g/D from ``r_seed``.

    Every iterate must have D above the uniqueness floor (else
    :attr:`Status.UNIQUENESS_LOST`). Once a step |g/D| ≤ ``r_tol`` it is still applied and the
    errors are evaluated once more at the final r, so their residual is O(r_tol²) (rounding):
    the direction of (14a) near e_x = e_φ = 0 depends on e_x to that precision.
    """
    r, converged = r_seed, False
    for it in range(1, settings.max_iter + 2):
        proj = _evaluate(piece, q, r, k_phi, it)
        floor = _uniqueness_floor(proj.des, k_phi, settings)
        if floor >= proj.D:  # D at or below the floor: uniqueness lost
            return proj._replace(status=Status.UNIQUENESS_LOST)
        if converged:
            return proj
        step = proj.g / proj.D
        converged = abs(step) <= settings.r_tol
        r += step
    return proj._replace(status=Status.NO_CONVERGENCE)


def _evaluate(piece: Piece, q: Pose, r: float, k_phi: float, iterations: int) -> Projection:
    """Errors, g and D of pose q against the piece at r (status OK)."""
    des = piece.point(r)
    e_x, e_y, e_phi = path_errors(q[0], q[1], q[2], des)
    g = projection_residual(e_x, e_phi, des.nu, des.omega, k_phi)
    d = projection_slope(e_x, e_y, e_phi, des, k_phi)
    return Projection(r, des, e_x, e_y, e_phi, g, d, Status.OK, iterations)


def initial_projection(
    piece: Piece,
    q: Pose,
    k_phi: float,
    settings: SolverSettings,
    r_range: tuple[float, float] | None = None,
    per_sample: int = 8,
) -> Projection:
    """The global minimum of d_q over ``r_range`` (default the piece), refined by Newton.

    For the start of a replay and for jumps between pieces (the range may reach into the
    prolongation). A grid of ``per_sample`` points per unit r is searched, then
    :func:`project` refines the best grid point.
    """
    lo, hi = r_range if r_range is not None else (0.0, piece.r_max)
    r = np.linspace(lo, hi, max(int(per_sample * (hi - lo)), 1) + 1)
    p = piece.points(r)
    x, y, phi = q
    c, s = np.cos(p.phi), np.sin(p.phi)
    dx, dy = x - p.x, y - p.y
    e_phi = np.remainder(phi - p.phi + math.pi, 2.0 * math.pi) - math.pi
    d2 = (c * dx + s * dy) ** 2 + (c * dy - s * dx) ** 2 + (k_phi * e_phi) ** 2
    return project(piece, q, float(r[int(np.argmin(d2))]), k_phi, settings)


# -- the law ---------------------------------------------------------------------------------------


def _zero_command(proj: Projection, status: Status, k_phi: float) -> StepResult:
    d_q = distance(proj.e_x, proj.e_y, proj.e_phi, k_phi)
    return StepResult(proj.r, 0.0, proj.e_x, proj.e_y, proj.e_phi, d_q, 0.0, 0.0, proj.D,
                      status, Law.HOLD, proj.des)


def _law_normal(
    proj: Projection, gains: Gains, settings: SolverSettings
) -> tuple[float, float, float, Law]:
    """The line N·(ν, b_φ ω) = c to intersect: (14a), or (14b) near e_x = e_φ = 0."""
    a, b, c = law_line(proj.e_x, proj.e_y, proj.e_phi, gains.k_phi, gains.tau_xy, gains.tau_phi)
    nb = b / gains.b_phi
    if a * a + nb * nb >= settings.n_min * settings.n_min:
        return a, nb, c, Law.LINE_14A
    a, b = limit_line(proj.e_y, proj.des.nu, proj.des.omega, gains.k_phi)
    return a, b / gains.b_phi, 0.0, Law.LIMIT_14B


def command(
    proj: Projection,
    gains: Gains,
    sigma: int,
    k_mov: float,
    prev: ControllerState,
    settings: SolverSettings,
) -> tuple[float, float, Law, Status]:
    """(ν, ω) from the motion exigency (5) ∩ law (14a)/(14b) at a converged projection."""
    if k_mov <= 0.0:
        return 0.0, 0.0, Law.HOLD, Status.OK
    n1, n2, c, law = _law_normal(proj, gains, settings)
    if n1 == 0.0 and n2 == 0.0:
        return 0.0, 0.0, Law.HOLD, Status.FIXED_POINT
    b_phi, des = gains.b_phi, proj.des
    progress = (sigma * des.nu * math.cos(proj.e_phi),
                sigma * gains.k_phi * gains.k_phi * des.omega / b_phi)
    nu, w, hit = pick_on_circle((n1, n2, c), k_mov, progress, (prev.nu, b_phi * prev.omega),
                                settings.choice_band)
    return nu, w / b_phi, law if hit else Law.DESCENT, Status.OK


def control_step(
    piece: Piece,
    q: Pose,
    prev: ControllerState,
    dt: float,
    gains: Gains,
    sigma: int,
    k_mov: float,
    settings: SolverSettings | None = None,
) -> StepResult:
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
    proj = project(piece, q, prev.r + prev.r_dot * dt, gains.k_phi, cfg)
    if proj.status is not Status.OK:
        return _zero_command(proj, proj.status, gains.k_phi)
    nu, omega, law, status = command(proj, gains, sigma, k_mov, prev, cfg)
    if status is not Status.OK:
        return _zero_command(proj, status, gains.k_phi)
    r_dot = r_rate(nu, omega, proj.e_phi, proj.des, proj.D, gains.k_phi)
    d_q = distance(proj.e_x, proj.e_y, proj.e_phi, gains.k_phi)
    return StepResult(proj.r, r_dot, proj.e_x, proj.e_y, proj.e_phi, d_q, nu, omega, proj.D,
                      Status.OK, law, proj.des)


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
        if proj.status is not Status.OK:
            return ControllerState(proj.r if r_guess is None else r_guess)
        return ControllerState(proj.r)

    def step(
        self, piece: Piece, q: Pose, prev: ControllerState, dt: float, sigma: int, k_mov: float
    ) -> StepResult:
        """:func:`control_step` with this follower's gains and settings."""
        return control_step(piece, q, prev, dt, self.gains, sigma, k_mov, self.settings)
