"""The replay's run log off the control path: a writer thread fed by a bounded queue.

The replay loop (:func:`sirius_cli.replay.run_link`) hands every state, event and true pose
to a :class:`~sirius_cli.replay.ReplaySink`. Written directly, an MCAP chunk flush (zstd
compression and a ``write``) blocks the loop for about 20 ms once a second — two command
periods. :class:`ThreadedSink` only appends the record to a bounded queue (a few
microseconds); a daemon thread writes them into the :class:`~sirius_cli.logs.RunLogWriter`
in order and does its timed flushes.

Two faults become an abort of the replay, never a stall of the loop:

* **the queue overflows** (:data:`QUEUE_RECORDS` records waiting: the disk has not kept up
  for tens of seconds) — :class:`~sirius_cli.errors.ReplayAbort` from the ``add_*`` that
  found it full, so the loop aborts and sends its zero; the records after it are kept in
  memory and written at :meth:`ThreadedSink.close`, so the log still ends with the abort;
* **the writer fails** (no space, I/O error) — ``ReplayAbort`` from the next ``add_*``
  naming the file and the error; the run log is then given up at :meth:`close` (an atomic
  file: the old one stays) and the write error returned for the command to report.

After the first ``ReplayAbort`` every ``add_*`` returns quietly: the loop's own abort event
must not raise again on its way to the zero command.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from typing import Any, Final

from sirius_cli.errors import BadInputError, ReplayAbort
from sirius_cli.logs import RunLogWriter
from sirius_cli.outputs import write_error
from sirius_cli.records import Event, ReplayState, TruthPose

QUEUE_RECORDS: Final = 20_000
"""Records the queue holds: about a minute of a 100 Hz replay (three records a step)."""

_Write = Callable[[Any], None]
_Item = tuple[_Write, object] | None


def overflow_reason(path: object, records: int) -> str:
    """The abort reason of a full queue."""
    return (f"run log {path}: the writer fell {records} records behind (the disk is too "
            "slow); stopped rather than drive on unrecorded")


class ThreadedSink:
    """A :class:`~sirius_cli.replay.ReplaySink` that writes ``writer`` from its own thread.

    Parameters
    ----------
    writer
        The run log; written only by the thread until :meth:`close`.
    capacity
        Records the queue holds before an ``add_*`` aborts the replay.
    """

    def __init__(self, writer: RunLogWriter, capacity: int = QUEUE_RECORDS) -> None:
        self.writer = writer
        self.capacity = capacity
        self._queue: queue.Queue[_Item] = queue.Queue(maxsize=capacity)
        self._late: list[tuple[_Write, object]] = []
        self._failure: BadInputError | None = None
        self._overflowed = False
        self._told = False
        self._closed = False
        self.high_water = 0
        """Most records seen waiting at once (a measure of how far the disk fell behind)."""
        self._thread = threading.Thread(target=self._drain, name="sirius-run-log",
                                        daemon=True)
        self._thread.start()

    # -- the loop's side ---------------------------------------------------------------------

    def add_state(self, state: ReplayState) -> None:
        """Queue one control step."""
        self._put(self.writer.add_state, state)

    def add_event(self, event: Event) -> None:
        """Queue one event."""
        self._put(self.writer.add_event, event)

    def add_truth(self, pose: TruthPose) -> None:
        """Queue one true pose of the simulated chair."""
        self._put(self.writer.add_truth, pose)

    def _put(self, write: _Write, record: object) -> None:
        if self._failure is not None:
            self._tell(f"{self._failure}")
            return
        if self._overflowed:
            self._late.append((write, record))
            return
        try:
            self._queue.put_nowait((write, record))
        except queue.Full:
            self._overflowed = True
            self._late.append((write, record))
            self._tell(overflow_reason(self.writer.path, self.capacity))
            return
        waiting = self._queue.qsize()
        self.high_water = max(self.high_water, waiting)

    def _tell(self, reason: str) -> None:
        if not self._told:
            self._told = True
            raise ReplayAbort(reason)

    # -- the writer thread -------------------------------------------------------------------

    def _drain(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            if self._failure is not None:
                continue  # the log is given up: drop what is still queued
            write, record = item
            try:
                write(record)
            except BadInputError as exc:
                self._failure = exc
            except OSError as exc:
                self._failure = write_error(self.writer.path, exc)
            except Exception as exc:  # a record the writer refuses: the log is not whole
                self._failure = BadInputError(
                    f"{self.writer.path}: cannot write: {type(exc).__name__}: {exc}")

    # -- the end -----------------------------------------------------------------------------

    def close(self, outcome: str, reason: str) -> BadInputError | None:
        """Wait for the thread, store the outcome, finish the file; the write error, if any.

        On a write error the file is given up (an atomic run log leaves the old file).
        """
        if self._closed:
            return self._failure
        self._closed = True
        self._queue.put(None)  # blocking: the loop is over, the zero command is out
        self._thread.join()
        if self._failure is None:
            try:
                for write, record in self._late:
                    write(record)
                self.writer.set_outcome(outcome, reason)
                self.writer.close()
            except BadInputError as exc:
                self._failure = exc
        if self._failure is not None:
            self.writer.discard()
        return self._failure

    def discard(self) -> None:
        """Stop the thread and give the file up (the replay never ran)."""
        if self._closed:
            return
        self._closed = True
        self._queue.put(None)
        self._thread.join()
        self.writer.discard()


__all__ = ["QUEUE_RECORDS", "ThreadedSink", "overflow_reason"]
