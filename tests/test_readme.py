"""The README cannot rot: its commands are run here (or parsed, where they need a bus).

- The Quick start's test command is what ``.ci/run`` runs; its demo command is ``sirius demo``
  (run by tests/test_demo.py).
- Every ``sirius`` line in a ``sh`` block without a bus is run, in order, in a scratch folder.
- The bench lines need SocketCAN ``vcan0``, which this kernel lacks: they are parsed by the
  real command-line parser (every option must exist and take its value), and the same
  workflow runs across processes over ``udp_multicast`` in tests/test_sim_cli.py,
  tests/test_record_cli.py and tests/test_replay_cli.py.
- The Python example runs.
"""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from typer.main import get_command

from sirius_cli.cli import app, run

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text(encoding="utf-8")
BUS_WORDS = ("socketcan", "vcan0", "udp_multicast", "pcan", "kvaser")


def blocks(language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", README, re.S)


def sirius_lines() -> list[list[str]]:
    lines = []
    for block in blocks("sh"):
        for raw in block.splitlines():
            line = raw.split("  #")[0].strip()
            if line.startswith("sirius "):
                lines.append(shlex.split(line)[1:])
    return lines


def test_quick_start_is_two_commands_and_ci_runs_the_second() -> None:
    demo = re.search(r"<!-- quickstart-demo -->\s*```sh\n(.+?)\n```", README, re.S)
    test = re.search(r"<!-- quickstart-test -->\s*```sh\n(.+?)\n```", README, re.S)
    assert demo and test
    assert "\n" not in demo.group(1) and "\n" not in test.group(1)
    assert demo.group(1).endswith(".venv/bin/sirius demo")
    assert "pytest" in test.group(1)
    assert "quickstart-test" in (ROOT / ".ci" / "run").read_text()


def test_every_documented_subcommand_exists() -> None:
    group = get_command(app)
    commands = group.commands  # type: ignore[attr-defined]
    names = {name for name, command in commands.items() if not command.hidden}
    documented = set(re.findall(r"^\| `sirius (\w+)`", README, re.M))
    assert documented == names


BENCH_FILES = {"drive.mcap", "run.mcap"}  # written by the bench workflow


def needs_bench(args: list[str]) -> bool:
    """A line that needs a bus (or the files the bench workflow writes)."""
    return any(w in args for w in BUS_WORDS) or bool(BENCH_FILES & set(args))


@pytest.mark.parametrize("args", [a for a in sirius_lines() if needs_bench(a)], ids=shlex.join)
def test_bench_lines_parse(args: list[str]) -> None:
    group = get_command(app)
    context = group.make_context("sirius", ["--help"], resilient_parsing=True)
    command = group.get_command(context, args[0])  # type: ignore[attr-defined]
    assert command is not None, args[0]
    command.make_context(args[0], list(args[1:]), parent=context)  # raises on a bad option


@pytest.mark.slow
def test_the_no_bus_workflow_runs(tmp_path: Path) -> None:
    shutil.copytree(ROOT / "sample_logs", tmp_path / "sample_logs")
    runnable = [a for a in sirius_lines() if not needs_bench(a) and a[0] != "demo"]
    assert {a[0] for a in runnable} >= {"record", "check", "replay", "plot", "batch"}
    for args in runnable:
        done = subprocess.run([sys.executable, "-m", "sirius_cli", *args], cwd=tmp_path,
                              capture_output=True, text=True, check=False)
        assert done.returncode == 0, (args, done.stderr)


@pytest.mark.slow
def test_the_python_example_runs(monkeypatch: pytest.MonkeyPatch,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    (example,) = blocks("python")
    monkeypatch.chdir(ROOT)
    exec(compile(example, "README.md", "exec"), {})
    assert "pf" in capsys.readouterr().out


def test_the_version_runs() -> None:
    assert run(["--version"]) == 0
