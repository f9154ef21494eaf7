"""The ``sirius`` command line: parse options, call one core function, render the result.

Errors are turned into exit codes in exactly one place, :func:`run` (DESIGN §10):
0 success, 1 violations found / replay aborted, 2 bad input or usage, 130 interrupted.
An unexpected exception (a bug) is one line too, with exit 2. ``--debug`` re-raises so the
traceback shows.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import Annotated

import typer
from typer._click import exceptions as click_exceptions

from sirius_cli import __version__
from sirius_cli.errors import EXIT_BAD_INPUT, EXIT_INTERRUPTED, SiriusError

app = typer.Typer(
    name="sirius",
    help="Record a wheelchair's drive from its wheel encoders and recover it in reverse.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


@dataclass
class _State:
    debug: bool = False


STATE = _State()


def _version(value: bool) -> None:
    if value:
        typer.echo(f"sirius {__version__}")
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


def _register_commands() -> None:
    """Attach each subcommand module's command to the app, in the order a user meets them."""
    from sirius_cli.commands import (  # noqa: PLC0415  (commands import lazily)
        batch,
        check,
        demo,
        drive,
        identify,
        plot,
        record,
        replay,
        sim,
    )

    app.command("demo")(demo.command)
    app.command("record")(record.command)
    app.command("check")(check.command)
    app.command("replay")(replay.command)
    app.command("plot")(plot.command)
    app.command("sim")(sim.command)
    app.command("drive")(drive.command)
    app.command("batch")(batch.command)
    app.command("identify")(identify.command)


_register_commands()


def _fail(message: str, code: int) -> int:
    typer.echo(f"sirius: error: {message}", err=True)
    return code


def run(argv: list[str] | None = None) -> int:
    """Run the app on ``argv`` and return the exit code; the one error-to-code mapping."""
    STATE.debug = "--debug" in (argv if argv is not None else sys.argv[1:])
    try:
        result = app(args=argv, prog_name="sirius", standalone_mode=False)
    except SiriusError as exc:
        if STATE.debug:
            raise
        return _fail(str(exc), exc.exit_code)
    except typer.Abort:
        return _fail("interrupted", EXIT_INTERRUPTED)
    except click_exceptions.ClickException as exc:
        exc.show()
        return EXIT_BAD_INPUT
    except Exception as exc:  # a bug: one line, never a traceback; --debug shows it
        if STATE.debug:
            raise
        return _fail(f"internal error: {type(exc).__name__}: {exc} (--debug shows where)",
                     EXIT_BAD_INPUT)
    # In non-standalone mode typer returns the code of an Exit, and turns Ctrl-C into 130.
    code = result if isinstance(result, int) else 0
    if code == EXIT_INTERRUPTED:
        _fail("interrupted", code)
    return code


def main() -> None:
    """Console-script entry point."""
    sys.exit(run())
