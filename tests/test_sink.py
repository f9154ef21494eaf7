"""The run log written off the control path, by a writer process: the same file; overflow,
write errors and a lost writer abort; signals do not reach the writer; a vanished replay
process still leaves a finished log."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from conftest import segment_samples

from sirius_cli.config import RobotGeometry, SiriusConfig
from sirius_cli.control import PathFollower
from sirius_cli.errors import BadInputError, ReplayAbort
from sirius_cli.logs import RecordingWriter, RunLogWriter, read_run_log
from sirius_cli.realtime import no_gc_pauses
from sirius_cli.records import ReplayState
from sirius_cli.replay import ABORTED, COMPLETED, INTERRUPTED, ReplayOutcome
from sirius_cli.sink import LOST_REASON, ProcessSink, lost_writer_reason, overflow_reason
from sirius_cli.trial import load_path, plan_trial, simulate_trial

LEGS = [("line", 0.6, 40), ("spin", math.pi / 4, 20), ("line", 0.3, 20)]
STATE = ReplayState(0.0, 0, *[0.0] * 16)


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("sink") / "short.mcap"
    with RecordingWriter(path, {"bus": "test"}) as writer:
        for sample in segment_samples(RobotGeometry(), LEGS, dt=0.1):
            writer.add(sample)
    return path


def _run(recording: Path, sink: object) -> ReplayOutcome:
    loaded = load_path(recording, SiriusConfig())
    plan = plan_trial(loaded.model, loaded.config, PathFollower(loaded.config.gains))
    return simulate_trial(plan, sink)  # type: ignore[arg-type]


def _until_abort(put: Callable[[], None], seconds: float = 20.0) -> str:
    """Keep handing records over until the sink aborts (the writer is asynchronous)."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            put()
        except ReplayAbort as exc:
            return str(exc)
        time.sleep(0.002)
    raise AssertionError("the sink never aborted")


class FailingWriter(RunLogWriter):
    """A run log whose disk fills after ``room`` states."""

    room = 30

    def add_state(self, state: ReplayState) -> None:
        self.room -= 1
        if self.room < 0:
            raise BadInputError(f"{self.path}: cannot write: No space left on device")
        super().add_state(state)


@pytest.mark.slow
def test_the_process_sink_writes_what_the_direct_one_does(recording: Path, tmp_path: Path
                                                          ) -> None:
    direct = RunLogWriter(tmp_path / "direct.mcap", {})
    first = _run(recording, direct)
    direct.set_outcome(first.outcome, first.reason)
    direct.close()
    sink = ProcessSink(RunLogWriter(tmp_path / "process.mcap", {}), realtime=False)
    with no_gc_pauses():
        second = _run(recording, sink)
    assert sink.close(second.outcome, second.reason) is None
    a, b = read_run_log(tmp_path / "direct.mcap"), read_run_log(tmp_path / "process.mcap")
    assert second.outcome == COMPLETED
    assert a.states == b.states and a.events == b.events and a.truth == b.truth
    assert b.meta["outcome"] == COMPLETED
    assert sorted(p.name for p in tmp_path.iterdir()) == ["direct.mcap", "process.mcap"]


def test_a_full_queue_aborts_the_replay_and_the_log_still_ends_with_the_abort(
        recording: Path, tmp_path: Path) -> None:
    writer = RunLogWriter(tmp_path / "run.mcap", {})
    sink = ProcessSink(writer, capacity=20)
    os.kill(sink.pid, signal.SIGSTOP)  # the disk stalls: nothing is written meanwhile
    try:
        outcome = _run(recording, sink)
    finally:
        os.kill(sink.pid, signal.SIGCONT)
    assert outcome.outcome == ABORTED
    assert outcome.reason == overflow_reason(writer.path, 20)
    assert outcome.zero_sent and sink.high_water == 20
    assert sink.close(outcome.outcome, outcome.reason) is None
    log = read_run_log(writer.path)
    assert log.meta["outcome"] == ABORTED and log.events[-1].kind == "abort"
    assert log.events[-1].detail == outcome.reason
    assert len(log.states) == outcome.steps  # nothing dropped


def test_in_simulated_time_a_stalled_writer_makes_the_loop_wait_not_abort(tmp_path: Path
                                                                          ) -> None:
    sink = ProcessSink(RunLogWriter(tmp_path / "run.mcap", {}), capacity=20, realtime=False)
    os.kill(sink.pid, signal.SIGSTOP)
    try:
        for _ in range(100):
            sink.add_state(STATE)
    finally:
        os.kill(sink.pid, signal.SIGCONT)
    assert sink.close(COMPLETED, "done") is None
    assert len(read_run_log(tmp_path / "run.mcap").states) == 100


def test_a_write_error_aborts_and_leaves_the_old_file(tmp_path: Path) -> None:
    target = tmp_path / "run.mcap"
    target.write_bytes(b"the previous run log")
    sink = ProcessSink(FailingWriter(target, {}))
    reason = _until_abort(lambda: sink.add_state(STATE))
    assert reason == f"{target}: cannot write: No space left on device"
    sink.add_state(STATE)  # after the abort: quiet, so the loop reaches its zero command
    failure = sink.close(ABORTED, reason)
    assert failure is not None and "No space left" in str(failure)
    assert target.read_bytes() == b"the previous run log"
    assert sorted(tmp_path.iterdir()) == [target]  # no temporary file left


def test_a_write_error_in_a_replay_gives_the_log_up(recording: Path, tmp_path: Path) -> None:
    target = tmp_path / "run.mcap"
    sink = ProcessSink(FailingWriter(target, {}))
    outcome = _run(recording, sink)
    assert outcome.zero_sent
    failure = sink.close(outcome.outcome, outcome.reason)
    assert failure is not None and "No space left" in str(failure)
    assert list(tmp_path.iterdir()) == []


def test_a_killed_writer_aborts_and_is_reported(tmp_path: Path) -> None:
    target = tmp_path / "run.mcap"
    sink = ProcessSink(RunLogWriter(target, {}))
    sink.add_state(STATE)
    os.kill(sink.pid, signal.SIGKILL)
    reason = _until_abort(lambda: sink.add_state(STATE))
    assert reason.startswith(f"{target}: cannot write: the run-log writer process")
    failure = sink.close(ABORTED, reason)
    assert failure is not None
    assert str(failure) == lost_writer_reason(target, "was killed by signal 9") or \
        str(failure).startswith(f"{target}: cannot write: the run-log writer process failed")
    assert list(tmp_path.iterdir()) == []


def test_ctrl_c_and_sigterm_do_not_reach_the_writer(tmp_path: Path) -> None:
    """A Ctrl-C goes to the whole process group: the writer must outlive it, so the
    replay process can still finish the log (its footer and outcome)."""
    sink = ProcessSink(RunLogWriter(tmp_path / "run.mcap", {}))
    sink.add_state(STATE)
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGINT):
        os.kill(sink.pid, sig)
    time.sleep(0.2)
    sink.add_state(STATE)
    assert sink.close(INTERRUPTED, "interrupted by a signal") is None
    log = read_run_log(tmp_path / "run.mcap")
    assert len(log.states) == 2 and log.meta["outcome"] == INTERRUPTED


def test_discard_leaves_no_file_and_ends_the_writer(tmp_path: Path) -> None:
    sink = ProcessSink(RunLogWriter(tmp_path / "run.mcap", {}))
    sink.add_state(STATE)
    sink.discard()
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ChildProcessError):
        os.waitpid(sink.pid, os.WNOHANG)  # reaped: gone


_VANISH = """
import os, sys
from sirius_cli.logs import RunLogWriter
from sirius_cli.records import ReplayState
from sirius_cli.sink import ProcessSink
sink = ProcessSink(RunLogWriter(sys.argv[1], {}))
for i in range(250):
    sink.add_state(ReplayState(i * 0.01, 0, *[0.0] * 16))
os.kill(os.getpid(), 9)
"""


def test_a_replay_process_killed_outright_still_leaves_a_finished_log(tmp_path: Path) -> None:
    target = tmp_path / "run.mcap"
    done = subprocess.run([sys.executable, "-c", _VANISH, str(target)], check=False,
                          capture_output=True, timeout=60)
    assert done.returncode == -signal.SIGKILL
    deadline = time.monotonic() + 20  # the orphaned writer finishes on its own
    while not target.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    log = read_run_log(target)
    assert len(log.states) == 250
    assert log.meta["outcome"] == INTERRUPTED and log.meta["reason"] == LOST_REASON
