"""The replay's real-time environment: no GC pauses, SCHED_FIFO and locked memory where
permitted, everything restored afterwards."""

from __future__ import annotations

import gc
import os
from pathlib import Path

from sirius_cli.realtime import fifo_scheduling, locked_memory, no_gc_pauses


def _locked_kb() -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmLck:"):
            return int(line.split()[1])
    raise AssertionError("no VmLck in /proc/self/status")


def test_no_gc_pauses_disables_and_restores_the_collector() -> None:
    with no_gc_pauses():
        assert not gc.isenabled() and gc.get_freeze_count() > 0
    assert gc.isenabled() and gc.get_freeze_count() == 0


def test_fifo_scheduling_asked_for_nothing_changes_nothing() -> None:
    before = os.sched_getscheduler(0)
    with fifo_scheduling(None) as note:
        assert note == "" and os.sched_getscheduler(0) == before
    assert os.sched_getscheduler(0) == before


def test_fifo_scheduling_where_permitted_and_restored() -> None:
    before = os.sched_getscheduler(0)
    with fifo_scheduling(10) as note:
        assert "SCHED_FIFO" in note
        if "under SCHED_FIFO" in note:
            assert os.sched_getscheduler(0) == os.SCHED_FIFO
            assert os.sched_getparam(0).sched_priority == 10
            assert "memory locked" in note or "memory not locked" in note
        else:
            assert os.sched_getscheduler(0) == before
    assert os.sched_getscheduler(0) == before


def test_locked_memory_locks_where_permitted_and_unlocks() -> None:
    with locked_memory() as note:
        if note == "memory locked":
            assert _locked_kb() > 1000  # the interpreter's pages at least
        else:
            assert note.startswith("memory not locked (") and _locked_kb() == 0
    assert _locked_kb() == 0
