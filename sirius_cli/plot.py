"""Figures and tables of run logs and recordings (paper section 6, Figs. 6–11; docs/design.md §2).

Pure figure building: every function takes data read by :mod:`sirius_cli.logs` (and, for
paths, the model of :mod:`sirius_cli.path` and the report of :mod:`sirius_cli.bound`) and
returns a :class:`matplotlib.figure.Figure` made with the object-oriented API on an Agg
canvas — no pyplot, no global state, nothing shown. The only file I/O is :func:`save` and
:func:`save_table`, which write byte-identical files for identical input (no dates, no
software versions, a fixed SVG hash salt, a fixed dpi).

Figures
    :func:`error_figure` — e_x, e_y (cm) and e_φ (°) against time, with the error limits,
    pieces shaded, jumps and aborts marked; K_mov (m/s) below (Figs. 8 and 10).
    :func:`xy_figure` — the recorded path, the replay's odometry and the simulated chair's
    true pose, with start, end and singular points, equal axis scales (Figs. 9 and 11).
    :func:`inputs_figure` — ν, ω commanded and the wheel speeds.
    :func:`path_figure` — a recording: its pieces, singular points and check violations.

Tables
    :func:`trace_table` (run log) and :func:`sample_table` (recording): SI values exactly as
    in the file, column names carrying the unit (``e_y_m``, ``omega_rad_per_s``).
"""

from __future__ import annotations

import functools
import io
import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final, ParamSpec, cast

import matplotlib as mpl
import matplotlib.style
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.transforms import blended_transform_factory
from numpy.typing import NDArray

from sirius_cli.bound import (
    KIND_CURVATURE_JUMP,
    KIND_FIXED_POINT,
    KIND_NEAR_STOP,
    KIND_STANDSTILL,
    KIND_STOP,
    CheckReport,
    SingularPoint,
)
from sirius_cli.errors import BadInputError
from sirius_cli.logs import Recording, RunLog
from sirius_cli.outputs import write_bytes
from sirius_cli.path import PathModel, Piece
from sirius_cli.records import Event, ReplayState

FloatArray = NDArray[np.float64]
_P = ParamSpec("_P")

FIGURE_FORMATS: Final = ("png", "svg", "pdf")
"""Formats :func:`save` writes."""

PIECE_COLOURS: Final = (
    "#66c2a5", "#fc8d62", "#8da0cb", "#e78ac3", "#a6d854", "#ffd92f", "#e5c494", "#b3b3b3",
)
"""Piece colours (ColorBrewer Set2), cycled; the same in the time and XY figures."""

ODOMETRY_COLOUR: Final = "black"
TRUTH_COLOUR: Final = "#1f77b4"
ABORT_COLOUR: Final = "#d62728"
JUMP_COLOUR: Final = "#555555"
VIOLATION_COLOUR: Final = "#d62728"
MIN_TIME_SPAN: Final = 1.0
"""Shortest time axis, s (a run log of one step still gets a readable axis)."""
SPOT_TURN_LENGTH: Final = 0.01
"""A piece shorter than this (m) is drawn as a turn on the spot (a ring)."""

_SINGULAR_STYLE: Final = {
    KIND_STOP: ("o", "stop (labelled)"),
    KIND_STANDSTILL: ("s", "standstill (unlabelled)"),
    KIND_NEAR_STOP: ("v", "near stop (unlabelled)"),
    KIND_FIXED_POINT: ("D", "fixed point inside a piece"),
    KIND_CURVATURE_JUMP: ("X", "curvature jump"),
}
"""Marker and legend text of each singular-point kind (bound.KIND_*)."""

_METADATA: Final = {
    "png": {"Software": None},
    "svg": {"Creator": None, "Date": None, "Format": None, "Type": None},
    "pdf": {"Creator": None, "Producer": None, "CreationDate": None, "ModDate": None},
}
"""savefig metadata per format: drop every date and software version."""

@dataclass(frozen=True)
class PlotStyle:
    """Size and resolution of the figures.

    Attributes
    ----------
    width, height
        Figure size, inches.
    dpi
        Dots per inch of raster output (PNG pixels = inches × dpi); fixed, never the screen's.
    shade_alpha
        Opacity of the piece shading behind the time traces.
    label_fraction
        A shaded piece is named above the axes when it spans at least this fraction of the
        time axis.
    long_labels
        Up to this many piece names read "piece N"; more read "N" under an axis title.
    """

    width: float = 9.0
    height: float = 7.5
    dpi: int = 110
    shade_alpha: float = 0.22
    label_fraction: float = 0.03
    long_labels: int = 8


@dataclass(frozen=True)
class Table:
    """Named columns of equal length; ``columns[i]`` names ``values[i]``."""

    columns: tuple[str, ...]
    values: tuple[Sequence[float | int | bool | None], ...]

    def column(self, name: str) -> Sequence[float | int | bool | None]:
        """The values of column ``name``."""
        return self.values[self.columns.index(name)]


# -- small pure helpers -----------------------------------------------------------------------


def piece_colour(index: int) -> str:
    """Colour of piece ``index`` (cycled)."""
    return PIECE_COLOURS[index % len(PIECE_COLOURS)]


def state_array(states: Sequence[ReplayState], name: str) -> FloatArray:
    """One ReplayState field over the run, as floats."""
    return np.array([getattr(s, name) for s in states], dtype=np.float64)


def piece_spans(states: Sequence[ReplayState]) -> list[tuple[int, float, float]]:
    """(piece, t_first, t_next) of each run of consecutive states on one piece, s.

    A span ends where the next begins, so the shading has no gaps; the last ends at the
    last state.
    """
    spans: list[tuple[int, float, float]] = []
    for k, s in enumerate(states):
        if k == 0 or s.piece != states[k - 1].piece:
            if spans:
                spans[-1] = (spans[-1][0], spans[-1][1], s.t)
            spans.append((s.piece, s.t, s.t))
    if spans:
        spans[-1] = (spans[-1][0], spans[-1][1], states[-1].t)
    return spans


def events_of(log: RunLog, kind: str) -> list[Event]:
    """The run log's events of one kind, in time order."""
    return sorted((e for e in log.events if e.kind == kind), key=lambda e: e.t)


def state_at(states: Sequence[ReplayState], t: float) -> ReplayState | None:
    """The last state at or before time t (the first one if t is earlier), None if empty."""
    if not states:
        return None
    times = [s.t for s in states]
    k = int(np.searchsorted(times, t, side="right")) - 1
    return states[max(k, 0)]


def limits_of(log: RunLog) -> Mapping[str, float]:
    """The run's error limits from its settings metadata (``{}`` where absent)."""
    settings = log.meta.get("settings")
    limits = settings.get("limits") if isinstance(settings, Mapping) else None
    if not isinstance(limits, Mapping):
        return {}
    return {k: float(v) for k, v in limits.items() if isinstance(v, int | float)}


def outcome_line(log: RunLog) -> str:
    """``"<file> — <outcome>: <reason>"`` for a title."""
    outcome = str(log.meta.get("outcome", "unknown"))
    reason = str(log.meta.get("reason", ""))
    recovered = " (recovered from a damaged file)" if log.recovered else ""
    return f"{log.path.name} — {outcome}: {reason}{recovered}"


def _matplotlib_defaults() -> AbstractContextManager[None]:
    """matplotlib's own defaults, not the user's matplotlibrc: the same input gives the same
    file on any machine. Ticks and layout are made when the figure is drawn, so saving
    needs this too."""
    return cast("AbstractContextManager[None]", matplotlib.style.context("default"))


def _with_defaults(build: Callable[_P, Figure]) -> Callable[_P, Figure]:
    """Build a figure under :func:`_matplotlib_defaults`."""

    @functools.wraps(build)
    def wrapper(*args: _P.args, **kwargs: _P.kwargs) -> Figure:
        with _matplotlib_defaults():
            return build(*args, **kwargs)

    return wrapper


def _new_figure(style: PlotStyle, height: float | None = None) -> Figure:
    fig = Figure(figsize=(style.width, height or style.height), dpi=style.dpi,
                 layout="constrained")
    FigureCanvasAgg(fig)
    return fig


# -- time traces ------------------------------------------------------------------------------


def shade_pieces(ax: Axes, spans: Sequence[tuple[int, float, float]], style: PlotStyle) -> None:
    """Shade each piece's time span in its colour."""
    for piece, t0, t1 in spans:
        ax.axvspan(t0, t1, color=piece_colour(piece), alpha=style.shade_alpha, lw=0, zorder=0)


def label_pieces(ax: Axes, spans: Sequence[tuple[int, float, float]], style: PlotStyle) -> None:
    """Name the pieces above the axes (on spans wide enough for a label)."""
    if not spans:
        return
    total = max(spans[-1][2] - spans[0][1], 1e-9)
    wide = [(p, t0, t1) for p, t0, t1 in spans if (t1 - t0) / total >= style.label_fraction]
    top = ax.secondary_xaxis("top")
    short = len(wide) > style.long_labels
    top.set_xticks([0.5 * (t0 + t1) for _, t0, t1 in wide],
                   [str(p) if short else f"piece {p}" for p, _, _ in wide])
    top.tick_params(length=0, labelsize=8, labelcolor="#333333")
    if short:
        top.set_xlabel("piece", fontsize=8, color="#333333")


def mark_events(ax: Axes, log: RunLog, legend: bool) -> None:
    """Dashed lines at piece jumps, a red line at an abort (labelled once if ``legend``)."""
    for k, e in enumerate(events_of(log, "jump")):
        ax.axvline(e.t, color=JUMP_COLOUR, ls="--", lw=1.0, zorder=2,
                   label="piece jump" if legend and k == 0 else None)
    for k, e in enumerate(events_of(log, "abort")):
        ax.axvline(e.t, color=ABORT_COLOUR, ls="-", lw=2.0, zorder=4,
                   label="abort" if legend and k == 0 else None)


def _trace(ax: Axes, t: FloatArray, values: FloatArray, **kwargs: Any) -> None:
    """A line; a single point gets a marker so that it shows."""
    marker = "o" if len(t) < 2 else None
    ax.plot(t, values, marker=marker, **kwargs)


def _limit_lines(ax: Axes, limit: float | None, scale: float, label: str) -> None:
    if limit is None:
        return
    for sign in (1.0, -1.0):
        ax.axhline(sign * limit * scale, color=ABORT_COLOUR, ls=":", lw=1.0,
                   label=label if sign > 0 else None)


def _time_axes(fig: Figure, log: RunLog, rows: int, style: PlotStyle,
               ratios: Sequence[float]) -> list[Axes]:
    """``rows`` stacked axes sharing t, shaded by piece, with jumps and aborts marked."""
    axes: list[Axes] = list(fig.subplots(rows, 1, sharex=True, height_ratios=list(ratios)))
    spans = piece_spans(log.states)
    label_pieces(axes[0], spans, style)
    for k, ax in enumerate(axes):
        shade_pieces(ax, spans, style)
        mark_events(ax, log, legend=k == 0)
        ax.grid(True, lw=0.4, alpha=0.6)
    axes[-1].set_xlabel("time since the replay started, t (s)")
    if log.states:
        t0 = log.states[0].t
        t1 = max(log.states[-1].t, *(e.t for e in log.events), t0 + MIN_TIME_SPAN)
        axes[-1].set_xlim(t0, t1 + 0.01 * (t1 - t0))  # an abort at the end stays in view
    else:
        axes[0].text(0.5, 0.5, "no control step was logged", transform=axes[0].transAxes,
                     ha="center", va="center")
    fig.suptitle(outcome_line(log), fontsize=10)
    return axes


def _side_legend(ax: Axes) -> None:
    """The axes' legend to its right, where it hides no data (and costs no placement search)."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=8, frameon=False,
              borderaxespad=0.0)


def _abort_note(ax: Axes, log: RunLog) -> None:
    """Write the abort reason next to the abort line."""
    for e in events_of(log, "abort")[:1]:
        top = blended_transform_factory(ax.transData, ax.transAxes)
        ax.text(e.t, 0.04, f" abort: {e.detail} ", transform=top, color=ABORT_COLOUR,
                fontsize=8, ha="right" if _late(log, e.t) else "left", va="bottom", zorder=5,
                bbox={"boxstyle": "round", "fc": "white", "ec": ABORT_COLOUR, "alpha": 0.9})


def _late(log: RunLog, t: float) -> bool:
    """Whether t lies in the right half of the run (so a note goes to its left)."""
    if not log.states:
        return False
    t0, t1 = log.states[0].t, log.states[-1].t
    return t1 > t0 and (t - t0) / (t1 - t0) > 0.5


@_with_defaults
def error_figure(log: RunLog, style: PlotStyle | None = None) -> Figure:
    """Errors of a replay against time (paper Figs. 8 and 10).

    Top: e_x and e_y in cm with the ±e_y,max limit; middle: e_φ in degrees with ±e_φ,max;
    bottom: K_mov in m/s, with the start of each K_mov ramp-down. Pieces are shaded in
    their colours, jumps dashed, an abort in red with its reason. Errors are in the path
    frame (eq. 2).
    """
    style = style or PlotStyle()
    fig = _new_figure(style)
    ax_xy, ax_phi, ax_k = _time_axes(fig, log, 3, style, (3.0, 2.0, 1.5))
    t, limits = state_array(log.states, "t"), limits_of(log)
    _trace(ax_xy, t, 100.0 * state_array(log.states, "e_x"), color="#2ca02c", lw=1.2,
           label="$e_x$")
    _trace(ax_xy, t, 100.0 * state_array(log.states, "e_y"), color="#1f77b4", lw=1.4,
           label="$e_y$")
    _limit_lines(ax_xy, limits.get("e_y_max"), 100.0, r"$\pm e_{y,\max}$")
    ax_xy.set_ylabel("position error (cm)")
    _trace(ax_phi, t, np.degrees(state_array(log.states, "e_phi")), color="#9467bd", lw=1.2,
           label=r"$e_\varphi$")
    _limit_lines(ax_phi, limits.get("e_phi_max"), 180.0 / math.pi, r"$\pm e_{\varphi,\max}$")
    ax_phi.set_ylabel(r"heading error $e_\varphi$ (°)")
    _trace(ax_k, t, state_array(log.states, "k_mov"), color="#ff7f0e", lw=1.4,
           label="$K_{mov}$")
    for k, e in enumerate(events_of(log, "ramp")):
        ax_k.axvline(e.t, color="#ff7f0e", ls=":", lw=1.0,
                     label="ramp-down starts" if k == 0 else None)
    ax_k.set_ylabel("$K_{mov}$ (m/s)")
    ax_k.set_ylim(bottom=0.0)
    for ax in (ax_xy, ax_phi, ax_k):
        _side_legend(ax)
    _abort_note(ax_xy, log)
    return fig


@_with_defaults
def inputs_figure(log: RunLog, style: PlotStyle | None = None) -> Figure:
    """Commanded inputs against time: ν (m/s), ω (rad/s) and the wheel speeds (rad/s)."""
    style = style or PlotStyle()
    fig = _new_figure(style)
    ax_nu, ax_w, ax_wheels = _time_axes(fig, log, 3, style, (1.0, 1.0, 1.0))
    t = state_array(log.states, "t")
    _trace(ax_nu, t, state_array(log.states, "nu"), color="#1f77b4", lw=1.3, label=r"$\nu$")
    ax_nu.set_ylabel(r"linear speed $\nu$ (m/s)")
    _trace(ax_w, t, state_array(log.states, "omega"), color="#9467bd", lw=1.3,
           label=r"$\omega$")
    ax_w.set_ylabel(r"turn rate $\omega$ (rad/s)")
    _trace(ax_wheels, t, state_array(log.states, "wheel_right"), color="#2ca02c", lw=1.3,
           label=r"right $\dot\theta_R$")
    _trace(ax_wheels, t, state_array(log.states, "wheel_left"), color="#d62728", lw=1.3,
           ls="--", label=r"left $\dot\theta_L$")
    ax_wheels.set_ylabel("wheel speed (rad/s)")
    for ax in (ax_nu, ax_w, ax_wheels):
        ax.axhline(0.0, color="#888888", lw=0.6)
        _side_legend(ax)
    _abort_note(ax_nu, log)
    return fig


# -- paths in the plane -----------------------------------------------------------------------


def piece_xy(piece: Piece, per_sample: int = 4) -> tuple[FloatArray, FloatArray]:
    """The piece's q_des(r) on a dense grid: x and y, m."""
    _, points = piece.dense(per_sample)
    return points.x, points.y


def piece_turn(piece: Piece) -> float:
    """Net heading change over the piece, rad (φ_des(r_max) − φ_des(0))."""
    return piece.end_pose[2] - piece.start_pose[2]


def draw_pieces(ax: Axes, model: PathModel, label: Callable[[Piece], str | None],
                lw: float, alpha: float) -> None:
    """Each piece of the path in its colour; a turn on the spot as a ring in its colour.

    ``label(piece)`` gives the legend text (None: no entry).
    """
    for piece in model.pieces:
        x, y = piece_xy(piece)
        colour = piece_colour(piece.index)
        if piece.length < SPOT_TURN_LENGTH:
            ax.plot(x[0], y[0], ls="none", marker="o", ms=18, mfc="none", mec=colour,
                    mew=min(lw, 3.0), alpha=alpha, label=label(piece), zorder=2)
            continue
        ax.plot(x, y, color=colour, lw=lw, alpha=alpha, solid_capstyle="round",
                label=label(piece), zorder=2)


def draw_direction(ax: Axes, model: PathModel) -> None:
    """An arrow at the middle of each piece that moves, pointing the way it was driven."""
    for piece in model.pieces:
        if piece.length < 0.05:
            continue
        x, y = piece_xy(piece)
        k = len(x) // 2
        ax.annotate("", xy=(x[k + 1], y[k + 1]), xytext=(x[k - 1], y[k - 1]), zorder=3,
                    arrowprops={"arrowstyle": "-|>", "color": "#444444", "lw": 1.0,
                                "mutation_scale": 14})


def draw_singular(ax: Axes, points: Sequence[SingularPoint]) -> None:
    """The singular points, a marker per kind, one legend entry per kind present."""
    shown: set[str] = set()
    for p in points:
        marker, text = _SINGULAR_STYLE.get(p.kind, ("P", p.kind))
        ax.plot(p.pose[0], p.pose[1], ls="none", marker=marker, ms=8, mfc="white",
                mec="black", mew=1.3, zorder=6, label=None if p.kind in shown else text)
        shown.add(p.kind)


def draw_violations(ax: Axes, model: PathModel, report: CheckReport) -> None:
    """Each violated stretch in red over its piece, and a ring at its worst pose."""
    pieces = {p.index: p for p in model.pieces}
    for k, v in enumerate(report.violations):
        piece = pieces.get(v.piece)
        if piece is not None and v.r_end > v.r_start:
            stretch = piece.points(np.linspace(v.r_start, v.r_end, 24))
            ax.plot(stretch.x, stretch.y, color=VIOLATION_COLOUR, lw=6, alpha=0.6, zorder=4,
                    solid_capstyle="round")
        ax.plot(v.pose[0], v.pose[1], ls="none", marker="o", ms=26, mfc="none",
                mec=VIOLATION_COLOUR, mew=2.0, zorder=5,
                label="check violation" if k == 0 else None)


def _mark(ax: Axes, xy: tuple[float, float], marker: str, colour: str, label: str,
          size: float = 10) -> None:
    ax.plot(xy[0], xy[1], ls="none", marker=marker, ms=size, color=colour, mec="black",
            mew=0.8, zorder=7, label=label)


def plane_height(extent: tuple[float, float], style: PlotStyle, legend_rows: int) -> float:
    """Figure height (in) that fits data of extent (Δx, Δy) (m) at equal scales.

    The axes get the figure's width less the y labels; the title, x label and the legend
    rows below take a fixed height. Clipped to [0.4, 1.4] × the width.
    """
    dx, dy = (max(v, 0.5) for v in extent)
    plot = (style.width - 1.0) * dy / dx
    height = plot + 0.9 + 0.2 * legend_rows
    return min(max(height, 0.4 * style.width), 1.4 * style.width)


def _finish_plane(fig: Figure, ax: Axes, style: PlotStyle, title: str) -> None:
    """Equal scales, labels, a legend below the axes, and a height that fits the data."""
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, lw=0.4, alpha=0.6)
    ax.set_title(title, fontsize=10)
    handles, labels = ax.get_legend_handles_labels()
    columns = 3
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncols=columns, fontsize=8,
                   frameon=False, markerscale=0.75)
    box = ax.dataLim
    extent = (box.width, box.height) if np.all(np.isfinite(box.bounds)) else (1.0, 1.0)
    rows = -(-len(handles) // columns)
    fig.set_size_inches(style.width, plane_height(extent, style, rows))


def _replay_traces(ax: Axes, log: RunLog) -> None:
    """The odometry of the replay and, where simulated, the true pose."""
    if log.states:
        _trace(ax, state_array(log.states, "x"), state_array(log.states, "y"),
               color=ODOMETRY_COLOUR, lw=1.3, zorder=5, label="replay: odometry")
    if log.truth:
        x = np.array([p.x for p in log.truth])
        y = np.array([p.y for p in log.truth])
        _trace(ax, x, y, color=TRUTH_COLOUR, lw=1.2, ls="--", zorder=5,
               label="replay: true pose (simulated chair)")


def _desired_from_states(ax: Axes, log: RunLog) -> None:
    """Without the recording: the projected desired poses the replay logged."""
    if log.states:
        _trace(ax, state_array(log.states, "x_des"), state_array(log.states, "y_des"),
               color="#999999", lw=5, alpha=0.6, solid_capstyle="round", zorder=2,
               label="desired poses (recording not found)")


def _replay_ends(ax: Axes, log: RunLog) -> None:
    """Start of the replay, and its end or abort, on the odometry."""
    if not log.states:
        return
    first, last = log.states[0], log.states[-1]
    _mark(ax, (first.x, first.y), ">", "#2ca02c", "replay start")
    if events_of(log, "abort"):
        _mark(ax, (last.x, last.y), "X", ABORT_COLOUR, "abort", size=13)
    else:
        _mark(ax, (last.x, last.y), "s", "#ffffff", "replay end", size=8)


def _jump_poses(ax: Axes, log: RunLog) -> None:
    """Where each piece jump happened (the odometry pose at its time)."""
    for k, e in enumerate(events_of(log, "jump")):
        s = state_at(log.states, e.t)
        if s is not None:
            ax.plot(s.x, s.y, ls="none", marker="d", ms=7, mew=0.8, color=JUMP_COLOUR,
                    zorder=6, label="piece jump" if k == 0 else None)


@_with_defaults
def xy_figure(log: RunLog, model: PathModel | None = None, report: CheckReport | None = None,
              style: PlotStyle | None = None) -> Figure:
    """The paths in the plane, equal scales (paper Figs. 9 and 11).

    The recorded path in its piece colours when ``model`` (the source recording's) is given,
    else the desired poses the run log holds; the replay's odometry (solid) and the
    simulated chair's true pose (dashed); replay start and end (or abort), the recording's
    start (the replay's goal), piece jumps and, with ``report``, the singular points.
    """
    style = style or PlotStyle()
    fig = _new_figure(style)
    ax = fig.subplots()
    if model is not None:
        draw_pieces(ax, model, lambda p: "recorded path (a colour per piece)"
                    if p.index == 0 else None, lw=6, alpha=0.75)
        x0, y0, _ = model.start_pose
        _mark(ax, (x0, y0), "o", "#ffd92f", "recording start (goal)", size=11)
    else:
        _desired_from_states(ax, log)
    if report is not None:
        draw_singular(ax, report.singular_points)
    _replay_traces(ax, log)
    _jump_poses(ax, log)
    _replay_ends(ax, log)
    _finish_plane(fig, ax, style, outcome_line(log))
    return fig


def _path_title(recording: Recording, model: PathModel, report: CheckReport | None) -> str:
    duration = float(model.samples.t[-1] - model.samples.t[0])
    head = (f"{recording.path.name} — {len(model.pieces)} piece(s), {model.length:.2f} m, "
            f"{duration:.1f} s")
    if report is None:
        return head
    verdict = "may be recovered" if report.ok else (
        f"{len(report.violations)} violation(s): may not be recovered")
    return f"{head}; {len(report.singular_points)} singular point(s); {verdict}"


def _piece_label(piece: Piece) -> str | None:
    if piece.index >= 12:
        return "…" if piece.index == 12 else None
    turn = math.degrees(piece_turn(piece))
    return f"piece {piece.index}: {piece.length:.2f} m, {round(turn):+d}°, {piece.duration:.1f} s"


@_with_defaults
def path_figure(recording: Recording, model: PathModel, report: CheckReport | None = None,
                style: PlotStyle | None = None) -> Figure:
    """A recording in the plane: its pieces in colour with the driving direction, start and
    end, the singular points and, with ``report``, the check's violations in red."""
    style = style or PlotStyle()
    fig = _new_figure(style)
    ax = fig.subplots()
    draw_pieces(ax, model, _piece_label, lw=3, alpha=1.0)
    draw_direction(ax, model)
    if report is not None:
        draw_violations(ax, model, report)
        draw_singular(ax, report.singular_points)
    x0, y0, _ = model.start_pose
    x1, y1, _ = model.end_pose
    _mark(ax, (x0, y0), ">", "#2ca02c", "start")
    _mark(ax, (x1, y1), "s", "#ffffff", "end", size=8)
    _finish_plane(fig, ax, style, _path_title(recording, model, report))
    if recording.recovered:
        ax.text(0.01, 0.01, f"recovered: {recording.recovery_note}", transform=ax.transAxes,
                fontsize=7, color=ABORT_COLOUR)
    return fig


# -- tables -----------------------------------------------------------------------------------

TRACE_COLUMNS: Final = (
    ("t", "t_s"), ("piece", "piece"), ("r", "r"), ("e_x", "e_x_m"), ("e_y", "e_y_m"),
    ("e_phi", "e_phi_rad"), ("d_q", "d_q_m"), ("nu", "nu_m_per_s"),
    ("omega", "omega_rad_per_s"), ("k_mov", "k_mov_m_per_s"), ("x", "x_m"), ("y", "y_m"),
    ("phi", "phi_rad"), ("x_des", "x_des_m"), ("y_des", "y_des_m"),
    ("phi_des", "phi_des_rad"), ("wheel_right", "wheel_right_rad_per_s"),
    ("wheel_left", "wheel_left_rad_per_s"),
)
"""(ReplayState field, CSV column) in table order: SI units, radians. Errors in the path
frame (eq. 2), ``d_q_m`` the distance of eq. (6), ``r`` the descriptor parameter (no unit)."""

TRUTH_COLUMNS: Final = (("x", "x_true_m"), ("y", "y_true_m"), ("phi", "phi_true_rad"))


def trace_table(log: RunLog) -> Table:
    """The run log's states as a table, one row per control step, values as in the file.

    Where the chair was simulated, the true pose logged at the same time is added
    (``x_true_m, y_true_m, phi_true_rad``; empty where none has that exact time).
    """
    columns = [name for _, name in TRACE_COLUMNS]
    values: list[Sequence[float | int | bool | None]] = [
        [getattr(s, field) for s in log.states] for field, _ in TRACE_COLUMNS
    ]
    if log.truth:
        by_time = {p.t: p for p in log.truth}
        matched = [by_time.get(s.t) for s in log.states]
        for field, name in TRUTH_COLUMNS:
            columns.append(name)
            values.append([None if p is None else getattr(p, field) for p in matched])
    return Table(tuple(columns), tuple(values))


def _sample_poses(model: PathModel) -> list[tuple[int, float, float, float] | None]:
    """(piece, x, y, φ) at each recording sample; a sample two pieces share gets the later."""
    poses: list[tuple[int, float, float, float] | None] = [None] * len(model.samples)
    for piece in model.pieces:
        at = piece.points(piece.knots)
        for k in range(piece.n_samples):
            poses[piece.first_sample + k] = (
                piece.index, float(at.x[k]), float(at.y[k]), float(at.phi[k]))
    last: tuple[int, float, float, float] | None = None
    for k, pose in enumerate(poses):  # standstills between pieces: where the last one ended
        poses[k] = last = pose or last
    return poses


def sample_table(model: PathModel) -> Table:
    """A recording's samples with the path pose at each (``x_m, y_m, phi_rad``) and piece."""
    poses = _sample_poses(model)
    first = model.start_pose
    full = [p if p is not None else (-1, *first) for p in poses]
    samples = model.samples
    return Table(
        ("t_s", "n_right_counts", "n_left_counts", "stop", "piece", "x_m", "y_m", "phi_rad"),
        (
            samples.t.tolist(), samples.n_right.tolist(), samples.n_left.tolist(),
            samples.stop.tolist(), [p[0] for p in full], [p[1] for p in full],
            [p[2] for p in full], [p[3] for p in full],
        ),
    )


def _cell(value: float | int | bool | None) -> str:
    """A CSV cell: floats with repr (they read back exactly), bools as 0/1, None empty."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "1" if value else "0"
    return repr(value)


def table_rows(table: Table) -> Iterator[str]:
    """The CSV lines of a table, header first (no line ends)."""
    yield ",".join(table.columns)
    for row in zip(*table.values, strict=True):
        yield ",".join(_cell(v) for v in row)


def table_csv(table: Table) -> str:
    """The table as CSV text with a header row, ``\\n`` line ends."""
    return "".join(line + "\n" for line in table_rows(table))


# -- deterministic files ----------------------------------------------------------------------


def render(fig: Figure, fmt: str) -> bytes:
    """The figure as the bytes of a ``fmt`` file (png, svg, pdf); same figure, same bytes."""
    if fmt not in FIGURE_FORMATS:
        raise BadInputError(f"cannot draw a figure as {fmt!r} (use {', '.join(FIGURE_FORMATS)})")
    buffer = io.BytesIO()
    with _matplotlib_defaults(), mpl.rc_context(
        {"svg.hashsalt": "sirius", "svg.fonttype": "path", "pdf.fonttype": 42}
    ):
        fig.savefig(buffer, format=fmt, dpi=fig.dpi, metadata=_METADATA[fmt])
    return buffer.getvalue()


def _write(path: Path, data: bytes) -> None:
    write_bytes(path, data)  # atomic: a failure leaves the old file, never half a figure


def save(fig: Figure, path: str | Path, fmt: str) -> Path:
    """Write the figure to ``path`` as ``fmt``, byte-identical for identical figures.

    Raises
    ------
    BadInputError
        An unknown format, or a file that cannot be written.
    """
    path = Path(path)
    _write(path, render(fig, fmt))
    return path


def save_table(table: Table, path: str | Path) -> Path:
    """Write the table as CSV (:func:`table_csv`) to ``path``."""
    path = Path(path)
    _write(path, table_csv(table).encode("utf-8"))
    return path
