"""The replay process's real-time environment: no garbage-collector pauses, optional FIFO.

Two things can stall a Python control loop besides the disk (which :mod:`sirius_cli.sink`
takes off the loop):

* **the cyclic garbage collector** — a full collection walks every tracked object and can
  take milliseconds. :func:`no_gc_pauses` collects once, freezes what exists (moved to a
  permanent generation, never scanned again) and disables the collector for the block;
  reference counting still frees everything that is not a cycle, and the loop builds no
  cycles per step. It also shortens Python's thread switch interval (5 ms → 0.5 ms): a
  frame that arrives while the run-log thread holds the interpreter lock waits at most
  that long for the loop to run.
* **the scheduler** — on a loaded machine the loop waits for a core. :func:`fifo_scheduling`
  puts the calling thread under ``SCHED_FIFO`` at the given priority where permitted (root,
  ``CAP_SYS_NICE`` or an ``rtprio`` limit); elsewhere it leaves the scheduling alone and
  says why in a note. Only the calling thread changes (Linux: ``sched_setscheduler(0)``
  is per thread), so threads started before it — the run-log writer — stay under the
  normal scheduler and never compete with the loop at real-time priority.

The module prints nothing.
"""

from __future__ import annotations

import gc
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from typing import Final

FIFO_PRIORITIES: Final = range(1, 100)
"""Valid ``SCHED_FIFO`` priorities (Linux: 1 … 99)."""


@contextmanager
def no_gc_pauses() -> Iterator[None]:
    """Within the block the cyclic garbage collector never runs (module docstring)."""
    was_enabled, interval = gc.isenabled(), sys.getswitchinterval()
    gc.collect()
    gc.freeze()
    gc.disable()
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    try:
        yield
    finally:
        sys.setswitchinterval(interval)
        gc.unfreeze()
        if was_enabled:
            gc.enable()


SWITCH_INTERVAL_S: Final = 0.0005
"""Python's thread switch interval inside :func:`no_gc_pauses`, s (default 0.005)."""


@contextmanager
def fifo_scheduling(priority: int | None) -> Iterator[str]:
    """Run the block under ``SCHED_FIFO`` at ``priority`` (None: leave scheduling alone).

    Yields a note for the user: "" when nothing was asked, else what was done or why not
    (not permitted, not supported here). The previous policy is restored afterwards.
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
        yield f"control loop under SCHED_FIFO priority {priority}"
    finally:
        with suppress(OSError):
            setter(0, previous[0], previous[1])


__all__ = ["FIFO_PRIORITIES", "SWITCH_INTERVAL_S", "fifo_scheduling", "no_gc_pauses"]
