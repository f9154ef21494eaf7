"""The ``sirius`` console script: signals are handled from the first line on (issue 16).

Importing the command line (typer, numpy, python-can, matplotlib's helpers) takes a few
hundred milliseconds; a Ctrl-C or SIGTERM in that time used to print a traceback. This
module imports nothing heavy: while the command line is imported, SIGINT and SIGTERM are
only noted (never cutting an import in half) — the command line and the subcommand's own
module, which the command line would otherwise import lazily — and one noted ends sirius with
the one line ``sirius: error: interrupted`` and exit 130
(:data:`sirius_cli.errors.EXIT_INTERRUPTED`). Then SIGTERM raises ``KeyboardInterrupt`` as
Ctrl-C does (so every command ends on it with the same line and code), and a command's own
handlers (record, sim, replay) take over while it runs.
A signal in the interpreter's own first ~50 ms, before this module runs, ends the process
by the signal's default action (no output; a shell shows 128 + the signal number).
"""

from __future__ import annotations

import signal

_CAUGHT: list[int] = []


def _note(signum: int, frame: object) -> None:
    """Only note the signal: an import is never cut in half (a ``KeyboardInterrupt`` inside
    a C extension's initialisation becomes an ``ImportError``)."""
    _CAUGHT.append(signum)


# Installed on import, before anything else runs: the console script imports this module
# first. main() puts the previous handlers back once the command line is imported.
_PREVIOUS = [(sig, signal.signal(sig, _note)) for sig in (signal.SIGINT, signal.SIGTERM)]

import contextlib  # noqa: E402  (after the handlers: these imports may be interrupted)
import importlib  # noqa: E402
import os  # noqa: E402
import sys  # noqa: E402
from typing import NoReturn  # noqa: E402

_INTERRUPTED = 130  # sirius_cli.errors.EXIT_INTERRUPTED, without importing anything

BLAS_THREADS = "OPENBLAS_NUM_THREADS"
"""One BLAS thread unless the user asks for more: numpy's OpenBLAS starts a pool of worker
threads on import that spin waiting for work, 0.055 s of CPU of every command on this
2-core machine (a third of numpy's import) for a pool sirius never uses — its linear
algebra is 3×3 solves and gemv on (n, 3) matrices, bit-identical on one thread, and the
batch engine runs in parallel by processes. Set before numpy is imported, and inherited
by a command's worker processes."""
os.environ.setdefault(BLAS_THREADS, "1")


def _terminate(signum: int, frame: object) -> None:
    raise KeyboardInterrupt("SIGTERM")


def _preload(argv: list[str]) -> None:
    """Import the subcommand's module now, while signals are only noted (the command line
    imports its commands lazily, and a signal must not cut that import in half either)."""
    name = next((a for a in argv if not a.startswith("-")), "")
    if not name.isidentifier():
        return
    with contextlib.suppress(ImportError):
        importlib.import_module(f"sirius_cli.commands.{name}")


def _quit_interrupted() -> NoReturn:
    """The one line and exit 130, without running anything more."""
    try:
        sys.stderr.write("sirius: error: interrupted\n")
        sys.stderr.flush()
    finally:
        os._exit(_INTERRUPTED)


def main() -> None:
    """Console-script entry point: :func:`sirius_cli.cli.run` with start-up signals handled."""
    try:
        from sirius_cli.cli import run  # noqa: PLC0415  (after the handlers are in place)

        _preload(sys.argv[1:])
        signal.signal(signal.SIGINT, _PREVIOUS[0][1])
        signal.signal(signal.SIGTERM, _terminate)  # as Ctrl-C; a command may install its own
        if _CAUGHT:
            _quit_interrupted()
        code = run()
        for sig in (signal.SIGINT, signal.SIGTERM):  # the work is done: a late signal
            signal.signal(sig, signal.SIG_IGN)  # does not change the exit code
    except KeyboardInterrupt:
        _quit_interrupted()
    with contextlib.suppress(KeyboardInterrupt, OSError):
        sys.stdout.flush()
        sys.stderr.flush()
    # The command has finished and closed what it opened: leave with its code now. Through
    # the interpreter's shutdown a signal that came during the command's last moments could
    # still surface as a KeyboardInterrupt and end the process by SIGINT instead (seen about
    # once in three SIGTERMs at 0.3 s of a real-time recording).
    os._exit(code)


if __name__ == "__main__":  # pragma: no cover
    main()
