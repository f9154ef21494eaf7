"""``sirius sim`` and ``sirius drive``: in-process, as subprocesses, across processes.

The cross-process tests run ``sirius sim`` and ``sirius drive`` as separate processes over
python-can's ``udp_multicast`` inside a network namespace made (and deleted) here, never on
the host's network; they skip where ``ip netns add`` is not permitted. The socketcan test
skips where ``vcan0`` does not exist (it cannot here).
"""

from __future__ import annotations

import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time
import uuid
import weakref
from pathlib import Path
from typing import IO

import can
import pytest
from can.interfaces.udp_multicast import UdpMulticastBus
from typer.testing import CliRunner

from sirius_cli.cli import app, run
from sirius_cli.commands.sim import _estop_toggle
from sirius_cli.logs import read_truth
from sirius_drivers.chair import Chair
from sirius_drivers.codec import ChairCodec
from sirius_drivers.script import sample_script

RUNNER = CliRunner()
CODEC = ChairCodec()
SIRIUS = [sys.executable, "-m", "sirius_cli"]
GROUP = UdpMulticastBus.DEFAULT_GROUP_IPv4
SHORT = "[[segment]]\nlinear = 0.4\ndistance = 0.8\n[[segment]]\nstop = 0.5\n"
SUMMARY = re.compile(r"chair (?:ended )?at x=(?P<x>\S+) m y=(?P<y>\S+) m phi=(?P<phi>\S+) rad")


def write(tmp_path: Path, text: str, name: str = "drive.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


class Lines:
    """Every line of one process's stdout, in order: one reader thread feeding a queue.

    The thread does the blocking reads (select on the pipe would miss lines already in the
    text wrapper's buffer). There is exactly one per process (:func:`lines_of`), so no line
    is read by a thread nobody listens to; lines read past a match stay queued.
    """

    def __init__(self, stream: IO[str]) -> None:
        self._queue: queue.Queue[str | None] = queue.Queue()
        self.seen: list[str] = []  # the lines handed out so far, for failure messages
        threading.Thread(target=self._pump, args=(stream,), daemon=True).start()

    def _pump(self, stream: IO[str]) -> None:
        for line in stream:
            self._queue.put(line)
        self._queue.put(None)

    def next(self, timeout: float) -> str | None:
        """The next line; ``None`` at the end of the stream; ``queue.Empty`` on timeout."""
        line = self._queue.get(timeout=timeout)
        if line is not None:
            self.seen.append(line)
        return line


_READERS: weakref.WeakKeyDictionary[subprocess.Popen[str], Lines] = (
    weakref.WeakKeyDictionary())


def lines_of(proc: subprocess.Popen[str]) -> Lines:
    """The one :class:`Lines` reader of ``proc``'s stdout, started on first use."""
    reader = _READERS.get(proc)
    if reader is None:
        assert proc.stdout is not None
        reader = _READERS[proc] = Lines(proc.stdout)
    return reader


def wait_for_line(proc: subprocess.Popen[str], pattern: str, timeout: float = 20.0) -> str:
    """Read ``proc``'s stdout until a line matches; fail after ``timeout`` seconds."""
    lines = lines_of(proc)
    deadline = time.monotonic() + timeout
    while (left := deadline - time.monotonic()) > 0:
        try:
            line = lines.next(left)
        except queue.Empty:
            break
        if line is None:
            break
        if re.search(pattern, line):
            return line
    raise AssertionError(f"no line matching {pattern!r} from {proc.args} within {timeout} s;"
                         f" last lines: {lines.seen[-5:]}")


def read_rest(proc: subprocess.Popen[str]) -> str:
    """Everything ``proc`` printed after what :func:`wait_for_line` consumed (it has ended)."""
    lines = lines_of(proc)
    out = []
    while (line := lines.next(timeout=10)) is not None:
        out.append(line)
    return "".join(out)


def finish(proc: subprocess.Popen[str], sig: int, timeout: float = 20.0) -> tuple[int, str, str]:
    """Send ``sig``, wait, and return (exit code, rest of stdout, stderr)."""
    proc.send_signal(sig)
    proc.wait(timeout=timeout)
    assert proc.stderr is not None
    return proc.returncode, read_rest(proc), proc.stderr.read()


# --------------------------------------------------------------------------- in-process


def test_drive_in_simulated_time_prints_the_end_pose(tmp_path: Path) -> None:
    result = RUNNER.invoke(app, ["drive", str(write(tmp_path, SHORT)), "-i", "sirius_sim"])
    assert result.exit_code == 0, result.output
    found = SUMMARY.search(result.output)
    assert found is not None
    assert abs(float(found["x"]) - 0.8) < 0.01 and abs(float(found["y"])) < 1e-6


def test_drive_sample_script_in_simulated_time() -> None:
    result = RUNNER.invoke(app, ["drive", str(sample_script("bathroom")), "-i", "sirius_sim"])
    assert result.exit_code == 0, result.output
    found = SUMMARY.search(result.output)
    assert found is not None
    assert abs(float(found["x"]) - 2.0) < 0.01 and abs(float(found["y"]) - 1.0) < 0.01


def test_drive_sends_commands_in_real_time_ending_with_zero(tmp_path: Path) -> None:
    script = write(tmp_path, "[joystick]\nlinear_accel = 2.0\n"
                             "[[segment]]\nlinear = 0.2\nduration = 0.3\n")
    channel = f"drive-{uuid.uuid4().hex}"
    with can.Bus(interface="virtual", channel=channel) as listener:
        start = time.monotonic()
        result = RUNNER.invoke(app, ["drive", str(script), "-i", "virtual", "-c", channel])
        elapsed = time.monotonic() - start
        frames = list(iter(lambda: listener.recv(0.0), None))
    assert result.exit_code == 0, result.output
    commands = [CODEC.decode_command(m) for m in frames if m.arbitration_id == CODEC.command_id]
    assert len(commands) >= 20  # 0.3 s + ramp down at 50 Hz, and the final zero
    assert commands[-1] == (0.0, 0.0)
    assert max(r for r, _ in commands) == pytest.approx(0.2 / 0.165, rel=1e-3)
    assert elapsed >= (len(commands) - 2) / 50  # paced in real time, not dumped


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["drive", "{bad}", "-i", "sirius_sim"], r"bad\.toml: line 2: segment 1: .*max_linear"),
        (["drive", "{missing}", "-i", "sirius_sim"], r"missing\.toml: no such drive script"),
        (["drive", "{good}", "-i", "no-such-interface"], "cannot open CAN bus no-such-interface"),
        (["sim", "-i", "sirius_sim"], "needs a real bus"),
        (["sim", "-i", "virtual", "--pose", "1,2"], "pose '1,2' must be x,y,phi"),
        (["sim", "-i", "virtual", "--motor-tau", "-1"], r"chair\.motor_tau = -1\.0"),
        (["sim", "-i", "virtual", "--delay", "2"], r"chair\.delay = 2\.0 is out of range"),
        (["sim", "-i", "virtual", "--rate", "0"], "--rate"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], message: str
) -> None:
    files = {"bad": write(tmp_path, "[[segment]]\nlinear = 9\nduration = 1\n", "bad.toml"),
             "good": write(tmp_path, SHORT, "good.toml"), "missing": tmp_path / "missing.toml"}
    argv = [a.format(**{k: str(v) for k, v in files.items()}) for a in args]
    assert run(argv) == 2
    err = capsys.readouterr().err.strip()
    assert re.search(message, err), err
    assert err.startswith("sirius: error: ") and "\n" not in err


def test_sim_for_a_duration_writes_truth(tmp_path: Path) -> None:
    truth = tmp_path / "truth.mcap"
    channel = f"sim-{uuid.uuid4().hex}"
    result = RUNNER.invoke(app, ["sim", "-i", "virtual", "-c", channel, "--duration", "0.3",
                                 "--pose", "1,2,0.5", "--truth", str(truth)])
    assert result.exit_code == 0, result.output
    assert "ran for --duration" in result.output
    log = read_truth(truth)
    assert not log.recovered and 20 <= len(log.truth) <= 32
    assert (log.truth[-1].x, log.truth[-1].y, log.truth[-1].phi) == (1.0, 2.0, 0.5)
    assert log.meta["channel"] == channel and log.meta["chair"]["motor_tau"] == 0.2


def test_sim_takes_the_configured_chair_and_uneven_wheels(tmp_path: Path) -> None:
    config = write(tmp_path, "[chair]\nmotor_lag = 0.25\ndelay = 0.03\n", "sirius.toml")
    truth = tmp_path / "truth.mcap"
    result = RUNNER.invoke(app, ["sim", "-i", "virtual", "-c", f"sim-{uuid.uuid4().hex}",
                                 "--duration", "0.1", "--config", str(config), "--truth",
                                 str(truth), "--motor-tau-left", "0.3", "--max-wheel-accel",
                                 "3", "--radius-scale-left", "0.996"])
    assert result.exit_code == 0, result.output
    chair = read_truth(truth).meta["chair"]
    assert (chair["motor_tau"], chair["delay"], chair["motor_tau_left"]) == (0.25, 0.03, 0.3)
    assert (chair["max_wheel_accel"], chair["radius_scale_left"]) == (3.0, 0.996)


def test_sigusr1_toggles_the_estop() -> None:
    chair = Chair()
    with _estop_toggle(chair):
        os.kill(os.getpid(), signal.SIGUSR1)
        time.sleep(0.01)
        assert chair.estop
        os.kill(os.getpid(), signal.SIGUSR1)
        time.sleep(0.01)
        assert not chair.estop


# --------------------------------------------------------------------------- subprocesses


def popen(args: list[str], prefix: list[str] | None = None) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen([*(prefix or []), *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)


@pytest.mark.slow
@pytest.mark.parametrize(("sig", "code", "said"), [(signal.SIGTERM, 0, "stopped by SIGTERM"),
                                                   (signal.SIGINT, 130, "interrupted")])
def test_sim_ends_cleanly_on_signals(tmp_path: Path, sig: int, code: int, said: str) -> None:
    truth = tmp_path / "truth.mcap"
    proc = popen([*SIRIUS, "sim", "-i", "virtual", "-c", "sig", "--truth", str(truth)])
    wait_for_line(proc, "sirius sim: chair on")
    time.sleep(0.5)
    returncode, out, err = finish(proc, sig)
    assert returncode == code, err
    assert said in out and SUMMARY.search(out)
    assert "Traceback" not in err
    if sig == signal.SIGINT:
        assert err.strip() == "sirius: error: interrupted"
    log = read_truth(truth)
    assert not log.recovered and len(log.truth) >= 20


@pytest.mark.slow
def test_wait_for_line_loses_no_line() -> None:
    """Lines a call reads past its match are the next call's: every one comes, in order."""
    # the process is still writing while lines are read: readers started per call would race
    writer = "import time\nfor i in range(300):\n    print(f'line {i}')\n    time.sleep(0.002)"
    proc = popen([sys.executable, "-c", writer])
    try:
        assert [wait_for_line(proc, rf"^line {i}$", timeout=10) for i in range(0, 300, 3)] == [
            f"line {i}\n" for i in range(0, 300, 3)]
        assert read_rest(proc).splitlines() == [f"line {i}" for i in range(298, 300)]
    finally:
        proc.kill()
        proc.wait()


def test_python_can_logger_prints_the_chairs_frames() -> None:
    proc = popen([sys.executable, "-m", "can.logger", "-i", "sirius_sim", "-c", "tool",
                  "--bus-kwargs", "seed=1", "motor_tau=0.3"])
    try:
        wait_for_line(proc, "Connected to SimChairBus")
        wait_for_line(proc, "^Can Logger")  # its banner, then one line per frame
        lines = [wait_for_line(proc, "") for _ in range(30)]  # the next 30, none skipped
    finally:
        proc.kill()
        proc.wait()
    ids = [re.search(r"ID:\s+(\w+)", ln) for ln in lines]
    found = {m.group(1) for m in ids if m}
    assert {"181", "281"} <= found
    stamps = [float(m.group(1)) for ln in lines if (m := re.search(r"Timestamp:\s+(\S+)", ln))]
    assert stamps[:3] == [0.0, 0.0, 0.01]


# --------------------------------------------------------------------------- across processes


def drive_across(tmp_path: Path, bus: list[str], prefix: list[str]) -> None:
    """``sirius sim`` and ``sirius drive`` as two processes: the chair drives the script."""
    truth = tmp_path / "truth.mcap"
    sim = popen([*SIRIUS, "sim", *bus, "--truth", str(truth), "--duration", "60"], prefix)
    try:
        wait_for_line(sim, "sirius sim: chair on")
        drive = subprocess.run([*prefix, *SIRIUS, "drive", str(write(tmp_path, SHORT)), *bus],
                               capture_output=True, text=True, timeout=60, check=False)
        assert drive.returncode == 0, drive.stderr
        assert "ended at rest" in drive.stdout
        time.sleep(1.0)  # the chair comes to rest
        returncode, out, err = finish(sim, signal.SIGTERM)
    finally:
        if sim.poll() is None:
            sim.kill()
    assert returncode == 0, err
    found = SUMMARY.search(out)
    assert found is not None, out
    # real-time pacing over a socket: the chair ends within 2 cm of the commanded 0.8 m
    assert abs(float(found["x"]) - 0.8) < 0.02 and abs(float(found["y"])) < 1e-6
    log = read_truth(truth)
    assert abs(log.truth[-1].x - float(found["x"])) < 1e-3


@pytest.mark.slow
@pytest.mark.netns
def test_sim_and_drive_across_processes_over_udp_multicast(tmp_path: Path,
                                                           netns: list[str]) -> None:
    drive_across(tmp_path, ["-i", "udp_multicast", "-c", GROUP], netns)


def wait_for_commands(log: Path, count: int, timeout: float = 30.0) -> None:
    """Wait until the logger's file holds ``count`` wheel-speed commands (a loaded machine
    may take seconds to start a process; a fixed sleep would signal it before its handlers
    exist)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if log.exists() and log.read_text().count(" 201#") >= count:
            return
        time.sleep(0.1)
    raise AssertionError(f"fewer than {count} commands in {log} after {timeout} s")


@pytest.mark.slow
@pytest.mark.netns
@pytest.mark.parametrize(("sig", "said"), [(signal.SIGINT, "sirius: error: interrupted"),
                                           (signal.SIGTERM, "stopped by SIGTERM")])
def test_interrupted_drive_sends_zero_last(tmp_path: Path, netns: list[str], sig: int,
                                           said: str) -> None:
    """Ctrl-C or SIGTERM on ``sirius drive``: exit 130, and the last command is zero."""
    log = tmp_path / "bus.log"
    logger = popen([sys.executable, "-m", "can.logger", "-i", "udp_multicast", "-c", GROUP,
                    "-f", str(log)], netns)
    try:
        wait_for_line(logger, "Can Logger")
        script = write(tmp_path, "[[segment]]\nlinear = 0.4\nduration = 30\n")
        drive = popen([*SIRIUS, "drive", str(script), "-i", "udp_multicast", "-c", GROUP],
                      netns)
        wait_for_commands(log, 60)  # drive is up (signal handlers in place) and sending
        code, _, err = finish(drive, sig)
        assert code == 130 and said in err and "Traceback" not in err, err
        time.sleep(0.5)
    finally:
        finish(logger, signal.SIGINT)
    commands = [line.split("#")[1].split()[0] for line in log.read_text().splitlines()
                if " 201#" in line]  # candump format: (time) channel 201#DATA [R]
    assert len(commands) > 50
    assert bytes.fromhex(commands[-1]) == bytes(CODEC.encode_command(0.0, 0.0).data)
    assert bytes.fromhex(commands[-2]) != bytes(CODEC.encode_command(0.0, 0.0).data)


@pytest.mark.vcan
@pytest.mark.skipif(not Path("/sys/class/net/vcan0").exists(),
                    reason="no SocketCAN vcan0 here (the kernel has no vcan module)")
def test_sim_and_drive_across_processes_over_vcan0(tmp_path: Path) -> None:
    drive_across(tmp_path, ["-i", "socketcan", "-c", "vcan0"], [])
