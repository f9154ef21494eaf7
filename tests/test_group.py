"""The command group: lazy imports, the listed summaries, flags shown as flags, completion."""

from __future__ import annotations

import importlib
import inspect
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from sirius_cli.cli import _Commands, run

NAMES = [entry.name for entry in _Commands.lazy]


def _sirius(args: list[str], env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "sirius_cli", *args], capture_output=True,
                          text=True, check=False, env={**os.environ, "COLUMNS": "200",
                                                       **(env or {})})


@pytest.mark.parametrize("entry", _Commands.lazy, ids=lambda e: e.name)
def test_the_listed_summary_is_the_commands_docstring(entry: object) -> None:
    module = importlib.import_module(entry.module)  # type: ignore[attr-defined]
    first = inspect.getdoc(module.command).split("\n\n")[0].replace("\n", " ")  # type: ignore[union-attr]
    assert entry.summary == first  # type: ignore[attr-defined]


def test_help_and_version_import_no_command_module() -> None:
    probe = (
        "import sys\nfrom sirius_cli.cli import run\n"
        "for args in (['--help'], ['--version']):\n    run(args)\n"
        "loaded = sorted(m for m in sys.modules if m.startswith('sirius_cli.commands.')"
        " and m not in ('sirius_cli.commands.group', 'sirius_cli.commands.options'))\n"
        "print('LOADED', loaded, 'numpy' in sys.modules, file=sys.stderr)\n"
    )
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          check=True)
    assert "LOADED [] False" in done.stderr
    for name in NAMES:
        assert re.search(rf"^\W*{name}\s", done.stdout, re.M), name


def _help(args: list[str], capsys: pytest.CaptureFixture[str],
          monkeypatch: pytest.MonkeyPatch) -> str:
    monkeypatch.setenv("COLUMNS", "200")
    assert run([*args, "--help"]) == 0
    return capsys.readouterr().out


@pytest.mark.parametrize("name", ["", *NAMES])
def test_help_shows_flags_as_flags_and_swallows_no_default(
        name: str, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    text = _help([name] if name else [], capsys, monkeypatch)
    assert "<bool>" not in text
    assert not re.search(r"\w \.[\s│]", text), "a [default: …] was taken for markup"


def test_defaults_are_shown(capsys: pytest.CaptureFixture[str],
                            monkeypatch: pytest.MonkeyPatch) -> None:
    plot = _help(["plot"], capsys, monkeypatch)
    assert "[default: (next to FILE)]" in plot
    assert "[default: (from -o, else png)]" in plot
    replay = _help(["replay"], capsys, monkeypatch)
    assert "[default: (NAME.run.mcap beside the recording)]" in replay
    assert "[default: (0.4)]" in replay  # K_mov, from the configuration's Gains


def test_a_command_runs_after_being_listed(capsys: pytest.CaptureFixture[str]) -> None:
    assert run(["--help"]) == 0
    assert run(["record", "--help"]) == 0
    assert "--from-log" in capsys.readouterr().out


@pytest.mark.slow
def test_completion_completes_commands_and_a_lazy_commands_options() -> None:
    names = _sirius([], env={"_SIRIUS_COMPLETE": "complete_bash", "COMP_WORDS": "sirius re",
                             "COMP_CWORD": "1"})
    assert names.stdout.split() == ["record", "replay"]
    options = _sirius([], env={"_SIRIUS_COMPLETE": "complete_bash",
                               "COMP_WORDS": "sirius record --fr", "COMP_CWORD": "2"})
    assert options.stdout.split() == ["--from-log"]


def test_install_completion_writes_the_shell_script(tmp_path: Path) -> None:
    # the shell is the one sirius runs under (typer detects it from the parent process)
    command = f"{sys.executable} -m sirius_cli --install-completion"
    done = subprocess.run(["bash", "-c", command], capture_output=True, text=True, check=False,
                          env={**os.environ, "HOME": str(tmp_path)})
    assert done.returncode == 0, done.stderr
    scripts = list(tmp_path.rglob("sirius*"))
    assert scripts and "_SIRIUS_COMPLETE" in scripts[0].read_text()
    assert str(scripts[0].relative_to(tmp_path)) in (tmp_path / ".bashrc").read_text()


def test_a_command_imports_no_pydantic(tmp_path: Path) -> None:
    # typer 0.29 and later import pydantic to coerce options: 0.09 s of every command's start
    probe = ("import sys; sys.argv = ['sirius', 'check', '--eps', '0.1', 'missing.mcap']\n"
             "from sirius_cli.cli import run\n"
             "code = run()\n"
             "print(code, 'pydantic' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          check=False, cwd=tmp_path)
    assert done.stdout.split() == ["2", "False"], done.stderr


def test_python_cans_parse_warnings_stay_off_the_terminal(tmp_path: Path) -> None:
    """A capture line python-can's TRC reader cannot split is logged as a warning, which
    logging's last-resort handler would print beside sirius's own one line."""
    capture = tmp_path / "bad.trc"
    capture.write_text(";$FILEVERSION=2.1\n;$STARTTIME=45000.0\n;$COLUMNS=N,O,T,I,d,l,D\n;\n"
                       "      1         0.000 DT 0123 Rx 2 00 00\n"
                       "      2        10.000 DT\n")
    done = _sirius(["record", "--from-log", str(capture), "-o", str(tmp_path / "r.mcap")])
    assert done.returncode == 2
    assert done.stderr.splitlines() == [
        f"sirius: error: {capture}: no encoder frame of the chair (EncoderCounts, 0x181) in the "
        "capture (1 frame(s) of other ids); nothing recorded"]

