"""``sirius demo``: record, check, recover and plot a drive on the embedded simulated chair.

No bus, no root, no kernel module: the drive script moves the in-process simulated chair in
simulated time. The demo runs the same subcommands a user would type — it prints each one
before running it, so it doubles as a tour of the workflow — and writes everything into one
folder:

``drive.mcap``
    the recording (``sirius record --script bathroom``);
``check.json``
    the uniqueness check (``sirius check``);
``run.mcap``
    the recovery's run log (``sirius replay``, started 3 cm and 3° off the path so the
    controller has something to correct);
``run.errors.png``, ``run.xy.png``, ``run.inputs.png``, ``run.csv``, ``drive.xy.png``
    the pictures and the table (``sirius plot``).

Exit code: 0 when every step succeeded, else the failing step's own code.
"""

from __future__ import annotations

import json
import math
import shlex
from collections.abc import Callable
from pathlib import Path
from typing import Annotated

import typer

from sirius_cli.logs import read_run_log

INITIAL_ERROR = "0,0.03,0.05"  # e_x, e_y (m), e_phi (rad): start 3 cm and about 3° off
INITIAL_ERROR_TEXT = "3 cm and 3°"


def steps(out: Path, script: str) -> list[list[str]]:
    """The sirius command lines the demo runs, in order."""
    drive, run_log = out / "drive.mcap", out / "run.mcap"
    return [
        ["record", "--script", script, "-o", str(drive)],
        ["check", str(drive), "--json", str(out / "check.json")],
        ["replay", str(drive), "-o", str(run_log), "--initial-error", INITIAL_ERROR],
        ["plot", str(run_log), "--what", "all", "-o", str(out)],
        ["plot", str(run_log), "--format", "csv", "-o", str(out / "run.csv")],
        ["plot", str(drive), "-o", str(out / "drive.xy.png")],
    ]


def summary(out: Path) -> list[str]:
    """The figures worth a glance, read back from the files the demo wrote."""
    log = read_run_log(out / "run.mcap")
    report = json.loads((out / "check.json").read_text())
    rest = log.truth[-1]  # the simulated chair's true pose where it came to rest
    jumps = sum(1 for e in log.events if e.kind == "jump")
    return [
        f"recorded {report['samples']} samples in {len(report['pieces'])} pieces; "
        f"check: {'ok' if report['ok'] else 'violations'}",
        f"recovery {log.meta['outcome']} from {INITIAL_ERROR_TEXT} off the path: {jumps} "
        f"jump(s), max |e_y| {max(abs(s.e_y) for s in log.states) * 100:.2f} cm, came to rest "
        f"{math.hypot(rest.x, rest.y) * 100:.1f} cm from where the drive began (true pose)",
    ]


def run_demo(out: Path, script: str, sirius: Runner) -> int:
    """Run the demo's steps with ``sirius`` (the CLI's own runner); the first failing code."""
    out.mkdir(parents=True, exist_ok=True)
    for args in steps(out, script):
        typer.echo(f"\n$ sirius {shlex.join(args)}")
        code = sirius(args)
        if code != 0:
            typer.echo(f"demo: step 'sirius {args[0]}' failed (exit {code})", err=True)
            return code
    typer.echo("")
    for line in summary(out):
        typer.echo(line)
    typer.echo(f"everything is in {out}/ — open run.errors.png and run.xy.png")
    return 0


Runner = Callable[[list[str]], int]
"""The CLI's own runner: ``sirius`` arguments in, the exit code out."""


def _runner(ctx: typer.Context) -> Runner:
    """The runner the CLI handed down in the context (``ctx.obj``): commands never import
    the CLI module, which imports them."""
    runner = ctx.obj
    if not callable(runner):
        raise RuntimeError("sirius demo needs the CLI's runner in ctx.obj (run it via sirius)")
    return runner  # type: ignore[no-any-return]  # click types obj as Any


def command(
    ctx: typer.Context,
    output: Annotated[
        Path, typer.Option("-o", "--output", help="Folder for everything the demo writes.")
    ] = Path("demo-out"),
    script: Annotated[
        str, typer.Option("--script", help="Drive script: a file or a shipped name.")
    ] = "bathroom",
) -> None:
    """Record, check, recover and plot a drive on the embedded simulated chair."""
    code = run_demo(output, script, _runner(ctx))
    if code != 0:
        raise typer.Exit(code)
