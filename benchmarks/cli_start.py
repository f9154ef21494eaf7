"""Benchmark: CPU time of ``sirius --help`` and ``sirius --version`` (target at most 0.25 s).

Each is a fresh interpreter (``python -m sirius_cli ...``), as a user's shell starts it; the
CPU time (user + system, of the child) is the best of five. In the same run, the baseline
is ``python -c pass``: the interpreter's own start, which no change to sirius can remove.
Printed: each command's CPU time, the baseline, the ratio to it, and what sirius adds.
A third line, ``sirius record --help``, shows one command's own imports (for reference,
no target).

Run: ``.venv/bin/python benchmarks/cli_start.py``
"""

from __future__ import annotations

import os
import subprocess
import sys

REPEATS = 5
TARGET_S = 0.25
CASES = {
    "python -c pass": ["-c", "pass"],
    "sirius --version": ["-m", "sirius_cli", "--version"],
    "sirius --help": ["-m", "sirius_cli", "--help"],
    "sirius record --help": ["-m", "sirius_cli", "record", "--help"],
}


def cpu_seconds(args: list[str]) -> float:
    """User + system CPU time of one child interpreter running ``args``, s."""
    before = os.times()
    subprocess.run([sys.executable, *args], check=True, stdout=subprocess.DEVNULL,
                   env={**os.environ, "COLUMNS": "100"})
    after = os.times()
    return (after.children_user - before.children_user) + (
        after.children_system - before.children_system)


def main() -> None:
    best = {name: min(cpu_seconds(args) for _ in range(REPEATS)) for name, args in CASES.items()}
    base = best["python -c pass"]
    print(f"baseline python -c pass: {base:.3f} s CPU (best of {REPEATS})")
    for name, seconds in best.items():
        if name == "python -c pass":
            continue
        verdict = "" if name.endswith("record --help") else (
            "  ok" if seconds <= TARGET_S else f"  OVER the {TARGET_S} s target")
        print(f"{name}: {seconds:.3f} s CPU, {seconds / base:.1f}× the baseline, "
              f"+{seconds - base:.3f} s{verdict}")


if __name__ == "__main__":
    main()
