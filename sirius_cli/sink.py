"""The replay's run log off the control path: a writer process fed through a pipe.

The replay loop (:func:`sirius_cli.replay.run_link`) hands every state, event and true pose
to a :class:`~sirius_cli.replay.ReplaySink`. Written directly, an MCAP chunk flush (zstd
compression and a ``write``) blocks the loop for about 20 ms once a second — two command
periods. Written by a thread of the same process it still stalls the loop: the thread
encodes (JSON, four Foxglove messages a step) holding the interpreter lock, and when the
host is loaded it loses its core *while holding the lock* — the loop, even under
``SCHED_FIFO``, then waits until the normal scheduler gives the thread its core back
(measured: 4–9 ms, one or two scheduler ticks, beside a CPU hog; ``benchmarks/replay_jitter.py``).

:class:`ProcessSink` therefore writes the :class:`~sirius_cli.logs.RunLogWriter` from a
child process forked when the sink is made (so before the loop asks for real-time
scheduling: the writer stays under the normal scheduler), with its own interpreter. The
loop's side of an ``add_*`` is a pickle of the record and one non-blocking ``write`` to a
pipe (about 10 µs; it never waits: what the pipe cannot take now stays in this process and
goes with the next record). The child writes the records in order, does the timed flushes,
and counts what it has written in a page shared with the loop.

Two faults become an abort of the replay, never a stall of the loop:

* **the queue overflows** — more than ``capacity`` (:data:`QUEUE_RECORDS`) records handed
  over and not yet written (the disk has not kept up for tens of seconds):
  :class:`~sirius_cli.errors.ReplayAbort` from the ``add_*`` that found it so, so the loop
  aborts and sends its zero; the records after it are kept in memory and written at
  :meth:`ProcessSink.close`, so the log still ends with the abort;
* **the writer fails** (no space, an I/O error, the writer process died) —
  ``ReplayAbort`` from the next ``add_*`` naming the file and the error; the run log is
  then given up at :meth:`ProcessSink.close` (an atomic file: the old one stays) and the
  write error returned for the command to report.

After the first ``ReplayAbort`` every ``add_*`` returns quietly: the loop's own abort event
must not raise again on its way to the zero command. A replay in simulated time
(``realtime=False``) has no deadline: there a full pipe makes the loop wait for the writer
(the simulated chair waits with it) and never overflows.

The writer process ignores SIGINT and SIGTERM (a Ctrl-C reaches the whole process group;
the replay process ends the log itself). If the replay process dies without closing the
sink (SIGKILL), the writer finishes the log up to its last record with the outcome
``interrupted`` and :data:`LOST_REASON`.

Needs ``os.fork`` (Linux, macOS).
"""

from __future__ import annotations

import fcntl
import mmap
import os
import pickle
import signal
import struct
from contextlib import suppress
from typing import BinaryIO, Final, NoReturn, cast

from sirius_cli.engine import INTERRUPTED
from sirius_cli.errors import BadInputError, ReplayAbort
from sirius_cli.logs import RunLogWriter
from sirius_cli.outputs import write_error
from sirius_cli.records import Event, ReplayState, TruthPose

QUEUE_RECORDS: Final = 20_000
"""Records handed over and not yet written before the replay aborts: about a minute of a
100 Hz replay (one to three records a step)."""
PIPE_BYTES: Final = 1 << 20
"""Size asked for the pipe, bytes (Linux's limit for a normal user; smaller where refused)."""
LOST_REASON: Final = "the replay process ended without closing its run log"
"""The reason the writer stores when the replay process vanished (the log ends there)."""

_STATE, _EVENT, _TRUTH, _CLOSE, _DISCARD = range(5)
_LENGTH = struct.Struct("<I")
_COUNT = struct.Struct("<q")
_SHARED = struct.Struct("<qii")
"""The shared page: records written (int64, the writer's alone), status, length of the
failure text (then the text, UTF-8)."""
_HELD = {signal.SIGINT, signal.SIGTERM}
_WRITING, _FAILED, _FINISHED = 0, 1, 2
_Item = tuple[int, object]


def overflow_reason(path: object, records: int) -> str:
    """The abort reason of a full queue."""
    return (f"run log {path}: the writer fell {records} records behind (the disk is too "
            "slow); stopped rather than drive on unrecorded")


def lost_writer_reason(path: object, how: str) -> str:
    """The error of a writer process that ended before finishing the log."""
    return f"{path}: cannot write: the run-log writer process {how}"


def _frame(kind: int, record: object) -> bytes:
    body = pickle.dumps((kind, record), protocol=pickle.HIGHEST_PROTOCOL)
    return _LENGTH.pack(len(body)) + body


class ProcessSink:
    """A :class:`~sirius_cli.replay.ReplaySink` that writes ``writer`` from its own process.

    Parameters
    ----------
    writer
        The run log, open; from now on written only by the child process (this process
        touches it again only to give the file up if the child could not finish it).
    capacity
        Records handed over and not yet written before an ``add_*`` aborts the replay.
    realtime
        The replay runs against a real clock (any bus, or the simulated chair in real
        time): never wait for the writer, overflow aborts. False (simulated time): wait.
    """

    def __init__(self, writer: RunLogWriter, capacity: int = QUEUE_RECORDS, *,
                 realtime: bool = True) -> None:
        self.writer = writer
        self.capacity = capacity
        self.realtime = realtime
        self.high_water = 0
        """Most records seen waiting at once (a measure of how far the disk fell behind)."""
        self._pending = bytearray()  # framed records the pipe has not taken yet
        self._late: list[_Item] = []
        self._sent = 0
        self._overflowed = self._told = self._closed = False
        self._result: BadInputError | None = None
        self._shared = mmap.mmap(-1, mmap.PAGESIZE)  # shared with the child (MAP_SHARED)
        writer.flush()  # nothing left buffered in this process's copy of the file
        read, self._fd = os.pipe()
        with suppress(OSError):
            fcntl.fcntl(self._fd, fcntl.F_SETPIPE_SZ, PIPE_BYTES)
        self.pid = self._fork(read)
        """The writer process's id."""
        os.set_blocking(self._fd, not realtime)

    def _fork(self, read: int) -> int:
        """Start the writer process on the pipe's ``read`` end; its id."""
        held = signal.pthread_sigmask(signal.SIG_BLOCK, _HELD)  # the child ignores them first
        try:
            pid = os.fork()
        except OSError as exc:
            signal.pthread_sigmask(signal.SIG_SETMASK, held)
            os.close(read)
            os.close(self._fd)
            self.writer.discard()
            raise BadInputError(f"{self.writer.path}: cannot start the run-log writer: "
                                f"{exc.strerror or exc}") from None
        if pid == 0:  # the writer process: never returns
            os.close(self._fd)
            _writer_process(read, self.writer, self._shared, held)
        signal.pthread_sigmask(signal.SIG_SETMASK, held)
        os.close(read)
        return pid

    # -- the loop's side ---------------------------------------------------------------------

    def add_state(self, state: ReplayState) -> None:
        """Hand over one control step."""
        self._put(_STATE, state)

    def add_event(self, event: Event) -> None:
        """Hand over one event."""
        self._put(_EVENT, event)

    def add_truth(self, pose: TruthPose) -> None:
        """Hand over one true pose of the simulated chair."""
        self._put(_TRUTH, pose)

    def _put(self, kind: int, record: object) -> None:
        written, status = self._progress()
        if status == _FAILED:
            self._tell(self._failure_text())
            return
        if self._overflowed:
            self._late.append((kind, record))
            return
        waiting = self._sent - written
        if self.realtime and waiting >= self.capacity:
            self._overflowed = True
            self._late.append((kind, record))
            self._tell(overflow_reason(self.writer.path, self.capacity))
            return
        self.high_water = max(self.high_water, waiting + 1)
        self._pending += _frame(kind, record)
        self._sent += 1
        self._push()

    def _push(self) -> None:
        """Write what the pipe takes now (all of it when the pipe is blocking)."""
        try:
            while self._pending:
                done = os.write(self._fd, self._pending)
                del self._pending[:done]
        except BlockingIOError:
            return
        except OSError as exc:  # a broken pipe: the writer process is gone
            self._pending.clear()
            self._store_failure(lost_writer_reason(self.writer.path, f"failed ({exc.strerror})"))
            self._tell(self._failure_text())

    def _tell(self, reason: str) -> None:
        if not self._told:
            self._told = True
            raise ReplayAbort(reason)

    def _progress(self) -> tuple[int, int]:
        written, status, _ = _SHARED.unpack_from(self._shared)
        return written, status

    def _failure_text(self) -> str:
        _, _, size = _SHARED.unpack_from(self._shared)
        start = _SHARED.size
        return self._shared[start:start + size].decode("utf-8", "replace")

    def _store_failure(self, text: str) -> None:
        _store(self._shared, _FAILED, text)

    # -- the end -----------------------------------------------------------------------------

    def close(self, outcome: str, reason: str) -> BadInputError | None:
        """Send the rest and the outcome, wait for the writer to finish the file; the write
        error, if any (the file is then given up: an atomic run log leaves the old file)."""
        if self._closed:
            return self._result
        self._closed = True
        self._finish([*self._late, (_CLOSE, (outcome, reason))])
        _, status = self._progress()
        if status == _FAILED:
            self._result = BadInputError(self._failure_text())
        elif status != _FINISHED:
            self._result = BadInputError(self._failure_text() or lost_writer_reason(
                self.writer.path, "ended before finishing the file"))
        if self._result is not None:
            self.writer.discard()
        return self._result

    def discard(self) -> None:
        """Stop the writer and give the file up (the replay never ran)."""
        if self._closed:
            return
        self._closed = True
        self._finish([(_DISCARD, None)])
        self.writer.discard()

    def _finish(self, items: list[_Item]) -> None:
        """Send ``items`` after what is pending, blocking; wait for the writer process."""
        os.set_blocking(self._fd, True)
        for kind, record in items:
            self._pending += _frame(kind, record)
        with suppress(ReplayAbort):  # the writer is gone: its status tells close() so
            self._push()
        os.close(self._fd)
        _, code = os.waitpid(self.pid, 0)
        if os.waitstatus_to_exitcode(code) < 0 and self._progress()[1] == _WRITING:
            self._store_failure(lost_writer_reason(
                self.writer.path, f"was killed by signal {-os.waitstatus_to_exitcode(code)}"))


# -- the writer process ----------------------------------------------------------------------


def _store(shared: mmap.mmap, status: int, text: str = "") -> None:
    """Set the status (and its text) in the shared page; the count is left alone."""
    data = text.encode()[: len(shared) - _SHARED.size]
    shared[_SHARED.size:_SHARED.size + len(data)] = data
    struct.pack_into("<ii", shared, _COUNT.size, status, len(data))


def _writer_process(fd: int, writer: RunLogWriter, shared: mmap.mmap,
                    mask: set[int | signal.Signals]) -> NoReturn:
    """The child: write what comes through ``fd`` into ``writer``; exit without returning.

    It starts with SIGINT and SIGTERM blocked, ignores them, then restores ``mask``.
    """
    code = 1
    try:
        for sig in _HELD:
            signal.signal(sig, signal.SIG_IGN)
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        with suppress(OSError, AttributeError):  # never compete with the loop at RT priority
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        with os.fdopen(fd, "rb") as stream:
            code = _write_all(stream, writer, shared)
    except BaseException as exc:  # the child must never return into the loop
        _store(shared, _FAILED, f"{writer.path}: cannot write: {type(exc).__name__}: {exc}")
        with suppress(BaseException):
            writer.discard()
    finally:
        os._exit(code)


def _read_item(stream: BinaryIO) -> _Item | None:
    """The next record from the loop, or None at the end of the pipe (the loop is gone)."""
    head = stream.read(_LENGTH.size)
    if len(head) < _LENGTH.size:
        return None
    (size,) = _LENGTH.unpack(head)
    body = stream.read(size)
    if len(body) < size:
        return None
    kind, record = pickle.loads(body)  # our own pipe, written by our parent
    return int(kind), record


def _write_all(stream: BinaryIO, writer: RunLogWriter, shared: mmap.mmap) -> int:
    """Write records until the close (or discard) arrives; the process's exit code."""
    failure: BadInputError | None = None
    written = 0
    while True:
        item = _read_item(stream)
        kind, record = item if item is not None else (_CLOSE, (INTERRUPTED, LOST_REASON))
        if kind == _DISCARD:
            writer.discard()
            return 0
        if failure is None:
            failure = _apply(writer, kind, record)
            if failure is not None:
                writer.discard()
                _store(shared, _FAILED, str(failure))
        if kind == _CLOSE:
            if failure is not None:
                return 1
            _store(shared, _FINISHED)
            return 0
        written += 1
        _COUNT.pack_into(shared, 0, written)


def _apply(writer: RunLogWriter, kind: int, record: object) -> BadInputError | None:
    """Write one item; the error that gives the log up, or None."""
    try:
        if kind == _STATE:
            writer.add_state(record)  # type: ignore[arg-type]
        elif kind == _EVENT:
            writer.add_event(record)  # type: ignore[arg-type]
        elif kind == _TRUTH:
            writer.add_truth(record)  # type: ignore[arg-type]
        else:
            outcome, reason = cast(tuple[str, str], record)
            writer.set_outcome(outcome, reason)
            writer.close()
    except BadInputError as exc:
        return exc
    except OSError as exc:
        return write_error(writer.path, exc)
    except Exception as exc:  # a record the writer refuses: the log is not whole
        return BadInputError(f"{writer.path}: cannot write: {type(exc).__name__}: {exc}")
    return None


__all__ = ["LOST_REASON", "PIPE_BYTES", "QUEUE_RECORDS", "ProcessSink", "lost_writer_reason",
           "overflow_reason"]
