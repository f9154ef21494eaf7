"""Make the README's pictures with sirius itself, from a sample log.

Recovers ``sample_logs/five_pieces.mcap`` (the paper's Figs. 10-11 drive) on the simulated
chair, starting 3 cm and 3° off the path, and plots the run: ``docs/images/errors.png``
(the error traces, Fig. 10 style) and ``docs/images/xy.png`` (desired and real paths,
Fig. 11 style).

Run: ``.venv/bin/python docs/make_images.py [OUTDIR]`` (default ``docs/images``).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def sirius(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "sirius_cli", *args], check=True, cwd=ROOT)


def make(out: Path) -> list[Path]:
    """Write errors.png and xy.png into ``out``; return their paths."""
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp) / "five_pieces.run.mcap"
        sirius("replay", "sample_logs/five_pieces.mcap", "-o", str(run),
               "--initial-error", "0,0.03,0.05")
        sirius("plot", str(run), "--what", "all", "-o", tmp)
        made = []
        for kind in ("errors", "xy"):
            target = out / f"{kind}.png"
            shutil.copyfile(Path(tmp) / f"five_pieces.run.{kind}.png", target)
            made.append(target)
    return made


if __name__ == "__main__":
    make(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "images")
