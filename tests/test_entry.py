"""Signals at any moment of start-up: one line, exit 130, never a traceback (issue 16)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

SIRIUS = [sys.executable, "-m", "sirius_cli"]


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("delay", [0.2, 0.3, 0.45, 0.6])
def test_a_signal_during_start_up_is_one_line_and_130(tmp_path: Path, sig: int,
                                                      delay: float) -> None:
    env = {**os.environ, "CAN_CONFIG": '{"clock": "real"}'}  # a slow, real-time recording
    proc = subprocess.Popen([*SIRIUS, "record", "--script", "corridor", "-o",
                             str(tmp_path / "o.mcap")], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    time.sleep(delay)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=30)
    assert "Traceback" not in err and "Error" not in err.replace("error:", ""), err
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "sirius: error: interrupted"


def test_the_console_script_is_the_signal_safe_entry() -> None:
    import tomllib  # noqa: PLC0415

    project = tomllib.loads((Path(__file__).parent.parent / "pyproject.toml").read_text())
    assert project["project"]["scripts"]["sirius"] == "sirius_cli.entry:main"


def test_numpy_starts_no_blas_threads_unless_asked() -> None:
    """OpenBLAS's idle pool spins for 0.055 s of CPU at every start (issue 18); a user's own
    OPENBLAS_NUM_THREADS stands."""
    probe = ("import os, sirius_cli.entry, numpy\n"
             "print(os.environ['OPENBLAS_NUM_THREADS'], len(os.listdir('/proc/self/task')))")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          check=True, env=env)
    assert done.stdout.split() == ["1", "1"]
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          check=True, env={**env, "OPENBLAS_NUM_THREADS": "2"})
    assert done.stdout.split()[0] == "2"
