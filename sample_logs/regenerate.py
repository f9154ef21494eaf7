"""Regenerate every sample recording from the drive script beside it.

Each ``NAME.toml`` here is driven on the in-process simulated chair (simulated time, no bus)
and recorded by ``sirius record`` into ``NAME.mcap``. The simulated chair is deterministic,
so the samples come out the same on every machine; only the recording's start time in its
metadata differs. ``tests/test_sample_logs.py`` regenerates them into a temporary folder and
compares the samples with the committed files.

Run: ``.venv/bin/python sample_logs/regenerate.py [OUTDIR]`` (default: this folder).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def scripts() -> list[Path]:
    """The drive scripts, in name order."""
    return sorted(HERE.glob("*.toml"))


def regenerate(out: Path) -> list[Path]:
    """Record every script into ``out``; return the recordings written."""
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for script in scripts():
        target = out / f"{script.stem}.mcap"
        subprocess.run(
            [sys.executable, "-m", "sirius_cli", "record", "--script", script.name,
             "-o", str(target.resolve())],
            check=True, cwd=HERE,
        )
        written.append(target)
    return written


if __name__ == "__main__":
    regenerate(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE)
