"""Regenerate the two simulation figures of the paper's section 6 as PNG files.

* ``fig6_line.png`` — path following to a line (the X axis) under large initial errors,
  e_y(0) = −0.3 m and e_φ(0) = ±0.5 rad, against Kanayama's trajectory tracking (ref. 4,
  SI gains K_x = 20 1/s, K_y = 6.0 1/m², K_θ = 3.2 1/m; see :mod:`sirius_cli.peers`).
  With e_φ(0) = −0.5 rad (heading away) the follower starts in reverse and r decreases, as
  the paper remarks for its Fig. 6.
* ``fig7_turn.png`` — path following to a zero-radius turn about P_o (two full turns),
  e_x(0) = −0.03 m, e_y(0) = −0.1 m, in the (X, Y, φ) space where the desired path is the
  vertical axis; beside it pure pursuit with and without its rotate-in-place mode.

Settings are the paper's: K_mov = 0.5 m/s, τ_xy = τ_φ = 0.5 s, b_φ = K_φ = 0.25 m; the
loop is integrated by RK2 with the controller evaluated at both stages (the paper's
closed-loop integration), dt = 10 ms, 7 s. The paths are built by the path model from
analytic wheel-angle histories (encoder counts at 10 Hz). The figures' key numbers are
printed.

Run: ``.venv/bin/python benchmarks/paper_figures.py [OUTPUT_DIR]`` (default ``figures/``).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import matplotlib as mpl

mpl.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from sirius_cli.config import Gains, RobotGeometry
from sirius_cli.control import Controller, PathFollower
from sirius_cli.path import Piece, build_path
from sirius_cli.peers import Kanayama, PurePursuit, PursuitParams
from sirius_cli.plant import SimResult, path_errors_along, simulate
from sirius_cli.records import EncoderSample

GEO = RobotGeometry()
GAINS = Gains(k_mov=0.5, tau_xy=0.5, tau_phi=0.5)
DT, T_END = 0.01, 7.0


def piece_from(t: np.ndarray, right: np.ndarray, left: np.ndarray) -> Piece:
    """The single piece of encoder samples θ·c at times t."""
    c = GEO.counts_per_rad
    samples = [EncoderSample(float(tk), round(rk * c), round(lk * c))
               for tk, rk, lk in zip(t, right, left, strict=True)]
    (piece,) = build_path(samples, GEO).pieces
    return piece


def line_piece() -> Piece:
    t = np.arange(0.0, 24.0 + 1e-9, 0.1)
    angle = 0.5 * t / GEO.wheel_radius
    return piece_from(t, angle, angle)


def spin_piece() -> Piece:
    t = np.arange(0.0, 4 * math.pi + 1e-9, 0.1)
    angle = GEO.half_track * t / GEO.wheel_radius
    return piece_from(t, angle, -angle)


def run(controller: Controller, piece: Piece, q0: tuple[float, float, float],
        r0: float | None) -> SimResult:
    return simulate(controller, piece, q0, DT, T_END, k_mov=GAINS.k_mov, r0=r0,
                    closed_loop_rk2=True)


def figure_line(out: Path) -> None:
    """Fig. 6: PF vs Kanayama to the X axis from two large-error starts."""
    piece = line_piece()
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    for col, e_phi0 in enumerate((0.5, -0.5)):
        q0 = (0.0, -0.3, e_phi0)
        pf, tt = run(PathFollower(GAINS), piece, q0, 0.0), run(Kanayama(), piece, q0, 0.0)
        tt_err = path_errors_along(piece, tt.x, tt.y, tt.phi, 0.0, GAINS)
        ax = axes[0, col]
        ax.axhline(0.0, color="0.6", lw=4, alpha=0.4, label="desired line")
        ax.plot(pf.x, pf.y, "C0-", label="path following (PF)")
        ax.plot(tt.x, tt.y, "C3--", label="trajectory tracking (Kanayama)")
        ax.set(title=f"e_y(0) = −0.3 m, e_φ(0) = {e_phi0:+.1f} rad", xlabel="X [m]",
               ylabel="Y [m]")
        ax.legend(loc="lower right", fontsize=8)
        ax = axes[1, col]
        ax.semilogy(pf.t, pf.d_q, "C0-", label="PF d_q")
        ax.semilogy(tt.t, tt_err.d_q, "C3--", label="Kanayama d_q (projection)")
        ax.text(0.03, 0.05, f"PF: max |e_x| = {np.abs(pf.e_x).max():.0e} m (projection (7))",
                transform=ax.transAxes, fontsize=8)
        ax.set(xlabel="t [s]", ylabel="[m]", ylim=(1e-5, 1.0))
        ax.legend(loc="upper right", fontsize=8)
        print(f"fig6 e_phi0={e_phi0:+.1f}: X(7s) PF {pf.x[-1]:.3f} m, Kanayama {tt.x[-1]:.3f} m;"
              f" overshoot PF {pf.y.max() * 100:.2f} cm, Kanayama {tt.y.max() * 100:.2f} cm;"
              f" |e_y(7s)| PF {abs(pf.e_y[-1]) * 1e3:.3f} mm, Kanayama"
              f" {abs(tt.y[-1]) * 1e3:.3f} mm; PF starts with nu={pf.nu[0]:+.3f} m/s,"
              f" r_dot={pf.r_dot[0]:+.2f}/s; max|nu| Kanayama {np.abs(tt.nu).max():.2f} m/s")
    fig.suptitle("PF to a line (X axis) under large initial errors (paper Fig. 6)")
    fig.tight_layout()
    fig.savefig(out / "fig6_line.png", dpi=120)
    plt.close(fig)


def figure_turn(out: Path) -> None:
    """Fig. 7: PF to a zero-radius turn, and pure pursuit with/without rotate-in-place."""
    piece = spin_piece()
    phi0, e_x0, e_y0 = 1.0, -0.03, -0.1
    q0 = (math.cos(phi0) * e_x0 - math.sin(phi0) * e_y0,
          math.sin(phi0) * e_x0 + math.cos(phi0) * e_y0, phi0)
    runs = {
        "path following": (run(PathFollower(GAINS), piece, q0, None), "C0-"),
        "pure pursuit + rotate-in-place": (run(PurePursuit(), piece, q0, None), "C1--"),
        "pure pursuit alone": (run(PurePursuit(PursuitParams(rotate=False)), piece, q0, None),
                               "C3:"),
    }
    fig = plt.figure(figsize=(12, 8))
    ax3 = fig.add_subplot(2, 2, 1, projection="3d")
    ax3.plot([0, 0], [0, 0], [0, piece.end_pose[2]], color="0.6", lw=4, alpha=0.5,
             label="desired (turn about P_o)")
    ax_xy, ax_d, ax_u = (fig.add_subplot(2, 2, k) for k in (2, 3, 4))
    ax_xy.plot(0, 0, "k+", ms=12, label="P_o")
    for name, (res, style) in runs.items():
        err = path_errors_along(piece, res.x, res.y, res.phi, 10.0, GAINS)
        ax3.plot(res.x, res.y, res.phi, style, label=name)
        ax_xy.plot(res.x, res.y, style, label=name)
        ax_d.semilogy(res.t, err.d_q + 1e-12, style, label=name)
        print(f"fig7 {name}: d_q({res.t[-1]:.2f}s) {err.d_q[-1] * 1e3:.3f} mm, "
              f"|P - P_o| {math.hypot(res.x[-1], res.y[-1]) * 1e3:.1f} mm, "
              f"phi swept {np.ptp(res.phi):.2f} rad, final status {res.final.name}")
    pf = runs["path following"][0]
    ax_u.plot(pf.t, pf.nu, "C0-", label="PF ν [m/s]")
    ax_u.plot(pf.t, pf.omega * GAINS.b_phi, "C0--", label="PF b_φ ω [m/s]")
    ax_u.plot(pf.t, np.abs(pf.e_phi) + 0.0, "C2:", label="PF |e_φ| [rad] (≡ 0)")
    ax3.set(xlabel="X [m]", ylabel="Y [m]", zlabel="φ [rad]")
    ax3.legend(fontsize=7, loc="upper left")
    ax_xy.set(xlabel="X [m]", ylabel="Y [m]", aspect="equal", title="projection on XY")
    ax_xy.legend(fontsize=7)
    ax_d.set(xlabel="t [s]", ylabel="d_q to the turn [m]", ylim=(1e-7, 1.0))
    ax_d.legend(fontsize=7)
    ax_u.set(xlabel="t [s]", title="PF inputs split between ν and ω")
    ax_u.legend(fontsize=7)
    fig.suptitle("PF to a zero-radius turn, e_x(0) = −0.03 m, e_y(0) = −0.1 m (paper Fig. 7)")
    fig.tight_layout()
    fig.savefig(out / "fig7_turn.png", dpi=120)
    plt.close(fig)


def main(argv: list[str]) -> None:
    out = Path(argv[0]) if argv else Path("figures")
    out.mkdir(parents=True, exist_ok=True)
    figure_line(out)
    figure_turn(out)
    print(f"wrote {out / 'fig6_line.png'} and {out / 'fig7_turn.png'}")


if __name__ == "__main__":
    main(sys.argv[1:])
