"""``-`` as a file name: standard output where a file is written, standard input where read.

Writers in sirius take a path (MCAP writers seek, figures are saved by name), so ``-``
goes through a private temporary file: an output is copied to standard output only once
it is complete (a failed command prints nothing there), an input is copied from standard
input first. The temporary file keeps the suffix the command needs (``.png``, ``.mcap``).
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager, redirect_stdout
from pathlib import Path
from typing import BinaryIO, Final

from sirius_cli.errors import FileFormatError

STD: Final = "-"
"""The file name that means standard output (written) or standard input (read)."""
STDIN_NAME: Final = "<stdin>"
"""How messages name a file read from standard input."""


def is_std(path: Path | str | None) -> bool:
    """Whether ``path`` is ``-``."""
    return path is not None and str(path) == STD


def _stdout() -> BinaryIO:
    return sys.stdout.buffer


def _stdin() -> BinaryIO:
    return sys.stdin.buffer


@contextmanager
def output_path(path: Path, suffix: str = "") -> Iterator[Path]:
    """The path to write to; for ``-`` a temporary file sent to standard output at the end.

    While the block runs, what the command prints for a person goes to standard error, so
    that standard output carries the file alone. The file is sent when the block ends, or is
    interrupted (Ctrl-C: a file output would be kept too); after an error, nothing is sent.
    """
    if not is_std(path):
        yield path
        return
    with tempfile.TemporaryDirectory(prefix="sirius-stdout-") as folder:
        target = Path(folder) / f"stdout{suffix}"
        try:
            with redirect_stdout(sys.stderr):
                yield target
        except KeyboardInterrupt:
            _send(target)
            raise
        _send(target)


def _send(done: Path) -> None:
    if not done.is_file():
        return
    out = _stdout()
    with done.open("rb") as file:
        shutil.copyfileobj(file, out)
    out.flush()


@contextmanager
def input_path(path: Path, suffix: str = "") -> Iterator[Path]:
    """The path to read; for ``-`` a temporary copy of standard input.

    A :class:`FileFormatError` about the copy names ``<stdin>``, not the temporary file.
    """
    if not is_std(path):
        yield path
        return
    with tempfile.TemporaryDirectory(prefix="sirius-stdin-") as folder:
        target = Path(folder) / f"stdin{suffix}"
        with target.open("wb") as copy:
            shutil.copyfileobj(_stdin(), copy)
        try:
            yield target
        except FileFormatError as exc:
            if exc.path != target:
                raise
            raise FileFormatError(STDIN_NAME, exc.problem) from None
