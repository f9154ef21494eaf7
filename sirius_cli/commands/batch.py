"""``sirius batch RECORDINGS...``: many replays on the simulated chair, one row per trial.

Every recording × scenario point (``--scenarios``, a TOML sweep: see
:mod:`sirius_cli.scenarios`) × controller (``--controller pf,kanayama,pure-pursuit``) is
replayed on the in-process simulated chair, bus-free, with the same recovery, controller and
guards as ``sirius replay`` (:mod:`sirius_cli.batch`). A progress bar runs on a terminal; at
the end a summary table gives, per controller, the median and the worst of each metric, and
``-o results.csv`` (or ``.json``) writes every row. ``--keep-logs DIR`` keeps one run log per
trial (``sirius plot`` reads them). ``--executor dask`` runs the trials on a Dask cluster
(``--scheduler ADDRESS``; without it a LocalCluster of ``--workers`` workers). The path
follower's trials run in lock step (:mod:`sirius_cli.fleet`, about 50× faster);
``--engine loop`` runs every trial on its own (the same rows, as a cross-check).

Exit codes: 0 the batch ran (aborted trials are results, not failures; so are the
``refused`` rows of a recording that fails ``sirius check``, which ``--force`` runs anyway);
2 bad input (a recording that cannot be read, a scenario file, an option or the
configuration); 130 interrupted.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from sirius_cli.batch import (
    CONTROLLERS,
    ENGINES,
    ERROR,
    LOCK_STEP,
    NO_TRUE_PATH,
    REFUSED,
    ControllerSummary,
    TrialResult,
    evaluate,
    parse_controllers,
    summarise,
    write_csv,
    write_json,
)
from sirius_cli.commands.rendering import report_console
from sirius_cli.config import config_file, load_config
from sirius_cli.errors import BadInputError
from sirius_cli.outputs import probe, refuse_inputs
from sirius_cli.scenarios import Scenario, default_scenario, load_scenario

LABELS: dict[str, tuple[str, float, str]] = {
    "max_e_y": ("max |e_y|, cm", 100.0, ".2f"),
    "rms_e_y": ("RMS e_y, cm", 100.0, ".2f"),
    "max_e_phi": ("max |e_φ|, rad", 1.0, ".3f"),
    "duration": ("duration, s", 1.0, ".1f"),
    "jumps": ("jumps", 1.0, ".0f"),
    "mean_speed": ("mean speed, m/s", 1.0, ".3f"),
    "end_distance_odometry": ("end to start (odometry, last step), cm", 100.0, ".2f"),
    "end_distance_true": ("end to start (true, at rest), cm", 100.0, ".2f"),
    "max_deviation": ("max deviation from path, cm", 100.0, ".2f"),
}
"""Summary rows: label with unit, scale to that unit, number format."""


def scenarios_from(paths: Sequence[Path], trials: int | None, seed: int) -> list[Scenario]:
    """The parsed scenario files, or the default scenario (``trials`` seeds from ``seed``)."""
    if not paths:
        return [default_scenario(1 if trials is None else trials, seed)]
    return [load_scenario(path, trials, seed) for path in paths]


def _cell(value: float, scale: float, form: str) -> str:
    return format(value * scale, form) if math.isfinite(value) else "—"


def summary_table(summaries: Sequence[ControllerSummary]) -> Table:
    """Rows: metrics; one column per controller with "median / worst" cells."""
    table = Table(title="median / worst over each controller's trials")
    table.add_column("metric", no_wrap=True)
    for s in summaries:
        table.add_column(s.controller, justify="right", no_wrap=True)
    table.add_row("completed", *[f"{s.completed} of {s.trials}" for s in summaries])
    for metric, (label, scale, form) in LABELS.items():
        cells = [f"{_cell(s.median[metric], scale, form)} / "
                 f"{_cell(s.worst[metric], scale, form)}" for s in summaries]
        table.add_row(label, *cells)
    return table


def render(console: Console, results: Sequence[TrialResult], seconds: float) -> None:
    """The summary after a batch: counts, the table, and notes."""
    steps = sum(r.steps for r in results)
    rate = steps / seconds if seconds > 0 else math.inf
    fast = sum(1 for r in results if r.engine == LOCK_STEP)
    console.print(f"{len(results)} trials, {steps} control steps in {seconds:.1f} s "
                  f"({rate:,.0f} steps/s); {fast} in the lock-step engine, "
                  f"{len(results) - fast} in the per-trial loop")
    console.print(summary_table(summarise(results)))
    console.print(f"deviation measured against the {NO_TRUE_PATH}")
    refused = {r.recording: r.reason for r in results if r.outcome == REFUSED}
    for reason in refused.values():
        console.print(f"not run: {reason}")
    errors = [r for r in results if r.outcome == ERROR]
    if errors:
        console.print(f"[bold red]{len(errors)} trial(s) raised[/]: first: {errors[0].reason}")


@contextmanager
def _progress_bar() -> Iterator[Callable[[int, int], None] | None]:
    """A transient rich progress bar on a terminal's stderr; elsewhere no bar."""
    console = Console(stderr=True)
    if not console.is_terminal:
        yield None
        return
    columns = (TextColumn("trials"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    # drawn at each update rather than by a refresh thread: a process without other threads
    # can fork its workers (batch.pool_context), which start far faster
    with Progress(*columns, console=console, transient=True, auto_refresh=False) as bar:
        task = bar.add_task("trials", total=None)

        def update(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total, refresh=True)

        yield update


def _write(results: Sequence[TrialResult], output: Path) -> Path:
    if output.suffix.lower() == ".json":
        return write_json(results, output)
    return write_csv(results, output)


def command(
    recordings: Annotated[
        list[Path], typer.Argument(help="Recordings (.mcap) to replay.", show_default=False)
    ],
    scenarios: Annotated[
        list[Path] | None,
        typer.Option("--scenarios", "-s", help="Scenario TOML sweep, or a shipped one by name "
                     "(ideal, chairs); repeatable."),
    ] = None,
    trials: Annotated[
        int | None, typer.Option("--trials", "-n", help="Seeds per scenario point.")
    ] = None,
    controller: Annotated[
        str, typer.Option("--controller", help="Controllers, comma-separated.")
    ] = ",".join(CONTROLLERS),
    workers: Annotated[int, typer.Option("--workers", "-w", help="Parallel workers.")] = 1,
    seed: Annotated[int, typer.Option("--seed", min=0, help="Base seed of the trials.")] = 0,
    output: Annotated[
        Path | None, typer.Option("-o", "--output", help="Results file (.csv or .json).")
    ] = None,
    keep_logs: Annotated[
        Path | None, typer.Option("--keep-logs", help="Keep one run log per trial here.")
    ] = None,
    executor: Annotated[
        str, typer.Option("--executor", help="process or dask.")
    ] = "process",
    scheduler: Annotated[
        str | None, typer.Option("--scheduler", help="Dask scheduler address.")
    ] = None,
    config: Annotated[
        Path | None, typer.Option("--config", help="sirius TOML configuration.")
    ] = None,
    force: Annotated[
        bool, typer.Option("--force", help="Replay recordings that fail check.")
    ] = False,
    engine: Annotated[
        str, typer.Option("--engine", help="fleet (lock step, default) or loop (per trial).")
    ] = "fleet",
) -> None:
    """Replay recordings × scenarios × controllers on the simulated chair; summarise."""
    refuse_inputs([("-o", output)], [
        *(("recording", r) for r in recordings), *(("scenario file", s) for s in scenarios or []),
        ("config file", config_file(config))])
    if executor not in ("process", "dask"):
        raise BadInputError(f"--executor must be process or dask, not {executor!r}")
    if scheduler is not None and executor != "dask":
        raise BadInputError("--scheduler needs --executor dask")
    if workers < 1:
        raise BadInputError(f"--workers must be at least 1, not {workers}")
    if engine not in ENGINES:
        raise BadInputError(f"--engine must be {' or '.join(ENGINES)}, not {engine!r}")
    if output is not None:
        probe(output)  # an unwritable results file fails before the trials, touching nothing
    names = parse_controllers(controller)
    sweep = scenarios_from(scenarios or [], trials, seed)
    settings = load_config(config)
    started = time.perf_counter()
    with _progress_bar() as progress:
        results = evaluate(recordings, sweep, names, workers,
                           "dask" if executor == "dask" else "process", scheduler, seed,
                           keep_logs, config=settings, force=force, progress=progress,
                           engine="loop" if engine == "loop" else "fleet")
    console = report_console(120)  # on a pipe: room for three controllers
    render(console, results, time.perf_counter() - started)
    if output is not None:
        typer.echo(f"results: {_write(results, output)}")
    if keep_logs is not None:
        typer.echo(f"run logs: {keep_logs}")
