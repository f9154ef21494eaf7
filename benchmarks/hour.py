"""The one-hour fixtures of the file benchmarks: a candump capture and its recording.

``hour.log`` is an hour of the chair's bus as python-can's ``can.Logger`` writes a candump
``.log``: the encoder frames (``EncoderCounts``, 100 frames/s) of
:func:`check_speed.wheel_histories` — weaving curves, in-place turns, a stop every minute,
int32 counts that wrap — with a ``ChairStatus`` frame every 0.1 s among them (396,000
frames). ``hour.mcap`` is what ``sirius record --from-log hour.log`` makes of it: the
recorder's own decoding, decimation and writer (about 98,000 samples, 60 pieces).

Run: ``.venv/bin/python benchmarks/hour.py OUTDIR`` (writes both files there).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import can
from check_speed import HOUR, wheel_histories

from sirius_cli.config import RobotGeometry
from sirius_drivers.codec import ChairCodec, ChairState, ChairStatus

EPOCH = 1_760_000_000.0  # s: the capture's first timestamp (a Unix time, as candump writes)
STATUS_EVERY = 10  # encoder frames between two status frames: 10 Hz


def write_capture(path: Path) -> int:
    """Write the hour's candump ``.log`` with python-can; the number of frames written."""
    codec = ChairCodec()
    t, right, left = wheel_histories(RobotGeometry())
    count = 0
    with can.Logger(str(path)) as log:
        for k, (tk, nr, nl) in enumerate(zip(t.tolist(), right.tolist(), left.tolist(),
                                             strict=True)):
            stamp = EPOCH + tk
            log(codec.encode_counts(nr, nl, stamp))
            count += 1
            if k % STATUS_EVERY == 0:
                status = ChairStatus(ChairState.DRIVING, False, (k // STATUS_EVERY) % 256)
                log(codec.encode_status(status, stamp + 0.001))
                count += 1
    return count


def record(capture: Path, out: Path) -> None:
    """``sirius record --from-log CAPTURE -o OUT`` in a fresh interpreter."""
    subprocess.run([sys.executable, "-m", "sirius_cli", "record", "--from-log", str(capture),
                    "-o", str(out)], check=True, stdout=subprocess.DEVNULL)


def make(folder: Path) -> tuple[Path, Path]:
    """Both fixtures in ``folder``: (capture, recording)."""
    capture, recording = folder / "hour.log", folder / "hour.mcap"
    write_capture(capture)
    record(capture, recording)
    return capture, recording


if __name__ == "__main__":
    out = Path(sys.argv[1])
    out.mkdir(parents=True, exist_ok=True)
    log_file, mcap_file = make(out)
    print(f"{log_file} ({log_file.stat().st_size:,} bytes), {mcap_file} "
          f"({mcap_file.stat().st_size:,} bytes), {HOUR / 3600:.0f} h")
