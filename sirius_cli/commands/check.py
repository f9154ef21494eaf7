"""``sirius check path.mcap``: may this recording be recovered? (paper §4; docs/design.md §7).

Reads the recording, builds its path model and checks every piece against the simplified
SIRIUS bound, bound (13) and the general uniqueness margin (:mod:`sirius_cli.bound`); lists
the singular points (stops, unlabelled standstills, fixed points inside a piece, curvature
jumps), the violations, and the violations waived because they lie wholly in a fixed
point's neighbourhood (the braking creep and starting pull of an uneven chair) or because
the projection there is still unique for every d_q up to more than ε/2 (a tube the
supervisor then holds the recovery to; ``docs/fixed_points.md``), as tables on the terminal
and, with ``--json``, the same content as a JSON file (``waivers``).

Exit codes: 0 the path may be recovered; 1 it may not (violations); 2 bad input (not MCAP,
truncated before its data, wrong schema, fewer than two samples, non-finite values, bad
options or configuration).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.table import Table
from rich.text import Text

from sirius_cli.bound import (
    SIDE_END,
    SIDE_START,
    SIDE_TUBE,
    CheckReport,
    CheckSettings,
    PieceStats,
    check_path,
)
from sirius_cli.commands.rendering import PlainCell, cell, report_console
from sirius_cli.config import RobotGeometry, config_file, load_config
from sirius_cli.errors import ViolationError
from sirius_cli.logs import Recording, read_recording, recording_geometry
from sirius_cli.outputs import probe, refuse_inputs, write_text
from sirius_cli.path import build_path
from sirius_cli.streams import STDIN_NAME, input_path, is_std, output_path


def check_recording(
    recording: Recording, geometry: RobotGeometry, settings: CheckSettings
) -> CheckReport:
    """The check report of a recording read back (no printing)."""
    model = build_path(recording.samples, geometry, source=str(recording.path))
    return check_path(model, settings)


def report_payload(
    recording: Recording, geometry: RobotGeometry, report: CheckReport
) -> dict[str, Any]:
    """What ``--json`` writes: the file, whether it was recovered, the geometry, the report."""
    return {
        "file": str(recording.path),
        "recovered": recording.recovered,
        "recovery_note": recording.recovery_note,
        "samples": len(recording.samples),
        "geometry": {
            "wheel_radius": geometry.wheel_radius,
            "half_track": geometry.half_track,
            "counts_per_rev": geometry.counts_per_rev,
        },
        **report.to_dict(),
    }


def write_json(path: Path, payload: Mapping[str, Any]) -> None:
    """Write ``payload`` as strict JSON, atomically; :class:`BadInputError` naming the file."""
    write_text(path, json.dumps(payload, indent=2, allow_nan=False) + "\n")


# -- rendering ---------------------------------------------------------------------------------


def _num(value: float | None, digits: int = 3) -> str:
    if value is None:
        return "–"
    if math.isinf(value):
        return "∞" if value > 0 else "−∞"
    return f"{value:.{digits}g}"


def _margin(value: float | None) -> str:
    text = _num(value, 2)
    return f"[red]{text}[/red]" if value is not None and value < 0 else text


def _cells(*texts: str) -> list[PlainCell | Text]:
    """Table cells: what rich makes of each string (its markup, if any), without its
    per-cell markup pass over plain strings, nor its wrapping of a cell that fits
    (:func:`~sirius_cli.commands.rendering.cell`)."""
    return [cell(t) for t in texts]


def _piece_row(p: PieceStats) -> list[str]:
    omega = _num(p.max_abs_omega, 2)
    if p.max_abs_omega > p.omega_limit:
        omega = f"[yellow]{omega}[/yellow]"
    return [
        str(p.index), f"{p.first_sample}–{p.first_sample + p.samples - 1}",
        f"{p.length:.3f}", f"{p.duration:.1f}", _num(p.max_abs_k), _num(p.max_abs_dk),
        _margin(p.margin_simplified), _margin(p.margin_eq13), _margin(p.margin_uniqueness),
        omega,
    ]


def _pieces_table(report: CheckReport) -> Table:
    table = Table(title="Pieces (margins: 1 far from the bound, 0 on it, < 0 violated; "
                        "waived stretches left out)")
    for name in ("piece", "samples", "length m", "time s", "max|K| 1/m", "max|K'| 1/m²",
                 "simplified", "eq. 13", "uniqueness", "max|ω| rad/s"):
        table.add_column(name, justify="right")
    for p in report.pieces:
        table.add_row(*_cells(*_piece_row(p)))
    return table


def _pose(pose: tuple[float, float, float]) -> str:
    x, y, phi = pose
    return f"({x:.3f}, {y:.3f}, {math.degrees(phi):.1f}°)"


def _singular_table(report: CheckReport) -> Table:
    table = Table(title="Singular points")
    for name in ("kind", "sample", "t s", "pose (x m, y m, φ)", "piece", "labelled"):
        table.add_column(name)
    for p in report.singular_points:
        table.add_row(*_cells(p.kind, str(p.index), f"{p.t:.2f}", _pose(p.pose), str(p.piece),
                              "yes" if p.labelled else "no"))
    return table


def _violations_table(report: CheckReport) -> Table:
    table = Table(title="Violations")
    for name in ("bound", "piece", "samples", "t s", "K 1/m", "K' 1/m²", "limit", "margin",
                 "worst pose"):
        table.add_column(name)
    for v in report.violations:
        table.add_row(*_cells(
            v.bound, str(v.piece), f"{v.index_start}–{v.index_end}",
            f"{v.t_start:.2f}–{v.t_end:.2f}", _num(v.k), _num(v.dk), _num(v.limit),
            _margin(v.margin), _pose(v.pose),
        ))
    return table


def _unique(within: float | None, tube: float | None) -> str:
    """The braking side's tube: 'unique within ρ_u ≥ ρ' in mm ('–' on the pull-away side)."""
    if tube is None:
        return "–"
    text = "any" if within is None else f"{1e3 * within:.1f}"
    return f"{text} > {1e3 * tube:.1f}"


_SIDES = {SIDE_START: "pull-away", SIDE_END: "braking", SIDE_TUBE: "tube"}


def _waivers_table(report: CheckReport) -> Table:
    table = Table(title="Waived (near fixed points the recovery crosses them below jump_speed; "
                        "braking and tubes: unique for every d_q the recovery may have there)")
    for name in ("bound", "piece", "samples", "t s", "fixed point", "side", "reach mm",
                 "allowed mm", "unique for d_q mm", "margin"):
        table.add_column(name)
    for w in report.waivers:
        v = w.violation
        table.add_row(*_cells(
            v.bound, str(v.piece), f"{v.index_start}–{v.index_end}",
            f"{v.t_start:.2f}–{v.t_end:.2f}", "–" if w.fixed_point is None else str(w.fixed_point),
            _SIDES[w.side], f"{1e3 * w.reach:.1f}",
            "–" if math.isnan(w.neighbourhood) else f"{1e3 * w.neighbourhood:.1f}",
            _unique(w.unique_within, w.leaving_error), _num(v.margin, 2),
        ))
    return table


def render(console: Console, recording: Recording, report: CheckReport) -> None:
    """Print the report as tables, warnings and a one-line verdict."""
    if recording.recovered:
        note = f": {recording.recovery_note}" if recording.recovery_note else ""
        console.print(f"[yellow]{recording.path}: recovered from a truncated recording{note}")
    s = report.settings
    console.print(
        f"{recording.path}: {len(recording.samples)} samples, {len(report.pieces)} piece(s); "
        f"ε = {s.epsilon:g} m, δ = {s.delta:g}, K_φ = {s.k_phi:g} m, e_x,max = {s.e_x_max:g} m"
    )
    console.print(_pieces_table(report))
    if report.singular_points:
        console.print(_singular_table(report))
    if report.waivers:
        console.print(_waivers_table(report))
    if report.violations:
        console.print(_violations_table(report))
    for warning in report.warnings:
        console.print(f"[yellow]warning: {warning}")
    waived = f" ({len(report.waivers)} waived: see the table)" if report.waivers else ""
    verdict = f"[green]ok: the path may be recovered{waived}" if report.ok else (
        f"[red]{len(report.violations)} violation(s): the path may not be recovered"
    )
    console.print(verdict)


# -- the command -------------------------------------------------------------------------------


def command(
    path: Annotated[Path, typer.Argument(
        help="The recording (MCAP) to check; - reads it from standard input.")],
    config: Annotated[Path | None, typer.Option(
        "--config", help="sirius config file (limits, gains, fallback geometry).")] = None,
    eps: Annotated[float | None, typer.Option(
        "--eps", help="ε: the error ellipse's larger radius, m (default 0.1).")] = None,
    delta: Annotated[float | None, typer.Option(
        "--delta", help="δ: the error ellipse's eccentricity (default 2).")] = None,
    kphi: Annotated[float | None, typer.Option(
        "--kphi", help="K_φ: weight of the heading in the distance, m (default 0.25).")] = None,
    json_path: Annotated[Path | None, typer.Option(
        "--json", help="Also write the report to this JSON file (- for standard output).")]
    = None,
) -> None:
    """Check that a recorded path may be recovered (curvature bounds, singular points)."""
    refuse_inputs([("--json", json_path)],
                  [("recording", path), ("config file", config_file(config))])
    if json_path is not None:
        probe(json_path)  # an unwritable report fails before the work, touching nothing
    settings = load_config(
        config, {"limits.epsilon": eps, "limits.delta": delta, "gains.k_phi": kphi}
    )
    with input_path(path, ".mcap") as readable:
        recording = read_recording(readable)
    if is_std(path):
        recording = dataclasses.replace(recording, path=Path(STDIN_NAME))
    geometry = recording_geometry(recording, settings.geometry)
    report = check_recording(recording, geometry, CheckSettings.from_config(settings))
    to_stdout = is_std(json_path)
    console = report_console(160, stderr=to_stdout)
    render(console, recording, report)
    if json_path is not None:
        with output_path(json_path, ".json") as target:
            write_json(target, report_payload(recording, geometry, report))
    if not report.ok:
        raise ViolationError(
            f"{path}: {len(report.violations)} violation(s); the path may not be recovered"
        )
