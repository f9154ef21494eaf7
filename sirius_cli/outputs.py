"""Output files: never over an input, complete or not at all, one line for any OS error.

Every file sirius writes goes through this module (DESIGN §10, issue 16):

* :func:`refuse_inputs` — an output path that is one of the command's inputs (the same
  file by ``os.path.samefile``, so hard and symbolic links count, or the same resolved
  path) is refused with :class:`~sirius_cli.errors.BadInputError` (exit 2) before anything
  is opened for writing.
* :class:`Output` — the stream a writer writes into. ``atomic`` (the default for every
  file but a live recording) writes a hidden temporary file next to the target
  (``.NAME.XXXXXXXX.part``) and renames it into place in :meth:`Output.commit` after an
  fsync, so a failure — a full disk, a bad input found half-way, Ctrl-C — leaves the old
  file (or no file) and no leftovers. A *live* output (a recording from a bus, which must
  survive SIGKILL) is written in place and, unless ``overwrite``, never opened over an
  existing file.
* :func:`write_bytes`, :func:`write_text` — the same for whole-file writers (JSON, CSV,
  figures).
* :func:`os_error_line` — the one-line text of an :class:`OSError` (no space, name too
  long, permission denied, exists, …), naming the file.

The module prints nothing.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterable
from pathlib import Path
from typing import IO, Final

from sirius_cli.errors import BadInputError

PART_SUFFIX: Final = ".part"
"""Suffix of the temporary file an atomic output is written to."""
_NAME_KEEP: Final = 120  # characters of the target's name kept in the temporary name


def os_error_line(exc: OSError, path: str | os.PathLike[str] | None = None) -> str:
    """``"FILE: PROBLEM"`` for an OS error; the file is ``path``, else the error's own."""
    name = path if path is not None else (exc.filename if exc.filename is not None else None)
    problem = exc.strerror or str(exc) or type(exc).__name__
    return f"{os.fsdecode(name)}: {problem}" if name is not None else problem


def write_error(path: str | os.PathLike[str], exc: OSError) -> BadInputError:
    """The one error for an output that cannot be written (``FILE: cannot write: WHY``)."""
    return BadInputError(f"{os.fsdecode(path)}: cannot write: {exc.strerror or exc}")


# --------------------------------------------------------------------------- inputs


def same_file(a: Path, b: Path) -> bool:
    """Whether ``a`` and ``b`` name one file: ``os.path.samefile``, else equal real paths."""
    try:
        return os.path.samefile(a, b)
    except (OSError, ValueError):
        pass
    try:
        return os.path.realpath(a) == os.path.realpath(b)
    except (OSError, ValueError):
        return False


def refuse_inputs(
    outputs: Iterable[tuple[str, Path | None]], inputs: Iterable[tuple[str, Path | None]]
) -> None:
    """Refuse any output that names an input, before anything is written.

    Parameters
    ----------
    outputs
        ``(option, path)`` of each file the command will write (``None``: not written).
    inputs
        ``(what, path)`` of each file it reads (``None``: not given).

    Raises
    ------
    BadInputError
        ``OPTION PATH is the WHAT PATH: sirius never writes over an input``.
    """
    readable = [(what, path) for what, path in inputs if path is not None]
    for option, out in outputs:
        if out is None:
            continue
        for what, path in readable:
            if same_file(out, path):
                raise BadInputError(f"{option} {out} is the {what} {path}: sirius never "
                                    "writes over an input; choose another output name")


# --------------------------------------------------------------------------- outputs


def _part_name(target: Path) -> Path:
    name = target.name[:_NAME_KEEP]
    tag = os.urandom(4).hex()  # secrets.token_hex(4), without importing OpenSSL for it
    return target.with_name(f".{name}.{tag}{PART_SUFFIX}")


def create_error(path: str | os.PathLike[str], problem: str) -> BadInputError:
    """The one error for an output that cannot be created (``FILE: cannot create …``)."""
    return BadInputError(f"{os.fsdecode(path)}: cannot create the file: {problem}")


def _check_target(target: Path) -> None:
    if target.name in ("", ".", ".."):
        raise create_error(target, "not a file name")
    try:
        is_dir = target.is_dir()
    except OSError as exc:
        raise create_error(target, exc.strerror or str(exc)) from None
    if is_dir:
        raise create_error(target, "it is a directory")


def _special(target: Path) -> bool:
    """An existing target that is no regular file (``/dev/null``, a FIFO): written in place,
    never renamed over."""
    try:
        return target.exists() and not target.is_file() and not target.is_dir()
    except OSError:
        return False


def _exclusive(path: Path) -> IO[bytes]:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0),
                 0o666)
    return os.fdopen(fd, "wb")


class Output:
    """A binary stream into ``target``: atomic (temporary file, renamed at commit) or live.

    Parameters
    ----------
    target
        The file to produce.
    atomic
        Write next to the target and rename at :meth:`commit` (True), or write the target
        in place (a live recording, readable up to its last flush if killed).
    overwrite
        For a live output: replace an existing file (False refuses it). An atomic output
        always replaces the target, but only when complete.

    Raises
    ------
    BadInputError
        The file cannot be created (no such folder, permission, a directory, name too
        long, exists without ``overwrite``).
    """

    def __init__(self, target: str | os.PathLike[str], *, atomic: bool = True,
                 overwrite: bool = True) -> None:
        self.target = Path(target)
        _check_target(self.target)
        self.atomic = atomic and not _special(self.target)
        self.path = _part_name(self.target) if self.atomic else self.target
        self.done = False
        try:
            if self.atomic:
                self.stream = _exclusive(self.path)
            elif overwrite or _special(self.target):
                self.stream = self.path.open("wb")
            else:
                self.stream = _exclusive(self.path)
        except FileExistsError:
            raise BadInputError(f"{self.target}: exists; give --overwrite to replace it, or "
                                "choose another name") from None
        except OSError as exc:
            raise create_error(self.target, exc.strerror or str(exc)) from None

    def commit(self) -> None:
        """Make the file final: fsync and rename into place (atomic), or just close.

        Raises
        ------
        BadInputError
            The last bytes or the rename failed; the temporary file is removed.
        """
        if self.done:
            return
        self.done = True
        try:
            self.stream.flush()
            if self.atomic:
                os.fsync(self.stream.fileno())
            self.stream.close()
            if self.atomic:
                os.replace(self.path, self.target)
                _sync_folder(self.target)
        except OSError as exc:
            self._drop()
            raise write_error(self.target, exc) from None

    def discard(self) -> None:
        """Give up: an atomic output leaves no file; a live one keeps what it flushed."""
        if self.done:
            return
        self.done = True
        self._drop()

    def _drop(self) -> None:
        with contextlib.suppress(OSError, ValueError):
            self.stream.close()
        if self.atomic:
            with contextlib.suppress(OSError):
                self.path.unlink()


def _sync_folder(path: Path) -> None:
    """fsync the folder so the rename itself survives a power cut (best effort)."""
    with contextlib.suppress(OSError):
        fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def probe(target: str | os.PathLike[str], *, live: bool = False, overwrite: bool = True) -> None:
    """Fail now, not after a long run, when ``target`` could not be written.

    Creates and removes a temporary file beside the target (nothing existing is touched).
    A ``live`` target that exists is refused unless ``overwrite``.
    """
    path = Path(target)
    if _special(path):
        return
    out = Output(target)
    out.discard()
    if live and not overwrite and path.is_file():
        raise BadInputError(f"{path}: exists; give --overwrite to replace it, or choose "
                            "another name")


def write_bytes(target: str | os.PathLike[str], data: bytes) -> None:
    """Write a whole file atomically; :class:`BadInputError` naming it when it cannot."""
    out = Output(target)
    try:
        out.stream.write(data)
    except OSError as exc:
        out.discard()
        raise write_error(target, exc) from None
    except BaseException:
        out.discard()
        raise
    out.commit()


def write_text(target: str | os.PathLike[str], text: str) -> None:
    """Write a whole UTF-8 text file atomically (see :func:`write_bytes`)."""
    write_bytes(target, text.encode("utf-8"))


__all__ = ["PART_SUFFIX", "Output", "create_error", "os_error_line", "probe", "refuse_inputs",
           "same_file", "write_bytes", "write_error", "write_text"]
