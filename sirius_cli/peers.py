"""Two peer controllers on the path follower's interface, for comparison (issue 6).

**Kanayama's trajectory tracking** (the paper's ref. 4). A reference robot moves along the
piece with the motion exigency applied to *its* inputs, ṙ_ref = σ K_mov / sqrt(ν_des² +
b_φ² ω_des²) (K_mov m/s on a line, K_mov/b_φ rad/s on a zero-radius turn), so
v_r = ν_des ṙ_ref, ω_r = ω_des ṙ_ref. Its errors are in the *robot* frame::

    x_e =  cos φ (x_r − x) + sin φ (y_r − y),   y_e = −sin φ (x_r − x) + cos φ (y_r − y),
    θ_e = φ_r − φ,
    v = v_r cos θ_e + K_x x_e,                  ω = ω_r + v_r (K_y y_e + K_θ sin θ_e).

Units: ω must be rad/s, so K_y is 1/m² and K_θ 1/m. The paper quotes K_x = 20 s⁻¹,
K_y = 6.0 cm⁻¹, K_θ = 3.2 cm⁻¹, which cannot be dimensionally right; read in SI,
K_y = 6.0 m⁻², K_θ = 3.2 m⁻¹, the law linearised on a line at v_r = 0.5 m/s is
ë_y + v_r K_θ ė_y + v_r² K_y e_y = 0: ω_n = 1.22 rad/s, ζ = 0.65, against the path
follower's ω_n = K_mov/K_φ = 2 rad/s, ζ = 1/(2 τ ω_n) = 0.5 — "similar for small errors", as
the paper says. (Read literally in cm, K_y = 6 cm⁻² = 6·10⁴ m⁻² gives ω_n ≈ 120 rad/s, which
no 100 Hz loop or wheelchair could follow.) These SI values are the defaults.

**Pure pursuit with rotate-in-place**, after Nav2's Regulated Pure Pursuit and its rotation
shim: the carrot is the first path point at least ``lookahead`` from the robot beyond the
nearest point (the path end when there is none); in the robot frame (x_c, y_c) the curvature
is κ = 2 y_c / (x_c² + y_c²); the robot rotates in place at ``rotate_speed`` while the angle to
the carrot exceeds ``rotate_min_angle`` (0.785 rad), and at the end it rotates to the final
heading once within ``goal_tolerance``. The linear speed is regulated onto the same ellipse
(5) as the path follower, v = K_mov / sqrt(1 + b_φ² κ²), ω = v κ. Driving backwards
(σ ν_des < 0, as in replay) uses the reversed heading, as Nav2's ``allow_reversing``. Without
rotate-in-place ω = v κ vanishes with v: pure pursuit alone cannot turn on the spot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sirius_cli.control import (
    ControllerState,
    Law,
    Pose,
    SolverSettings,
    Status,
    StepResult,
    distance,
    exigency,
    initial_projection,
    path_errors,
)
from sirius_cli.kinematics import wrap_angle
from sirius_cli.path import PathPoint, Piece


def robot_frame_errors(q: Pose, ref: PathPoint) -> tuple[float, float, float]:
    """Kanayama's (x_e, y_e, θ_e): the reference pose seen from the robot, m, m, rad."""
    x, y, phi = q
    c, s = math.cos(phi), math.sin(phi)
    dx, dy = ref.x - x, ref.y - y
    return c * dx + s * dy, c * dy - s * dx, wrap_angle(ref.phi - phi)


def kanayama_law(
    v_r: float, w_r: float, errors: tuple[float, float, float], gains: KanayamaGains
) -> tuple[float, float]:
    """(v, ω) of Kanayama's tracking law, m/s and rad/s."""
    x_e, y_e, th_e = errors
    v = v_r * math.cos(th_e) + gains.k_x * x_e
    w = w_r + v_r * (gains.k_y * y_e + gains.k_theta * math.sin(th_e))
    return v, w


def reference_rate(des: PathPoint, sigma: int, k_mov: float, b_phi: float) -> float:
    """ṙ_ref = σ K_mov / sqrt(ν_des² + b_φ² ω_des²): the reference on the exigency (5)."""
    scale = exigency(des.nu, des.omega, b_phi)
    return sigma * k_mov / scale if scale > 0.0 else 0.0


def onto_ellipse(v: float, w: float, k_mov: float, b_phi: float) -> tuple[float, float]:
    """(v, ω) scaled down, if needed, to lie inside the ellipse (5) of radius K_mov."""
    size = exigency(v, w, b_phi)
    if size <= k_mov or size == 0.0:
        return v, w
    return v * k_mov / size, w * k_mov / size


@dataclass(frozen=True)
class KanayamaGains:
    """Kanayama's gains in SI (see the module docstring) and the reference's exigency.

    Attributes
    ----------
    k_x
        1/s.
    k_y
        1/m².
    k_theta
        1/m.
    b_phi
        m: the ellipse (5) the reference moves on (and the optional saturation).
    k_phi
        m: K_φ of the reported d_q (6) only.
    saturate
        Scale commands onto the ellipse (5) when they leave it; the paper's comparison does
        not (False).
    """

    k_x: float = 20.0
    k_y: float = 6.0
    k_theta: float = 3.2
    b_phi: float = 0.25
    k_phi: float = 0.25
    saturate: bool = False


@dataclass(frozen=True)
class Kanayama:
    """Kanayama's trajectory tracking with a reference moving at K_mov along the piece."""

    gains: KanayamaGains = field(default_factory=KanayamaGains)

    def start(
        self, piece: Piece, q: Pose, sigma: int, k_mov: float, r_guess: float | None = None
    ) -> ControllerState:
        """The reference starts at ``r_guess``, else at the projection (7) of ``q``."""
        if r_guess is not None:
            return ControllerState(r_guess)
        proj = initial_projection(piece, q, self.gains.k_phi, SolverSettings())
        return ControllerState(proj.r)

    def _advance(self, piece: Piece, r: float, dt: float, sigma: int, k_mov: float) -> float:
        """The reference parameter after dt (midpoint rule)."""
        b_phi = self.gains.b_phi
        half = r + 0.5 * dt * reference_rate(piece.point(r), sigma, k_mov, b_phi)
        return r + dt * reference_rate(piece.point(half), sigma, k_mov, b_phi)

    def step(
        self, piece: Piece, q: Pose, prev: ControllerState, dt: float, sigma: int, k_mov: float
    ) -> StepResult[float]:
        """Advance the reference by dt and apply the tracking law at pose q."""
        gains = self.gains
        r = self._advance(piece, prev.r, dt, sigma, k_mov) if dt > 0.0 else prev.r
        des = piece.point(r)
        rate = reference_rate(des, sigma, k_mov, gains.b_phi)
        v, w = kanayama_law(des.nu * rate, des.omega * rate, robot_frame_errors(q, des), gains)
        if gains.saturate:
            v, w = onto_ellipse(v, w, k_mov, gains.b_phi)
        e_x, e_y, e_phi = path_errors(q[0], q[1], q[2], des)
        d_q = distance(e_x, e_y, e_phi, gains.k_phi)
        return StepResult(r, rate, e_x, e_y, e_phi, d_q, v, w, math.nan, Status.OK, Law.TRACK,
                          des)


@dataclass(frozen=True)
class PursuitParams:
    """Pure pursuit with rotate-in-place, Nav2 RPP names and defaults where they apply.

    Attributes
    ----------
    lookahead
        Lookahead distance L, m (Nav2 ``lookahead_dist`` 0.6).
    rotate
        Rotate in place (Nav2 ``use_rotate_to_heading`` / rotation shim); False is plain pure
        pursuit.
    rotate_min_angle
        Rotate in place while |angle to the carrot| exceeds this, rad (0.785).
    rotate_speed
        Angular speed of the rotation, rad/s (1.8), capped at K_mov/b_φ.
    goal_tolerance
        Within this distance of the path end, rotate to its heading, m (tighter than Nav2's
        0.25 m: a wheelchair in a bathroom).
    yaw_tolerance
        Final heading tolerance, rad.
    b_phi
        m: the ellipse (5) that regulates the linear speed.
    k_phi
        m: K_φ of the reported d_q (6) only.
    window
        How far (units of r) beyond the last nearest point to search for the next one.
    resolution
        Grid step of the nearest-point and carrot searches, units of r.
    """

    lookahead: float = 0.6
    rotate: bool = True
    rotate_min_angle: float = 0.785
    rotate_speed: float = 1.8
    goal_tolerance: float = 0.05
    yaw_tolerance: float = 0.05
    b_phi: float = 0.25
    k_phi: float = 0.25
    window: float = 2.0
    resolution: float = 0.05


def _end(piece: Piece, sigma: int) -> float:
    return piece.r_max if sigma > 0 else 0.0


def nearest_xy(piece: Piece, x: float, y: float, r_from: float, r_to: float, step: float) -> float:
    """The r in [r_from, r_to] (either order) nearest to (x, y) in the plane, on a grid."""
    n = max(int(abs(r_to - r_from) / step), 1) + 1
    r = np.linspace(r_from, r_to, n)
    p = piece.points(r)
    return float(r[int(np.argmin((p.x - x) ** 2 + (p.y - y) ** 2))])


def carrot(piece: Piece, q: Pose, r_near: float, sigma: int, params: PursuitParams) -> float:
    """The first r beyond ``r_near`` (direction σ) at distance ≥ L from q; else the end."""
    end, step = _end(piece, sigma), params.resolution * sigma
    lo = r_near
    while sigma * (end - lo) > 0.0:
        hi = end if sigma * (end - lo) < 64 * abs(step) else lo + 64 * step
        r = np.linspace(lo, hi, max(round(abs(hi - lo) / abs(step)), 1) + 1)
        p = piece.points(r)
        dist = np.hypot(p.x - q[0], p.y - q[1])
        beyond = np.nonzero(dist >= params.lookahead)[0]
        if beyond.size:
            k = int(beyond[0])
            if k == 0:
                return float(r[0])
            f = (params.lookahead - dist[k - 1]) / (dist[k] - dist[k - 1])
            return float(r[k - 1] + f * (r[k] - r[k - 1]))
        lo = hi
    return end


@dataclass(frozen=True)
class PurePursuit:
    """Pure pursuit (curvature 2y/L²) with Nav2-style rotate-in-place."""

    params: PursuitParams = field(default_factory=PursuitParams)

    def start(
        self, piece: Piece, q: Pose, sigma: int, k_mov: float, r_guess: float | None = None
    ) -> ControllerState:
        """Nearest path point in the plane: global over the piece unless ``r_guess``."""
        if r_guess is not None:
            return ControllerState(r_guess)
        return ControllerState(nearest_xy(piece, q[0], q[1], 0.0, piece.r_max, 0.25))

    def _rotation(self, angle: float, k_mov: float) -> tuple[float, float, Law]:
        speed = min(self.params.rotate_speed, k_mov / self.params.b_phi)
        return 0.0, math.copysign(speed, angle), Law.ROTATE

    def _pursue(
        self, q: Pose, target: PathPoint, direction: float, k_mov: float
    ) -> tuple[float, float, Law]:
        x_c, y_c, _ = robot_frame_errors(q, target)
        angle = math.atan2(y_c, x_c)
        if direction < 0.0:
            angle = wrap_angle(angle + math.pi)
        if self.params.rotate and abs(angle) > self.params.rotate_min_angle:
            return self._rotation(angle, k_mov)
        kappa = 2.0 * y_c / max(x_c * x_c + y_c * y_c, 1e-12)
        v = direction * k_mov / math.hypot(1.0, self.params.b_phi * kappa)
        return v, v * kappa, Law.TRACK

    def _at_goal(self, q: Pose, goal: PathPoint, k_mov: float) -> tuple[float, float, Law] | None:
        """Final rotation (or stop) when within the goal tolerance of the path end."""
        params = self.params
        if math.hypot(goal.x - q[0], goal.y - q[1]) > params.goal_tolerance:
            return None
        heading = wrap_angle(goal.phi - q[2])
        if abs(heading) <= params.yaw_tolerance:
            return 0.0, 0.0, Law.HOLD
        return self._rotation(heading, k_mov) if params.rotate else None

    def step(
        self, piece: Piece, q: Pose, prev: ControllerState, dt: float, sigma: int, k_mov: float
    ) -> StepResult[float]:
        """Nearest point, carrot, then rotate, pursue or finish."""
        params = self.params
        r_near = nearest_xy(piece, q[0], q[1], prev.r,
                            float(np.clip(prev.r + sigma * params.window, 0.0, piece.r_max)),
                            params.resolution)
        near = piece.point(r_near)
        r_end, r_c = _end(piece, sigma), carrot(piece, q, r_near, sigma, params)
        goal = self._at_goal(q, piece.point(r_end), k_mov) if r_c == r_end else None
        if goal is None:
            direction = -1.0 if sigma * near.nu < 0.0 else 1.0
            goal = self._pursue(q, piece.point(r_c), direction, k_mov)
        nu, omega, law = goal
        status = Status.END if law is Law.HOLD else Status.OK
        e_x, e_y, e_phi = path_errors(q[0], q[1], q[2], near)
        d_q = distance(e_x, e_y, e_phi, params.k_phi)
        r_dot = (r_near - prev.r) / dt if dt > 0.0 else 0.0
        return StepResult(r_near, r_dot, e_x, e_y, e_phi, d_q, nu, omega, math.nan, status,
                          law, near)
