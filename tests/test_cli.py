"""The CLI core: version, help, and the one mapping from errors to exit codes."""

from __future__ import annotations

import subprocess
import sys

import pytest
from typer.testing import CliRunner

from sirius_cli import __version__, errors
from sirius_cli.cli import app, main, run

RUNNER = CliRunner()


def test_version() -> None:
    result = RUNNER.invoke(app, ["--version"])
    assert result.exit_code == 0
    assert result.output.strip() == f"sirius {__version__}"


def test_help_lists_options() -> None:
    result = RUNNER.invoke(app, ["--help"])
    assert result.exit_code == 0
    assert "--debug" in result.output


def test_unknown_command_is_a_usage_error() -> None:
    assert run(["no-such-command"]) == 2


@pytest.mark.slow
def test_console_script_runs_as_a_module() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "sirius_cli", "--version"], capture_output=True, text=True,
        check=False,
    )
    assert done.returncode == 0
    assert __version__ in done.stdout


def _raise(kind: str) -> None:
    exceptions: dict[str, BaseException] = {
        "bad": errors.FileFormatError("drive.mcap", "not an MCAP file"),
        "violation": errors.ViolationError("2 violations"),
        "interrupt": KeyboardInterrupt(),
        "bug": ZeroDivisionError("bug"),
    }
    raise exceptions[kind]


app.command("raise-for-test", hidden=True)(_raise)


@pytest.mark.parametrize(
    ("kind", "code", "line"),
    [
        ("bad", 2, "sirius: error: drive.mcap: not an MCAP file"),
        ("violation", 1, "sirius: error: 2 violations"),
        ("interrupt", 130, "sirius: error: interrupted"),
    ],
)
def test_errors_become_one_line_and_an_exit_code(
    kind: str, code: int, line: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert run(["raise-for-test", kind]) == code
    err = capsys.readouterr().err
    assert err.strip() == line
    assert "Traceback" not in err


def test_debug_shows_the_traceback() -> None:
    with pytest.raises(errors.FileFormatError):
        run(["--debug", "raise-for-test", "bad"])


def test_a_bug_is_one_line_and_debug_shows_it(capsys: pytest.CaptureFixture[str]) -> None:
    assert run(["raise-for-test", "bug"]) == errors.EXIT_SOFTWARE == 70  # not bad input's 2
    err = capsys.readouterr().err
    assert err.strip() == (
        "sirius: error: internal error: ZeroDivisionError: bug (--debug shows where)"
    )
    with pytest.raises(ZeroDivisionError):
        run(["--debug", "raise-for-test", "bug"])


def test_the_console_script_exits_70_on_a_bug(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(sys, "argv", ["sirius", "raise-for-test", "bug"])
    with pytest.raises(SystemExit) as exited:
        main()
    assert exited.value.code == 70
    assert capsys.readouterr().err.count("\n") == 1  # its one line
