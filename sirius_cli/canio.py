"""MCAP as a python-can log format: ``can.logger -f capture.mcap``, ``can.player capture.mcap``.

:class:`McapCanWriter` and :class:`McapCanReader` are registered for the suffix ``.mcap``
through python-can's ``can.io.message_writer`` and ``can.io.message_reader`` entry points
(``pyproject.toml``), so ``can.Logger``/``can.LogReader`` — and with them python-can's
``can.logger``, ``can.player`` and ``can.logconvert`` tools — read and write sirius MCAP
files::

    python -m can.logger -i socketcan -c can0 -f capture.mcap
    python -m can.player -i socketcan -c can0 capture.mcap
    sirius record --from-log capture.mcap -o path.mcap

The layout is exactly that of a recording's optional ``/can/raw`` channel
(:meth:`sirius_cli.logs.RecordingWriter.add_raw`: one JSON message per frame, every
:class:`can.Message` attribute, schema ``sirius.CanFrame``). A capture written here is a
sirius recording (profile ``sirius``, metadata ``sirius.recording`` with ``source`` =
``"python-can"``) that has ``/can/raw`` frames and no ``/sirius/encoders`` samples; the
reader reads ``/can/raw`` of any sirius recording, so ``sirius record --raw`` output plays
back with ``can.player`` too. Like every sirius writer it flushes about once a second, and
a file whose writer was killed reads back up to its last flush.

Limits: appending (``can.logger -a``) is refused, since an MCAP file ends with a summary and
footer; the file must be given as a path, not an open file object; MCAP files not written
by sirius (another profile) are refused with a one-line error.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Final

import can
from can.io.generic import MessageReader, MessageWriter

from sirius_cli.logs import RawFrameReader, RecordingWriter

SUFFIX: Final = ".mcap"
"""The file suffix the entry points register."""


def _path(file: object, role: str) -> Path:
    if isinstance(file, str | os.PathLike):
        return Path(file)
    raise TypeError(f"the MCAP {role} needs a file path, not {type(file).__name__}")


class McapCanWriter(MessageWriter):
    """python-can message writer of sirius MCAP files (``/can/raw`` frames).

    Parameters
    ----------
    file
        Path of the file to create (replaced if it exists).
    append
        Must be False: an MCAP file cannot be appended to.
    **kwargs
        Other writer options of python-can's tools; ignored.

    Raises
    ------
    ValueError
        ``append`` was asked for.
    TypeError
        ``file`` is not a path.
    sirius_cli.errors.BadInputError
        The file cannot be created.
    """

    def __init__(self, file: Any, append: bool = False, **kwargs: Any) -> None:
        if append:
            raise ValueError("appending to an MCAP file is not supported (it ends with a footer)")
        self.path = _path(file, "writer")
        self._writer = RecordingWriter(self.path, {"source": "python-can", "raw": True},
                                       live=True)  # can.logger: a live capture
        self.frames = 0

    def on_message_received(self, msg: can.Message) -> None:
        """Write one frame to ``/can/raw``."""
        self._writer.add_raw(msg)
        self.frames += 1

    def file_size(self) -> int:
        """Bytes written to the file so far (up to the last flush)."""
        return self.path.stat().st_size

    def stop(self) -> None:
        """Finish the file (summary and footer); idempotent."""
        self._writer.close()


class McapCanReader(MessageReader):
    """python-can message reader of the ``/can/raw`` frames of a sirius MCAP file.

    Parameters
    ----------
    file
        Path of the file.
    **kwargs
        Other reader options of python-can's tools; ignored.

    Iterating yields the frames in file order. A file without its footer (a killed
    writer) yields the frames up to its last flush; afterwards :attr:`recovered` is True
    and :attr:`recovery_note` says why. Errors are :class:`sirius_cli.errors.FileFormatError`.
    """

    def __init__(self, file: Any, **kwargs: Any) -> None:
        self.path = _path(file, "reader")
        self._frames = RawFrameReader(self.path)

    @property
    def recovered(self) -> bool:
        """Whether the file was read only up to a cut (valid after the iteration)."""
        return self._frames.recovered

    @property
    def recovery_note(self) -> str:
        """Why the file was read only in part ("" if complete)."""
        return self._frames.recovery_note

    def __iter__(self) -> Iterator[can.Message]:
        return iter(self._frames)

    def stop(self) -> None:
        """Nothing to release: each iteration opens and closes the file itself."""


__all__ = ["SUFFIX", "McapCanReader", "McapCanWriter"]
