"""The run log written off the control path: same file, overflow and write errors abort."""

from __future__ import annotations

import math
import threading
from pathlib import Path

import pytest
from conftest import segment_samples

from sirius_cli.config import RobotGeometry, SiriusConfig
from sirius_cli.control import PathFollower
from sirius_cli.errors import BadInputError
from sirius_cli.logs import RecordingWriter, RunLogWriter, read_run_log
from sirius_cli.realtime import fifo_scheduling, no_gc_pauses
from sirius_cli.records import ReplayState
from sirius_cli.replay import ABORTED, COMPLETED
from sirius_cli.sink import ThreadedSink, overflow_reason
from sirius_cli.trial import load_path, plan_trial, simulate_trial

LEGS = [("line", 0.6, 40), ("spin", math.pi / 4, 20), ("line", 0.3, 20)]


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("sink") / "short.mcap"
    with RecordingWriter(path, {"bus": "test"}) as writer:
        for sample in segment_samples(RobotGeometry(), LEGS, dt=0.1):
            writer.add(sample)
    return path


def _run(recording: Path, sink: object) -> object:
    loaded = load_path(recording, SiriusConfig())
    plan = plan_trial(loaded.model, loaded.config, PathFollower(loaded.config.gains))
    return simulate_trial(plan, sink)  # type: ignore[arg-type]


class SlowWriter(RunLogWriter):
    """A run log whose disk stalls until ``release`` is set."""

    release: threading.Event

    def add_state(self, state: ReplayState) -> None:
        self.release.wait(30)
        super().add_state(state)


class FailingWriter(RunLogWriter):
    """A run log whose disk fills after ``room`` states."""

    room = 30

    def add_state(self, state: ReplayState) -> None:
        self.room -= 1
        if self.room < 0:
            raise BadInputError(f"{self.path}: cannot write: No space left on device")
        super().add_state(state)


def test_the_threaded_sink_writes_what_the_direct_one_does(recording: Path, tmp_path: Path
                                                           ) -> None:
    direct = RunLogWriter(tmp_path / "direct.mcap", {})
    first = _run(recording, direct)
    direct.set_outcome(first.outcome, first.reason)  # type: ignore[attr-defined]
    direct.close()
    sink = ThreadedSink(RunLogWriter(tmp_path / "threaded.mcap", {}))
    with no_gc_pauses():
        second = _run(recording, sink)
    assert sink.close(second.outcome, second.reason) is None  # type: ignore[attr-defined]
    a, b = read_run_log(tmp_path / "direct.mcap"), read_run_log(tmp_path / "threaded.mcap")
    assert second.outcome == COMPLETED  # type: ignore[attr-defined]
    assert a.states == b.states and a.events == b.events and a.truth == b.truth
    assert b.meta["outcome"] == COMPLETED


def test_a_full_queue_aborts_the_replay_and_the_log_still_ends_with_the_abort(
        recording: Path, tmp_path: Path) -> None:
    writer = SlowWriter(tmp_path / "run.mcap", {})
    writer.release = threading.Event()
    sink = ThreadedSink(writer, capacity=20)
    outcome = _run(recording, sink)
    writer.release.set()
    assert outcome.outcome == ABORTED  # type: ignore[attr-defined]
    assert outcome.reason == overflow_reason(writer.path, 20)  # type: ignore[attr-defined]
    assert outcome.zero_sent  # type: ignore[attr-defined]
    assert sink.close(outcome.outcome, outcome.reason) is None  # type: ignore[attr-defined]
    log = read_run_log(writer.path)
    assert log.meta["outcome"] == ABORTED and log.events[-1].kind == "abort"
    assert log.events[-1].detail == outcome.reason  # type: ignore[attr-defined]
    assert len(log.states) == outcome.steps  # type: ignore[attr-defined]  # nothing dropped


def test_a_write_error_aborts_and_leaves_the_old_file(recording: Path, tmp_path: Path) -> None:
    target = tmp_path / "run.mcap"
    target.write_bytes(b"the previous run log")
    sink = ThreadedSink(FailingWriter(target, {}))
    outcome = _run(recording, sink)
    assert outcome.outcome == ABORTED and outcome.zero_sent  # type: ignore[attr-defined]
    assert outcome.reason == f"{target}: cannot write: No space left on device"  # type: ignore
    failure = sink.close(outcome.outcome, outcome.reason)  # type: ignore[attr-defined]
    assert failure is not None and "No space left" in str(failure)
    assert target.read_bytes() == b"the previous run log"
    assert sorted(tmp_path.iterdir()) == [target]  # no temporary file left


def test_no_gc_pauses_restores_the_collector() -> None:
    import gc  # noqa: PLC0415

    with no_gc_pauses():
        assert not gc.isenabled()
    assert gc.isenabled()


def test_fifo_scheduling_asked_for_nothing_changes_nothing() -> None:
    import os  # noqa: PLC0415

    before = os.sched_getscheduler(0)
    with fifo_scheduling(None) as note:
        assert note == "" and os.sched_getscheduler(0) == before
    with fifo_scheduling(10) as note:
        assert "SCHED_FIFO" in note
        if "under SCHED_FIFO" in note:
            assert os.sched_getscheduler(0) == os.SCHED_FIFO
    assert os.sched_getscheduler(0) == before
