"""``sirius plot FILE``: a run log or a recording as pictures (png, svg, pdf) or a CSV table.

A run log (``sirius replay``) gives three figures (paper section 6): ``errors`` (e_x, e_y in
cm, e_φ in degrees, K_mov; Figs. 8 and 10), ``xy`` (the recorded path, the odometry and the
simulated true pose; Figs. 9 and 11) and ``inputs`` (ν, ω and the wheel speeds);
``--what all`` writes the three. The recorded path comes from the run log's source
recording when it can be found unchanged (its sha256 matches): the path as stored, else
next to the run log; otherwise the desired poses the run log holds are drawn. A recording
(``sirius record``) gives its path: pieces, singular points and check violations. CSV is
one table of every trace (``--what`` does not apply).

File names: the type is ``--format`` or the suffix of ``-o`` (png by default). Without
``-o``, files go next to the input: ``run.mcap`` → ``run.errors.png``, ``run.xy.png``,
``run.inputs.png``, ``run.csv``. With ``-o out.png`` a single figure is ``out.png``, several
are ``out.errors.png``, ...; ``-o DIR`` puts the default names in DIR.

``--truth FILE`` draws a separate truth file's poses (``sirius sim --truth`` beside a replay
on a bus) in the ``xy`` figure, retimed onto the run log's clock; a truth file whose times do
not overlap the run is refused.

Exit codes: 0 the files were written (also for an aborted run or a path with violations);
2 bad input (not a sirius run log or recording, bad options, an unwritable output).
"""

from __future__ import annotations

import dataclasses
import datetime
import logging
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Final

import typer

from sirius_cli import clock
from sirius_cli.bound import CheckReport, CheckSettings
from sirius_cli.commands.check import check_recording
from sirius_cli.config import SiriusConfig, load_config
from sirius_cli.errors import BadInputError, ConfigError, FileFormatError
from sirius_cli.logs import (
    Recording,
    RunLog,
    file_sha256,
    read_recording,
    read_run_log,
    read_truth,
    recording_geometry,
)
from sirius_cli.path import PathModel, build_path
from sirius_cli.streams import STD, is_std, output_path

logger = logging.getLogger(__name__)

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from sirius_cli.plot import PlotStyle

# sirius_cli.plot (matplotlib, ~0.3 s) is imported only when a plot is made, so that every
# other sirius command starts without it.

FORMATS: Final = ("png", "svg", "pdf", "csv")
"""File types: sirius_cli.plot.FIGURE_FORMATS and the CSV table."""
WHATS: Final = ("errors", "xy", "inputs", "all")
RUN_FIGURES: Final = ("errors", "xy", "inputs")
CONFIG_SECTIONS: Final = ("geometry", "gains", "limits")
"""Run-log settings sections the plot uses (to check the source recording as replay did)."""


@dataclass(frozen=True)
class SourcePath:
    """The source recording of a run log, its path model and check report."""

    recording: Recording
    model: PathModel
    report: CheckReport


@dataclass
class PlotResult:
    """Files written, and notes for the user (a source not found, a recovered file)."""

    written: list[Path] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


# -- input ------------------------------------------------------------------------------------


def load_input(path: Path) -> RunLog | Recording:
    """The file as a run log, or else as a recording.

    Raises
    ------
    FileFormatError
        It is neither (one line naming the file and both problems if they differ).
    """
    try:
        return read_run_log(path)
    except FileFormatError as as_log:
        try:
            return read_recording(path)
        except FileFormatError as as_recording:
            if as_recording.problem == as_log.problem:
                raise as_log from None
            if as_log.problem.startswith("is a sirius recording"):  # a damaged recording
                raise as_recording from None
            if as_log.problem.endswith(", not a run log"):  # a sirius file of a third kind
                raise FileFormatError(path, f"{as_log.problem} or a recording") from None
            raise FileFormatError(
                path, f"not a sirius run log ({as_log.problem}) nor a recording"
                f" ({as_recording.problem})"
            ) from None


def source_candidates(log: RunLog) -> list[Path]:
    """Where the source recording may be: as stored, relative to the run log, beside it."""
    stored = log.meta.get("source_recording")
    if not isinstance(stored, str) or not stored:
        return []
    source = Path(stored)
    found = [source] if source.is_absolute() else [source, log.path.parent / source]
    found.append(log.path.parent / source.name)
    return list(dict.fromkeys(found))


def find_source(log: RunLog) -> tuple[Path | None, str]:
    """The source recording if found unchanged (sha256 as logged), else None and why."""
    wanted = log.meta.get("source_sha256")
    changed: list[Path] = []
    for candidate in source_candidates(log):
        if not candidate.is_file():
            continue
        try:
            if not isinstance(wanted, str) or file_sha256(candidate) == wanted:
                return candidate, ""
        except OSError as exc:
            logger.debug("source recording candidate %s unreadable: %s", candidate, exc)
            continue
        changed.append(candidate)
    stored = log.meta.get("source_recording") or "(not named in the run log)"
    if changed:
        return None, f"source recording {changed[0]} changed since the replay (sha256 differs)"
    return None, f"source recording {stored} not found"


def run_config(log: RunLog) -> tuple[SiriusConfig, str]:
    """The geometry, gains and limits the replay used (its metadata), and a note if unusable."""
    settings = log.meta.get("settings")
    if not isinstance(settings, Mapping):
        return SiriusConfig(), "the run log has no settings; using the default configuration"
    overrides = {
        f"{section}.{key}": value
        for section in CONFIG_SECTIONS
        if isinstance(table := settings.get(section), Mapping)
        for key, value in table.items()
    }
    try:
        return SiriusConfig().with_overrides(overrides), ""
    except ConfigError as exc:
        return SiriusConfig(), f"run log settings unusable ({exc}); using the defaults"


def recording_path(recording: Recording, config: SiriusConfig) -> SourcePath:
    """A recording's path model (its own geometry, else the config's) and check report."""
    geometry = recording_geometry(recording, config.geometry)
    model = build_path(recording.samples, geometry, source=str(recording.path))
    report = check_recording(recording, geometry, CheckSettings.from_config(config))
    return SourcePath(recording, model, report)


def source_path(log: RunLog, result: PlotResult) -> SourcePath | None:
    """The run log's source recording as a path, or None (with a note) if unavailable."""
    config, note = run_config(log)
    if note:
        result.notes.append(note)
    found, why = find_source(log)
    if found is None:
        result.notes.append(f"{why}; drawing the run log's desired poses instead")
        return None
    try:
        return recording_path(read_recording(found), config)
    except BadInputError as exc:
        result.notes.append(f"source recording unusable ({exc}); drawing the desired poses")
        return None


def _when(span: tuple[float, float]) -> str:
    first, last = (datetime.datetime.fromtimestamp(t, tz=datetime.UTC) for t in span)
    return f"{first.isoformat(timespec='seconds')} to {last.isoformat(timespec='seconds')}"


def with_truth(log: RunLog, truth_file: Path, result: PlotResult) -> RunLog:
    """The run log with the true poses of a separate truth file (``sirius sim --truth``),
    retimed onto the run log's clock and cut to the run.

    Raises
    ------
    FileFormatError
        The file is not a truth file, or its times do not overlap the run's.
    """
    truth = read_truth(truth_file)
    run_span = clock.epoch_span(log.meta["start_time_ns"], [s.t for s in log.states])
    truth_span = clock.epoch_span(truth.meta["start_time_ns"], [p.t for p in truth.truth])
    if truth_span is None:
        raise FileFormatError(truth_file, "holds no true pose")
    if run_span is None or clock.overlap(run_span, truth_span) < 0:
        run_when = "no control step" if run_span is None else _when(run_span)
        raise FileFormatError(truth_file, f"its times ({_when(truth_span)}) do not overlap "
                              f"the run in {log.path} ({run_when}): the truth of another run?")
    if log.truth:
        result.notes.append(f"{log.path} has its own true poses; drawing {truth_file}'s")
    if truth.recovered:
        result.notes.append(f"{truth_file}: {truth.recovery_note}")
    poses = clock.rebase(truth.truth, truth.meta["start_time_ns"], log.meta["start_time_ns"])
    first, last = log.states[0].t, log.states[-1].t
    return dataclasses.replace(log, truth=tuple(p for p in poses if first <= p.t <= last))


# -- output names -----------------------------------------------------------------------------


def resolve_format(fmt: str | None, output: Path | None) -> str:
    """The file type: ``--format``, else the suffix of ``-o``, else png."""
    if fmt is not None and fmt.lower() not in FORMATS:
        raise BadInputError(f"--format {fmt!r}: not one of {', '.join(FORMATS)}")
    suffix = output.suffix.lower().lstrip(".") if output is not None else ""
    if fmt is not None:
        if suffix in FORMATS and suffix != fmt.lower():
            raise BadInputError(f"-o {output} is a .{suffix} name but --format is {fmt!r}")
        return fmt.lower()
    if output is None or (output.is_dir() and not suffix):
        return "png"
    if suffix not in FORMATS:
        raise BadInputError(
            f"-o {output}: cannot tell the file type from {output.suffix or 'no suffix'!r};"
            f" use a suffix or --format ({', '.join(FORMATS)})"
        )
    return suffix


def input_stem(path: Path) -> str:
    """The input's name without ``.mcap``: ``run.mcap`` → ``run``."""
    return path.stem if path.suffix.lower() == ".mcap" else path.name


def output_paths(source: Path, output: Path | None, fmt: str,
                 names: Sequence[str]) -> dict[str, Path]:
    """Where each named output goes (see the module docstring for the rules)."""
    if output is None or output.is_dir():
        folder = source.parent if output is None else output
        base = folder / input_stem(source)
        if fmt == "csv":
            return {name: base.with_name(f"{base.name}.csv") for name in names}
        return {name: base.with_name(f"{base.name}.{name}.{fmt}") for name in names}
    typed = output.suffix.lower() == f".{fmt}"
    if len(names) == 1:
        return {names[0]: output if typed else output.with_name(f"{output.name}.{fmt}")}
    stem = output.stem if typed else output.name
    return {name: output.with_name(f"{stem}.{name}.{fmt}") for name in names}


def figure_names(what: str, data: RunLog | Recording, fmt: str) -> tuple[str, ...]:
    """The outputs to make: one table for CSV; for a recording, its path."""
    if fmt == "csv":
        return ("table",)
    if isinstance(data, Recording):
        if what not in ("xy", "all"):
            raise BadInputError(
                f"{data.path} is a recording: it has no {what} to plot (use --what xy or all,"
                " or plot a run log of its replay)"
            )
        return ("xy",)
    return RUN_FIGURES if what == "all" else (what,)


# -- making the files -------------------------------------------------------------------------


def _run_log_figure(name: str, log: RunLog, source: SourcePath | None,
                    style: PlotStyle) -> Figure:
    from sirius_cli import plot  # noqa: PLC0415  (matplotlib only when plotting)

    if name == "errors":
        return plot.error_figure(log, style)
    if name == "inputs":
        return plot.inputs_figure(log, style)
    if source is None:
        return plot.xy_figure(log, style=style)
    return plot.xy_figure(log, source.model, source.report, style)


def plot_run_log(log: RunLog, paths: Mapping[str, Path], fmt: str,
                 style: PlotStyle, result: PlotResult) -> None:
    """Write a run log's figures (or its table) to ``paths``."""
    from sirius_cli import plot  # noqa: PLC0415

    if fmt == "csv":
        result.written.append(plot.save_table(plot.trace_table(log), paths["table"]))
        return
    source = source_path(log, result) if "xy" in paths else None
    for name, path in paths.items():
        fig = _run_log_figure(name, log, source, style)
        result.written.append(plot.save(fig, path, fmt))


def plot_recording(recording: Recording, paths: Mapping[str, Path], fmt: str,
                   config: SiriusConfig, style: PlotStyle, result: PlotResult) -> None:
    """Write a recording's path figure (or its sample table) to ``paths``."""
    from sirius_cli import plot  # noqa: PLC0415

    source = recording_path(recording, config)
    if fmt == "csv":
        result.written.append(plot.save_table(plot.sample_table(source.model), paths["table"]))
        return
    fig = plot.path_figure(recording, source.model, source.report, style)
    result.written.append(plot.save(fig, paths["xy"], fmt))


def plot_file(path: Path, output: Path | None, fmt: str | None, what: str,
              config: SiriusConfig, style: PlotStyle | None = None,
              truth: Path | None = None) -> PlotResult:
    """Read ``path`` (and a separate ``truth`` file for a run log), make the requested
    outputs and write them; prints nothing."""
    from sirius_cli.plot import PlotStyle  # noqa: PLC0415

    if what not in WHATS:
        raise BadInputError(f"--what {what!r}: not one of {', '.join(WHATS)}")
    kind = resolve_format(fmt, output)
    data = load_input(path)
    paths = output_paths(path, output, kind, figure_names(what, data, kind))
    result, style = PlotResult(), style or PlotStyle()
    if data.recovered:
        result.notes.append(f"{path}: read from a damaged or unfinished file: "
                            f"{data.recovery_note}")
    if truth is not None and not isinstance(data, RunLog):
        raise BadInputError(f"--truth {truth}: {path} is a recording; a truth file goes with "
                            "the run log of its replay")
    if isinstance(data, RunLog):
        if truth is not None:
            data = with_truth(data, truth, result)
        plot_run_log(data, paths, kind, style, result)
    else:
        plot_recording(data, paths, kind, config, style, result)
    return result


def command(
    path: Annotated[Path, typer.Argument(help="A run log or a recording (MCAP).")],
    output: Annotated[Path | None, typer.Option(
        "-o", "--output", help="Output file or directory; - for standard output (one file).",
        show_default="next to FILE")] = None,
    fmt: Annotated[str | None, typer.Option(
        "--format", help="png, svg, pdf or csv.", show_default="from -o, else png")] = None,
    what: Annotated[str, typer.Option(
        "--what", help="errors, xy, inputs or all (a recording: its path).")] = "all",
    config: Annotated[Path | None, typer.Option(
        "--config", help="sirius config for checking a recording (limits, gains).")] = None,
    truth: Annotated[Path | None, typer.Option(
        "--truth", help="The simulated chair's true pose from a separate file (sirius sim "
        "--truth) of a bus replay; its times must overlap the run's.")] = None,
) -> None:
    """Plot a run log (errors, paths, inputs) or a recording (path, singular points)."""
    if is_std(output):
        _plot_to_stdout(path, fmt, what, load_config(config), truth)
        return
    result = plot_file(path, output, fmt, what, load_config(config), truth=truth)
    _notes(result)
    for written in result.written:
        typer.echo(str(written))


def _notes(result: PlotResult) -> None:
    for note in result.notes:
        typer.echo(f"note: {note}", err=True)


def _plot_to_stdout(path: Path, fmt: str | None, what: str, config: SiriusConfig,
                    truth: Path | None = None) -> None:
    """``-o -``: the one figure or table to standard output (several files are refused)."""
    kind = resolve_format(fmt, None)
    with tempfile.TemporaryDirectory(prefix="sirius-plot-") as folder:
        result = plot_file(path, Path(folder), kind, what, config, truth=truth)
        _notes(result)
        if len(result.written) != 1:
            raise BadInputError(
                f"-o - sends one file to standard output, but --what {what} makes "
                f"{len(result.written)}: choose one with --what (errors, xy, inputs)")
        with output_path(Path(STD)) as target:
            shutil.copyfile(result.written[0], target)
