"""The replay process's real-time environment: no garbage-collector pauses, optional FIFO.

Three things can stall a Python control loop besides the disk (which :mod:`sirius_cli.sink`
takes out of the process):

* **the cyclic garbage collector** — a full collection walks every tracked object and can
  take milliseconds. :func:`no_gc_pauses` collects once, freezes what exists (moved to a
  permanent generation, never scanned again) and disables the collector for the block;
  reference counting still frees everything that is not a cycle, and the loop builds no
  cycles per step.
* **the scheduler** — on a loaded machine the loop waits for a core. :func:`fifo_scheduling`
  puts the calling thread under ``SCHED_FIFO`` at the given priority where permitted (root,
  ``CAP_SYS_NICE`` or an ``rtprio`` limit); elsewhere it leaves the scheduling alone and
  says why in a note. Only the calling thread changes (Linux: ``sched_setscheduler(0)``
  is per thread).
* **page faults** — a page of the loop's code or data that the kernel evicted must be read
  back. With real-time scheduling granted, :func:`fifo_scheduling` also locks the
  process's memory (``mlockall(MCL_CURRENT | MCL_FUTURE)``) where permitted (root,
  ``CAP_IPC_LOCK`` or an unlimited ``RLIMIT_MEMLOCK``; a bounded limit is not used, since
  a later allocation beyond it would fail inside the loop), and says so in the note.

The replay process holds no other Python thread while the loop runs, so the interpreter
lock is never contended (the run log is written by another process).

What this cannot remove is the host itself: a virtual CPU that the hypervisor takes away
(steal time) or a kernel without preemption holding a core; ``benchmarks/replay_jitter.py``
measures that floor beside the replay.

The module prints nothing.
"""

from __future__ import annotations

import ctypes
import gc
import os
import resource
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress
from typing import Final

FIFO_PRIORITIES: Final = range(1, 100)
"""Valid ``SCHED_FIFO`` priorities (Linux: 1 … 99)."""
_MCL_CURRENT, _MCL_FUTURE = 1, 2
"""Linux ``mlockall`` flags (``<sys/mman.h>``)."""


@contextmanager
def no_gc_pauses() -> Iterator[None]:
    """Within the block the cyclic garbage collector never runs (module docstring)."""
    was_enabled = gc.isenabled()
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        yield
    finally:
        gc.unfreeze()
        if was_enabled:
            gc.enable()


@contextmanager
def fifo_scheduling(priority: int | None) -> Iterator[str]:
    """Run the block under ``SCHED_FIFO`` at ``priority`` with memory locked (None: leave
    scheduling and memory alone).

    Yields a note for the user: "" when nothing was asked, else what was done or why not
    (not permitted, not supported here). The previous policy is restored afterwards, and
    the memory unlocked.
    """
    if priority is None:
        yield ""
        return
    setter = getattr(os, "sched_setscheduler", None)
    if setter is None or not hasattr(os, "SCHED_FIFO"):
        yield "SCHED_FIFO is not supported on this system; running with normal scheduling"
        return
    previous = (os.sched_getscheduler(0), os.sched_getparam(0))
    try:
        setter(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        yield (f"SCHED_FIFO priority {priority} not permitted (needs root, CAP_SYS_NICE or an "
               "rtprio limit); running with normal scheduling")
        return
    except OSError as exc:
        yield f"SCHED_FIFO priority {priority} refused ({exc.strerror}); normal scheduling"
        return
    try:
        with locked_memory() as memory:
            yield f"control loop under SCHED_FIFO priority {priority}; {memory}"
    finally:
        with suppress(OSError):
            setter(0, previous[0], previous[1])


@contextmanager
def locked_memory() -> Iterator[str]:
    """Lock the process's memory for the block where permitted; yields what was done."""
    mlockall = _libc_function("mlockall")
    munlockall = _libc_function("munlockall")
    if mlockall is None or munlockall is None:
        yield "memory not locked (no mlockall here)"
        return
    soft, _ = resource.getrlimit(resource.RLIMIT_MEMLOCK)
    if soft != resource.RLIM_INFINITY and os.geteuid() != 0:
        yield f"memory not locked (RLIMIT_MEMLOCK is {soft} bytes, not unlimited)"
        return
    if mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0:
        yield f"memory not locked ({os.strerror(ctypes.get_errno())})"
        return
    try:
        yield "memory locked"
    finally:
        munlockall()


def _libc_function(name: str) -> Callable[..., int] | None:
    """A function of the C library (the symbols of the running program), or None."""
    try:
        function: Callable[..., int] = getattr(ctypes.CDLL(None, use_errno=True), name)
    except (OSError, AttributeError):
        return None
    return function


__all__ = ["FIFO_PRIORITIES", "fifo_scheduling", "locked_memory", "no_gc_pauses"]
