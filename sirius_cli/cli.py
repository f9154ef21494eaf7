"""The ``sirius`` command line: parse options, call one core function, render the result.

Errors are turned into exit codes in exactly one place, :func:`run` (docs/design.md §10):
0 success, 1 violations found / replay aborted, 2 bad input or usage, 70 internal error,
130 interrupted. An unexpected exception (a bug) is one line too, with exit 70 (EX_SOFTWARE)
so it is never mistaken for bad input. ``--debug`` re-raises so the traceback shows.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import Annotated

import typer
from typer._click import exceptions as click_exceptions

import sirius_cli
from sirius_cli.commands.group import LazyCommand, LazyGroup
from sirius_cli.errors import EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_SOFTWARE, SiriusError
from sirius_cli.outputs import os_error_line


class _Commands(LazyGroup):
    """The subcommands in the order a user meets them, each imported only when used."""

    lazy = (
        LazyCommand("demo", "sirius_cli.commands.demo",
                    "Record, check, recover and plot a drive on the embedded simulated chair."),
        LazyCommand("record", "sirius_cli.commands.record",
                    "Record a drive's encoder counts into a recording (Δ_max rule, stop labels)."),
        LazyCommand("check", "sirius_cli.commands.check",
                    "Check that a recorded path may be recovered (curvature bounds, singular "
                    "points).", uses_python_can=False),
        LazyCommand("replay", "sirius_cli.commands.replay",
                    "Recover a recorded path in reverse with the paper's path follower."),
        LazyCommand("identify", "sirius_cli.commands.identify",
                    "Estimate the chair's motor lag, delay and limits; -o writes them for "
                    "--config."),
        LazyCommand("info", "sirius_cli.commands.info",
                    "Show what a sirius file or capture holds: kind, times, samples, outcome, "
                    "channels."),
        LazyCommand("export", "sirius_cli.commands.export",
                    "Export a recording or a run log as a ROS 2 bag (nav_msgs/Path, "
                    "PoseStamped, /tf)."),
        LazyCommand("plot", "sirius_cli.commands.plot",
                    "Plot a run log (errors, paths, inputs) or a recording (path, singular "
                    "points)."),
        LazyCommand("sim", "sirius_cli.commands.sim",
                    "Run the simulated chair in real time on a CAN bus (Ctrl-C or SIGTERM to "
                    "stop)."),
        LazyCommand("drive", "sirius_cli.commands.drive",
                    "Send a drive script's wheel-speed commands on a CAN bus, in real time."),
        LazyCommand("batch", "sirius_cli.commands.batch",
                    "Replay recordings × scenarios × controllers on the simulated chair; "
                    "summarise."),
    )


app = typer.Typer(
    cls=_Commands,
    name="sirius",
    help="Record a wheelchair's drive from its wheel encoders and recover it in reverse.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)


@dataclass
class _State:
    debug: bool = False


STATE = _State()


def _version(value: bool) -> None:
    if value:
        typer.echo(f"sirius {sirius_cli.__version__}")  # looked up only here
        raise typer.Exit()


@app.callback()
def _root(
    debug: Annotated[
        bool, typer.Option("--debug", help="Show the full traceback of an error.")
    ] = False,
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_version, is_eager=True, help="Print the version and exit."
        ),
    ] = False,
) -> None:
    """sirius: record, check, replay and plot differential-drive paths."""
    STATE.debug = debug




def _fail(message: str, code: int) -> int:
    typer.echo(f"sirius: error: {message}", err=True)
    return code


def run(argv: list[str] | None = None) -> int:
    """Run the app on ``argv`` and return the exit code; the one error-to-code mapping."""
    STATE.debug = "--debug" in (argv if argv is not None else sys.argv[1:])
    try:
        # ``obj=run``: a command that runs other commands (``demo``) gets this runner from its
        # context instead of importing this module, which imports it.
        result = app(args=argv, prog_name="sirius", standalone_mode=False, obj=run)
    except SiriusError as exc:
        if STATE.debug:
            raise
        return _fail(str(exc), exc.exit_code)
    except typer.Abort:
        return _fail("interrupted", EXIT_INTERRUPTED)
    except click_exceptions.ClickException as exc:
        exc.show()
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:  # outside click's own handling (a signal in a finally)
        return _fail("interrupted", EXIT_INTERRUPTED)
    except OSError as exc:  # no space, name too long, permission, exists: a line naming it
        if STATE.debug:
            raise
        return _fail(os_error_line(exc), EXIT_BAD_INPUT)
    except Exception as exc:  # a bug: one line, never a traceback; --debug shows it
        if STATE.debug:
            raise
        return _fail(f"internal error: {type(exc).__name__}: {exc} (--debug shows where)",
                     EXIT_SOFTWARE)
    # In non-standalone mode typer returns the code of an Exit, and turns Ctrl-C into 130.
    code = result if isinstance(result, int) else 0
    if code == EXIT_INTERRUPTED:
        _fail("interrupted", code)
    return code


def main() -> None:
    """Console-script entry point."""
    sys.exit(run())
