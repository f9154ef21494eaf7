"""The recovery's formulas: motion distance, K_mov ramps, jumps, the end and the guards.

Recovery drives a recorded path back to where it began (paper sections 4 and 6, Figs. 5,
10–11): the pieces in reverse order, each followed towards decreasing r (σ = −1). This
module holds its decisions as pure formulas over floats or arrays (one value per trial) and
the reason texts; :mod:`sirius_cli.engine` runs them, for one replay and for a batch alike.

**Motion distance.** K_mov is a speed in the metric of the motion exigency (5),
ν² + b_φ² ω² = K_mov², so "how far to the next fixed point" is measured in the same metric:
m(r) = ∫₀ʳ √(ν_des² + b_φ² ω_des²) dr (metres; a zero-radius turn of angle α counts b_φ α).

**Ramp down.** Within ``ramp_distance`` of the fixed point the whole motion falls with a
constant deceleration, K_mov(m) = √(K_min² + (K_nom² − K_min²) m / ramp_distance), reaching
``k_mov_min`` at the point (the paper: "K_mov is progressively decreased until SIRIUS is
sufficiently near"). **Jump.** Once m ≤ ``jump_distance`` (or r passed the point) and the
measured speed √(ν² + b_φ²ω²) ≤ ``jump_speed``, the projection moves to the next piece (paper
Fig. 5): a Newton search from that piece's end, reaching into its constant-curvature
prolongation when the chair stopped short or overshot. **Ramp up.** After the start and after
each jump, K_mov rises linearly from ``k_mov_min`` to its nominal value in ``ramp_up_time``.
**End.** On the last piece the same condition ends the recovery: the command goes to zero.

**Guards** (the safety supervisor's share that needs the path): the step aborts when an
error leaves its limit (|e_x|, |e_y|, |e_φ| maxima), when d_q reaches 2K_φ (the convergence
ball of Theorem 2), when the projection loses uniqueness or fails to converge, or when the
chair made no progress (1 cm of motion distance) along the piece for ``stall_time`` — a
blocked chair, or a run that will never arrive, must not drive on for ever.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from typing import Protocol

import numpy as np

from sirius_cli import elementwise as ew
from sirius_cli.config import SiriusConfig
from sirius_cli.control import Status, StepResult
from sirius_cli.elementwise import Code, R, R_co, Truth
from sirius_cli.path import FloatArray, Piece
from sirius_cli.records import Event, ReplayState


class TuningLike(Protocol[R_co]):
    """:class:`~sirius_cli.config.RecoveryTuning`'s thresholds: floats, or one per trial."""

    @property
    def ramp_distance(self) -> R_co: ...
    @property
    def k_mov_min(self) -> R_co: ...
    @property
    def jump_distance(self) -> R_co: ...
    @property
    def jump_speed(self) -> R_co: ...
    @property
    def ramp_up_time(self) -> R_co: ...
    @property
    def stall_time(self) -> R_co: ...


class LimitsLike(Protocol[R_co]):
    """The error limits of :class:`~sirius_cli.config.Limits`: floats, or one per trial."""

    @property
    def e_x_max(self) -> R_co: ...
    @property
    def e_y_max(self) -> R_co: ...
    @property
    def e_phi_max(self) -> R_co: ...


SIGMA = -1
"""Recovery follows every piece towards decreasing r."""
PROGRESS = 0.01
"""m of motion distance that counts as progress for the stall guard (``stall_time``)."""


@dataclass(frozen=True)
class StepOutput:
    """What one recovery step asks of the chair and tells the log.

    ``wheel_right``, ``wheel_left``: the wheel speed command, rad/s. ``state``: the logged
    control state (``None`` before the first step). ``done``: recovery has ended (completed
    or aborted); the caller must command zero and stop. ``abort``: the reason, if aborted.
    """

    wheel_right: float
    wheel_left: float
    state: ReplayState | None
    events: tuple[Event, ...] = ()
    done: bool = False
    abort: str | None = None


def motion_distance(
    piece: Piece, b_phi: float, per_sample: int = 8
) -> tuple[FloatArray, FloatArray]:
    """The grid r and m(r) = ∫₀ʳ √(ν² + b_φ²ω²) dr on it, m (trapezoidal, dense grid)."""
    r, p = piece.dense(per_sample)
    speed = np.hypot(p.nu, b_phi * p.omega)
    steps = 0.5 * (speed[1:] + speed[:-1]) * np.diff(r)
    return r, np.concatenate(([0.0], np.cumsum(steps)))


def ramp_down(remaining: R, k_nom: R | float, tuning: TuningLike[R]) -> R:
    """K_mov at ``remaining`` metres (motion distance) before a fixed point, m/s."""
    k_min = ew.minimum(tuning.k_mov_min, k_nom)
    share = ew.minimum(ew.maximum(remaining, 0.0) / tuning.ramp_distance, 1.0)
    return ew.sqrt(k_min * k_min + (k_nom * k_nom - k_min * k_min) * share)


def ramp_up(elapsed: R, k_nom: R | float, tuning: TuningLike[R]) -> R:
    """K_mov ``elapsed`` seconds after a start or a jump, m/s (k_nom at once if no ramp)."""
    k_min = ew.minimum(tuning.k_mov_min, k_nom)
    ramp = tuning.ramp_up_time > 0.0
    share = ew.minimum(ew.maximum(elapsed, 0.0) / ew.select(ramp, tuning.ramp_up_time, 1.0), 1.0)
    ramped: R = k_min + (k_nom - k_min) * share  # numpy's stubs: float | array mixes widen
    return ew.select(ramp, ramped, k_nom)


def k_mov_at(remaining: R, elapsed: R, k_nom: R | float, tuning: TuningLike[R]) -> R:
    """The whole motion of a step: the ramp down before the point and the ramp up after
    the start or jump, whichever is lower, m/s."""
    return ew.minimum(ramp_down(remaining, k_nom, tuning), ramp_up(elapsed, k_nom, tuning))


def remaining_in(r: R, grid: tuple[R, R], metres: tuple[R, R], start_slope: R,
                 end: tuple[R, R]) -> R:
    """Motion distance from r to the piece's start (r = 0), m, from the table interval
    ``grid`` (r's, m's ``metres``) holding r: linear inside, the table's last m at and past
    the end (r, m of ``end``), and extrapolated with ``start_slope`` (m per unit r) before
    the start, so negative past it. Floats or arrays."""
    along: R = metres[0] + (metres[1] - metres[0]) / (grid[1] - grid[0]) * (r - grid[0])
    return ew.select(r <= 0.0, r * start_slope, ew.select(r >= end[0], end[1], along))


def measured_speed(q: tuple[R, R, R], before: tuple[R, R, R], dt: R | float,
                   b_phi: R | float) -> R:
    """√(ν² + b_φ²ω²) of the chair from two odometry poses ``dt`` seconds apart, m/s."""
    ds = ew.hypot(q[0] - before[0], q[1] - before[1])
    return ew.hypot(ds, b_phi * (q[2] - before[2])) / dt


def progress_mark(best: R, since: R, t: R | float, remaining: R) -> tuple[R, R]:
    """The stall guard's record: (nearest remaining distance, time it was reached).

    Updated when the chair got ``PROGRESS`` metres nearer the piece's start (the first call
    too: inf − 1 cm is inf).
    """
    better = remaining <= best - PROGRESS
    return ew.select(better, remaining, best), ew.select(better, t, since)


def breached(e_x: R, e_y: R, e_phi: R, d_q: R, nu: R, omega: R,
             limits: LimitsLike[R], k_phi: R | float) -> Truth:
    """Whether errors or command are unsafe (docs/design.md §8): non-finite, out of a limit, or
    d_q ≥ 2K_φ (the convergence ball of Theorem 2). A bool, or one per trial."""
    finite = (ew.isfinite(e_x) & ew.isfinite(e_y) & ew.isfinite(e_phi) & ew.isfinite(d_q)
              & ew.isfinite(nu) & ew.isfinite(omega))
    inside = ((ew.fabs(e_x) <= limits.e_x_max) & (ew.fabs(e_y) <= limits.e_y_max)
              & (ew.fabs(e_phi) <= limits.e_phi_max) & (d_q < 2.0 * k_phi))
    return ew.negate(finite & inside)


class Verdict(IntEnum):
    """What the supervisor makes of a step (checked in this order)."""

    GO = 0
    """Pass the command on."""
    FAILED = 1
    """The projection failed (uniqueness lost, no convergence): abort."""
    BREACH = 2
    """An error left its limit (:func:`breached`): abort."""
    STALLED = 3
    """No progress for ``stall_time``: abort."""
    OVERSHOT = 4
    """Past the fixed point by more than the e_x limit (motion distance): abort."""
    ARRIVED = 5
    """At the fixed point and slow enough (or a peer reached its end): jump, or end."""
    MISMATCH = 6
    """The wheels do not do what the chair model predicts for the commands: abort."""
    TUBE = 7
    """d_q is beyond the error for which ``sirius check`` found the projection unique where
    it waived a uniqueness bound (a tube: the braking neighbourhood a leg leaves a fixed
    point through, or a stretch inside a piece): abort."""


def end_tolerance(rest_distance: R, speed: R | float, period: R | float) -> R:
    """How short of the end the chair's predicted rest may be when the zero command is sent,
    m: ``rest_distance``, but no more than half the ``speed`` × ``period`` (m/s × s) that
    the next step would still bring it nearer — so the end comes at the step whose
    predicted rest is nearest the start, not at the first within ``rest_distance``."""
    return ew.minimum(rest_distance, 0.5 * speed * period)


def verdict(status: Code, breach: Truth, stalled_for: R, remaining: R, speed: R,
            tuning: TuningLike[R], overshoot: R | float, coast: R | float = 0.0,
            mismatched: Truth = False, within: R | float | None = None,
            outside: Truth = False) -> Code:
    """The :class:`Verdict` (an int, or one per trial) of a step with controller ``status``.

    ``remaining``: motion distance to the piece's start (m, negative past it); ``speed``:
    the measured √(ν² + b_φ²ω²) (m/s); ``overshoot``: how far past the start the chair may
    get (m; the e_x limit), beyond which it is not slowing down to jump and must stop;
    ``coast``: how far the chair still moves after a zero command (m, from the chair model
    beyond the pose ``remaining`` is of), so the chair arrives when it will *come to rest* within
    ``within`` of the point (default ``jump_distance``; the end uses ``rest_distance``);
    ``mismatched``: the wheels left the chair model's prediction (:data:`Verdict.MISMATCH`);
    ``outside``: the step is outside the tube ``check`` certified there (:data:`Verdict.TUBE`).
    A jump and the end alike wait for the chair to be slower than ``jump_speed``
    (docs/design.md §12).
    """
    within = tuning.jump_distance if within is None else within
    failed: Truth = (status != int(Status.OK)) & (status != int(Status.END))
    near = (remaining - coast <= within) & (speed <= tuning.jump_speed)
    ended: Truth = status == int(Status.END)
    arrived = ended | near
    return ew.select_code(failed, int(Verdict.FAILED), ew.select_code(
        breach, int(Verdict.BREACH), ew.select_code(
            outside, int(Verdict.TUBE), ew.select_code(
                mismatched, int(Verdict.MISMATCH), ew.select_code(
                    stalled_for > tuning.stall_time, int(Verdict.STALLED), ew.select_code(
                        remaining < -overshoot, int(Verdict.OVERSHOT),
                        ew.select_code(arrived, int(Verdict.ARRIVED), int(Verdict.GO))))))))


def limit_breach(step: StepResult[float], config: SiriusConfig) -> str | None:
    """Why the errors of ``step`` are unsafe (docs/design.md §8), or ``None``."""
    lim, k_phi = config.limits, config.gains.k_phi
    errors = (step.e_x, step.e_y, step.e_phi, step.d_q, step.nu, step.omega)
    if not breached(*errors, lim, k_phi):
        return None
    if not all(math.isfinite(v) for v in errors):  # NaN passes every comparison below
        return "non-finite errors or command (" + ", ".join(f"{v:g}" for v in errors) + ")"
    for name, value, limit, unit in (
        ("e_x", step.e_x, lim.e_x_max, "m"),
        ("e_y", step.e_y, lim.e_y_max, "m"),
        ("e_phi", step.e_phi, lim.e_phi_max, "rad"),
    ):
        if abs(value) > limit:
            return f"{name} = {value:+.3f} {unit} left its limit ±{limit:g} {unit}"
    return f"d_q = {step.d_q:.3f} m reached 2K_φ = {2.0 * k_phi:g} m"


def stall_reason(piece: int, stalled: float) -> str:
    """The abort reason of the stall guard."""
    return f"no progress along piece {piece} for {stalled:.1f} s (blocked?)"


def tube_reason(piece: int, d_q: float, radius: float) -> str:
    """The abort reason of a chair outside the tube ``check`` certified (d_q, radius in m)."""
    return (f"d_q = {d_q * 100:.1f} cm on piece {piece}: beyond the {radius * 100:.1f} cm "
            "within which sirius check found the path unique there")


def mismatch_reason(wheel: str, measured: float, expected: tuple[float, float],
                    lasted: float) -> str:
    """The abort reason of the model-mismatch guard (speeds in rad/s, ``lasted`` in s)."""
    return (f"the {wheel} wheel turns at {measured:+.2f} rad/s where the chair model expects"
            f" {expected[0]:+.2f} to {expected[1]:+.2f} rad/s, for {lasted:.1f} s (a blocked"
            " wheel, or a [chair] table that is not this chair's)")


def overshoot_reason(piece: int, beyond: float, limit: float) -> str:
    """The abort reason of a chair that drove past its fixed point."""
    return (f"drove {beyond:.3f} m past the fixed point of piece {piece} "
            f"(more than e_x_max = {limit:g} m) without slowing to jump")


def failure_reason(status: Status, r: float, piece: int) -> str:
    """The abort reason of a failed projection."""
    name = status.name.lower().replace("_", " ")
    return f"projection failed ({name}) at r = {r:.3f} on piece {piece}"
