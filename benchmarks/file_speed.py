"""Benchmark: reading, checking and converting an hour's recording (issue 18).

The fixtures (:mod:`hour`): an hour's candump capture of the chair's bus written by
python-can (396,000 frames), and the recording ``sirius record --from-log`` makes of it
(98,552 samples, 60 pieces). A copy of the recording without its ``sirius.samples`` block,
as sirius wrote recordings before the block, is the old-file case.

Measured, each the best of ``ROUNDS`` interleaved rounds (this 2-core machine is shared):

* ``sirius check`` of the recording: CPU (user + system) of the whole process, imports
  included, target ≤ 0.5 s; beside it, in the same run, the interpreter with numpy alone
  (the floor any numpy command pays; with OpenBLAS's default thread pool and with the one
  thread sirius asks for, :data:`sirius_cli.entry.BLAS_THREADS`), the interpreter with the
  command line's third-party stack (numpy on one BLAS thread, typer and rich; typer is held
  below 0.29, which imports pydantic for every option),
  the same check of the old file, and the same check with sirius's bytecode cached, as an
  installed package has it (this environment sets ``PYTHONDONTWRITEBYTECODE``, and an
  editable install has no bytecode: every run compiles sirius's modules). The reports
  must be identical (the path of the file aside).
* reading it (``read_recording``, in process): target ≤ 0.05 s; baselines the mcap
  library's own linear read of the same file (``make_reader(...).iter_messages()``, no
  decoding) and the old file through the same reader (per-sample messages).
* ``load_path`` — what ``sirius batch`` and ``sirius replay`` do to a recording (read, build
  the path), and ``sirius plot`` too (it calls the same ``read_recording``).
* ``sirius record --from-log`` of the capture: CPU of the whole process; baseline
  ``python -m can.logconvert`` of the same capture to a candump ``.log`` (python-can's own
  reader and writer), target ratio ≤ 1.0. python-can loads the reader and writer plugins
  of the installed packages, sirius's among them (numpy): the baseline runs on one BLAS
  thread as sirius does (and, beside it, with OpenBLAS's default pool, as a user runs it).

With ``--before TREE`` (a source tree of an earlier sirius, e.g. ``git worktree add
/tmp/before main``), the same rounds also time that tree's ``sirius check`` of the same
files, without and with bytecode, run from its sources (``PYTHONPATH``): before and after
from one run, interleaved; the reports must be identical to the current ones too.

Run: ``.venv/bin/python benchmarks/file_speed.py [--before TREE] [--rounds N]``
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

from hour import make
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from sirius_cli.config import SiriusConfig
from sirius_cli.logs import CHUNK_SIZE, read_recording

ROUNDS = 5
SIRIUS = [sys.executable, "-m", "sirius_cli"]


def tree_env(env: dict[str, str], tree: Path) -> dict[str, str]:
    """``env`` with the source tree ``tree``'s packages first on the path (sirius_cli and
    the drivers, as its editable install would find them; run in ``tree``, whose
    ``python -m`` puts it first anyway)."""
    return {**env, "PYTHONPATH": os.pathsep.join((str(tree), str(tree / "drivers")))}


STACK = "import numpy, typer, rich.console, rich.table, typer.core"
"""What every ``sirius`` command with options imports before sirius does anything."""


BLAS_DEFAULT = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
"""The environment without a BLAS thread setting: sirius's own choice, or OpenBLAS's."""
ONE_THREAD = {**BLAS_DEFAULT, "OPENBLAS_NUM_THREADS": "1"}


def child_cpu(args: list[str], env: dict[str, str] | None = None,
              cwd: Path | None = None) -> tuple[float, str]:
    """CPU seconds (user + system) of one child process, and its standard output."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    done = subprocess.run(args, capture_output=True, text=True, check=False,
                          env=BLAS_DEFAULT if env is None else env, cwd=cwd)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode not in (0, 1):
        raise SystemExit(f"{' '.join(args)} failed: {done.stderr}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, done.stdout


def cpu_of(work: Callable[[], object]) -> float:
    """CPU seconds of ``work()`` in this process."""
    start = time.process_time()
    work()
    return time.process_time() - start


def without_block(src: Path, dst: Path) -> Path:
    """The recording as sirius wrote it before the block: the same records, no attachment."""
    with src.open("rb") as stream, dst.open("wb") as out:
        reader = make_reader(stream)
        writer = Writer(out, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        header = reader.get_header()
        writer.start(profile=header.profile, library=header.library)
        for record in reader.iter_metadata():
            writer.add_metadata(record.name, record.metadata)
        ids: dict[int, int] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if channel.id not in ids:
                sid = writer.register_schema(schema.name, schema.encoding, schema.data)
                ids[channel.id] = writer.register_channel(channel.topic,
                                                          channel.message_encoding, sid)
            writer.add_message(ids[channel.id], message.log_time, message.data,
                               message.publish_time)
        writer.finish()
    return dst


def bytecode_env(prefix: Path, base: dict[str, str] | None = None,
                 cwd: Path | None = None) -> dict[str, str]:
    """The environment (``base``, default :data:`BLAS_DEFAULT`) with bytecode written and
    read under ``prefix`` (the first check run writes it; the worktree stays clean)."""
    env = {k: v for k, v in (base or BLAS_DEFAULT).items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPYCACHEPREFIX"] = str(prefix)
    subprocess.run([*SIRIUS, "check", "--help"], env=env, capture_output=True, check=True,
                   cwd=cwd)
    return env


def mcap_linear_read(path: Path) -> int:
    """The mcap library's own linear read of every message (no decoding)."""
    with path.open("rb") as stream:
        return sum(1 for _ in make_reader(stream).iter_messages(log_time_order=False))


def best(rounds: list[dict[str, float]], key: str) -> float:
    return min(r[key] for r in rounds)


class Fixtures(NamedTuple):
    """The files and environments of one run."""

    folder: Path
    capture: Path
    recording: Path
    old: Path
    cached: dict[str, str]
    before: tuple[Path, dict[str, str], dict[str, str]] | None
    """The earlier tree and its environments (from sources, bytecode cached), or ``None``."""


def check_cpu(path: Path, env: dict[str, str] | None, reports: set[str],
              cwd: Path | None = None) -> float:
    """CPU of ``sirius check path`` in ``env`` (run in ``cwd``); its report (file name
    aside) into ``reports``."""
    cpu, out = child_cpu([*SIRIUS, "check", str(path)], env, cwd)
    reports.add(out.replace(str(path), "FILE"))
    return cpu


def one_round(f: Fixtures, reports: set[str]) -> dict[str, float]:
    """Every figure once, interleaved."""
    from sirius_cli.batch import load_path  # noqa: PLC0415

    config = SiriusConfig()
    r: dict[str, float] = {}
    r["numpy"], _ = child_cpu([sys.executable, "-c", "import numpy"])
    r["numpy_1"], _ = child_cpu([sys.executable, "-c", "import numpy"], ONE_THREAD)
    r["stack"], _ = child_cpu([sys.executable, "-c", STACK], ONE_THREAD)
    r["check"] = check_cpu(f.recording, None, reports)
    r["check_old"] = check_cpu(f.old, None, reports)
    r["check_cached"] = check_cpu(f.recording, f.cached, reports)
    if f.before is not None:
        tree, env, cached = f.before
        r["before"] = check_cpu(f.recording, env, reports, tree)
        r["before_cached"] = check_cpu(f.recording, cached, reports, tree)
    r["read"] = cpu_of(lambda: read_recording(f.recording))
    r["read_old"] = cpu_of(lambda: read_recording(f.old))
    r["mcap_read"] = cpu_of(lambda: mcap_linear_read(f.recording))
    r["load_path"] = cpu_of(lambda: load_path(f.recording, config))
    r["record"], _ = child_cpu([*SIRIUS, "record", "--from-log", str(f.capture), "-o",
                                str(f.folder / "again.mcap")])
    again = str(f.folder / "again.log")
    r["logconvert"], _ = child_cpu([sys.executable, "-m", "can.logconvert", str(f.capture),
                                    again], ONE_THREAD)  # it loads sirius's plugins: numpy
    r["logconvert_pool"], _ = child_cpu([sys.executable, "-m", "can.logconvert",
                                         str(f.capture), again])
    return r


def report(rounds: list[dict[str, float]], reports: set[str], before: Path | None) -> None:
    """Print the best of the rounds against the targets."""
    check, read, rec = best(rounds, "check"), best(rounds, "read"), best(rounds, "record")
    conv = best(rounds, "logconvert")
    print(f"sirius check (CPU, whole process): {check:7.3f} s   target ≤ 0.5 s: "
          f"{'met' if check <= 0.5 else 'MISSED'}")
    print(f"  baseline: python -c 'import numpy' {best(rounds, 'numpy'):.3f} s (one BLAS "
          f"thread: {best(rounds, 'numpy_1'):.3f} s); the CLI's "
          f"third-party stack {best(rounds, 'stack'):.3f} s; check of the old file "
          f"{best(rounds, 'check_old'):.3f} s; with sirius's bytecode cached "
          f"{best(rounds, 'check_cached'):.3f} s")
    if before is not None:
        print(f"  before ({before}, the same rounds): {best(rounds, 'before'):.3f} s, "
              f"with its bytecode cached {best(rounds, 'before_cached'):.3f} s")
    print(f"  reports identical (both files, bytecode or not"
          f"{', before and now' if before is not None else ''}): {len(reports) == 1}")
    print(f"read_recording (CPU):              {read:7.3f} s   target ≤ 0.05 s: "
          f"{'met' if read <= 0.05 else 'MISSED'}")
    print(f"  baseline: mcap's linear read {best(rounds, 'mcap_read'):.3f} s "
          f"(ratio {best(rounds, 'mcap_read') / read:.1f}x); the old file "
          f"{best(rounds, 'read_old'):.3f} s")
    print(f"load_path (batch, replay; plot reads the same way): "
          f"{best(rounds, 'load_path'):.3f} s")
    print(f"record --from-log (CPU):           {rec:7.3f} s   can.logconvert {conv:.3f} s"
          f"   ratio {rec / conv:.2f}x, target ≤ 1.0: {'met' if rec <= conv else 'MISSED'}")
    print(f"  can.logconvert with OpenBLAS's default thread pool (as a user runs it): "
          f"{best(rounds, 'logconvert_pool'):.3f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", type=Path, help="an earlier sirius source tree to time "
                        "`sirius check` of in the same rounds")
    parser.add_argument("--rounds", type=int, default=ROUNDS)
    args = parser.parse_args()
    print("load average (1, 5, 15 min): {:.2f} {:.2f} {:.2f} on {} cores".format(
        *os.getloadavg(), os.cpu_count()))
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        capture, recording = make(folder)
        old = without_block(recording, folder / "old.mcap")
        samples = len(read_recording(recording).samples)
        print(f"fixtures: {capture.name} {capture.stat().st_size / 1e6:.1f} MB, "
              f"{recording.name} {recording.stat().st_size / 1e6:.2f} MB ({samples:,} samples),"
              f" old.mcap {old.stat().st_size / 1e6:.2f} MB (no block)")
        before = None
        if args.before is not None:
            tree = args.before.resolve()
            env = tree_env(BLAS_DEFAULT, tree)
            before = tree, env, bytecode_env(folder / "pycache-before", env, tree)
        fixtures = Fixtures(folder, capture, recording, old, bytecode_env(folder / "pycache"),
                            before)
        reports: set[str] = set()
        rounds = [one_round(fixtures, reports) for _ in range(args.rounds)]
        report(rounds, reports, args.before)
    print("load average (1, 5, 15 min): {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))


if __name__ == "__main__":
    main()
