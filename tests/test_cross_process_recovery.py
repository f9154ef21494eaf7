"""Issue 15 item 8: ``record`` → ``identify`` → ``replay`` on a lagging chair, across processes.

Four separate processes over python-can's ``udp_multicast``, inside a network namespace made
(and deleted) by the ``netns`` fixture, never on the host's network (it skips where ``ip
netns add`` is not permitted): ``sirius sim`` is a chair with a command delay, a motor lag
and an acceleration limit, writing its true pose; ``sirius record`` and ``sirius drive`` make
a recording; ``sirius identify`` drives its live manoeuvre and writes a ``[chair]`` table;
``sirius replay`` recovers the recording with that table. Everything runs in real time, so
the figures carry the real scheduling jitter of the machine.
"""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
from can.interfaces.udp_multicast import UdpMulticastBus

from sirius_cli.logs import read_recording, read_run_log, read_truth
from sirius_cli.records import TruthPose
from tests.conftest import popen

SIRIUS = [sys.executable, "-m", "sirius_cli"]
BUS = ["-i", "udp_multicast", "-c", UdpMulticastBus.DEFAULT_GROUP_IPv4]
LAG, DELAY, ACCEL = 0.25, 0.03, 3.0
"""The simulated chair's true motor lag (s), command delay (s), wheel acceleration limit
(rad/s²): an ordinary powered wheelchair (issue 15)."""
CHAIR = ["--motor-tau", str(LAG), "--delay", str(DELAY), "--max-wheel-accel", str(ACCEL)]
# a straight, an in-place turn and a 15 cm-radius arc; the stops are long enough for the
# lagging, acceleration-limited chair to stand still for the recorder's 0.5 s stop rule
DRIVE = ("[joystick]\nlinear_accel = 1.0\nangular_accel = 2.0\n"
         "[[segment]]\nlinear = 0.4\ndistance = 0.8\n[[segment]]\nstop = 2.2\n"
         "[[segment]]\nturn_deg = 90\nangular = 1.0\n[[segment]]\nstop = 2.2\n"
         "[[segment]]\nlinear = 0.15\nangular = 1.0\nangle = 1.2\n")
REST = 0.5
"""s the chair is left alone after the replay, for the truth to show it at rest."""


def stop(proc: subprocess.Popen[str], sig: int) -> tuple[int, str, str]:
    """Signal ``proc`` and collect it: exit code, stdout, stderr."""
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=20)
    return proc.returncode, out, err


def run(args: list[str], prefix: list[str], timeout: float) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*prefix, *SIRIUS, *args], capture_output=True, text=True,
                          timeout=timeout, check=False)


def pose_at(truth: list[TruthPose], t: float) -> tuple[float, float, float]:
    """The true pose (m, m, rad) at truth time ``t`` s, linearly interpolated."""
    times = np.array([p.t for p in truth])
    return (float(np.interp(t, times, [p.x for p in truth])),
            float(np.interp(t, times, [p.y for p in truth])),
            float(np.interp(t, times, [p.phi for p in truth])))


def since(log_meta: dict[str, object], truth_meta: dict[str, object]) -> float:
    """When a file began, in the truth file's time (s), from both files' ``start_time_ns``."""
    began, origin = log_meta["start_time_ns"], truth_meta["start_time_ns"]
    assert isinstance(began, int) and isinstance(origin, int)
    return (began - origin) * 1e-9


@pytest.mark.slow
@pytest.mark.netns
def test_record_identify_replay_as_separate_processes_on_a_lagging_chair(
        tmp_path: Path, netns: list[str]) -> None:
    truth_file, rec, run_log = tmp_path / "truth.mcap", tmp_path / "rec.mcap", tmp_path / "run.mcap"
    chair, script = tmp_path / "chair.toml", tmp_path / "drive.toml"
    script.write_text(DRIVE)
    sim = popen([*SIRIUS, "sim", *BUS, *CHAIR, "--truth", str(truth_file), "--duration", "90"],
                netns)
    recorder = popen([*SIRIUS, "record", *BUS, "-o", str(rec)], netns)
    try:
        assert sim.stdout is not None and recorder.stdout is not None
        assert "sirius sim: chair on" in sim.stdout.readline()
        assert recorder.stdout.readline().startswith("sirius record: recording")
        drive = run(["drive", str(script), *BUS], netns, timeout=30)
        assert drive.returncode == 0, drive.stderr
        time.sleep(0.5)  # the recorder sees the standstill the drive ended in
        rec_code, _, rec_err = stop(recorder, signal.SIGINT)
        assert rec_code == 0, rec_err
        identify = run(["identify", *BUS, "--yes", "-o", str(chair)], netns, timeout=40)
        assert identify.returncode == 0, identify.stdout + identify.stderr
        replay = run(["replay", str(rec), *BUS, "--config", str(chair), "-o", str(run_log)],
                     netns, timeout=60)
        time.sleep(REST)
        sim_code, _, sim_err = stop(sim, signal.SIGTERM)
    finally:
        for proc in (sim, recorder):
            if proc.poll() is None:
                proc.kill()
                proc.communicate(timeout=10)
    print(identify.stdout, replay.stdout, sep="\n")  # the figures, for pytest -s
    assert replay.returncode == 0, replay.stdout + replay.stderr
    assert sim_code == 0, sim_err

    # identify's estimates: lag and acceleration within 10 %, delay within 5 ms (issue 15)
    found = tomllib.loads(chair.read_text())["chair"]
    assert abs(found["motor_lag"] - LAG) <= 0.1 * LAG
    assert abs(found["max_wheel_accel"] - ACCEL) <= 0.1 * ACCEL
    assert abs(found["delay"] - DELAY) <= 0.005

    log = read_run_log(run_log)
    assert log.meta["outcome"] == "completed", log.meta["reason"]
    max_e_y = max(abs(s.e_y) for s in log.states)
    assert max_e_y <= 0.015

    # the true pose at rest is within 1.5 cm of where the recording began
    truth = read_truth(truth_file)
    poses = truth.truth
    recording = read_recording(rec)
    began = since(recording.meta, truth.meta)
    x0, y0, _ = pose_at(poses, began)
    last = [p for p in poses if p.t >= poses[-1].t - REST / 2]
    creep = max(math.hypot(p.x - last[-1].x, p.y - last[-1].y) for p in last)
    assert creep < 1e-3, f"still moving: {creep * 1e3:.1f} mm in the last {REST / 2} s"
    moved = max(math.hypot(p.x - x0, p.y - y0) for p in poses)
    assert moved > 0.7, f"drove only {moved:.2f} m from the start"  # the 0.8 m straight
    rest = math.hypot(last[-1].x - x0, last[-1].y - y0)
    # what identify's manoeuvre left between the recording's end and the replay's start (the
    # replay's odometry starts from the recording's end pose): not asserted, reported
    x1, y1, phi1 = pose_at(poses, began + recording.meta["stats"]["elapsed"])
    x2, y2, phi2 = pose_at(poses, since(log.meta, truth.meta))
    turned = math.degrees(math.remainder(phi2 - phi1, math.tau))
    print(f"figures: lag {found['motor_lag']:.4f} s, delay {found['delay'] * 1e3:.1f} ms, "
          f"accel {found['max_wheel_accel']:.3f} rad/s2, max |e_y| {max_e_y * 100:.2f} cm, "
          f"rest {rest * 100:.2f} cm from the start; identify moved the chair "
          f"{math.hypot(x2 - x1, y2 - y1) * 100:.2f} cm, {turned:.2f} deg")
    assert rest <= 0.015
