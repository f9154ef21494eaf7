"""``sirius record`` (issue 4): in-process, as a subprocess under signals, and across processes.

The cross-process test runs ``sirius sim``, ``sirius record`` and ``sirius drive`` as three
processes over python-can's ``udp_multicast`` inside a network namespace made (and deleted)
here, never on the host's network; it skips where ``ip netns add`` is not permitted. The
signal tests run the in-process chair in real time (python-can's ``CAN_CONFIG`` gives the
``sirius_sim`` bus ``clock=real``), so a recording is under way when the signal comes.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import can
import numpy as np
import pytest
from can.interfaces.udp_multicast import UdpMulticastBus
from typer.testing import CliRunner

from sirius_cli.cli import app, run
from sirius_cli.config import Decimation, RobotGeometry
from sirius_cli.logs import RawFrameReader, read_recording, read_truth, recording_geometry
from sirius_cli.path import PathModel, build_path
from sirius_drivers.codec import ChairCodec
from sirius_drivers.script import sample_script

RUNNER = CliRunner()
CODEC = ChairCodec()
SIRIUS = [sys.executable, "-m", "sirius_cli"]
GROUP = UdpMulticastBus.DEFAULT_GROUP_IPv4
SUMMARY = re.compile(r"(?P<samples>\d+) samples, (?P<stops>\d+) stops, (?P<m>\S+) m driven in "
                     r"(?P<s>\S+) s \((?P<enc>\d+) encoder frames of (?P<frames>\d+) seen")
SHORT = ("[joystick]\nlinear_accel = 1.0\nangular_accel = 2.0\n"
         "[[segment]]\nlinear = 0.5\ndistance = 0.8\n[[segment]]\nstop = 0.8\n"
         "[[segment]]\nturn_deg = 90\nangular = 1.0\n[[segment]]\nstop = 0.8\n"
         "[[segment]]\nlinear = 0.4\nangular = 0.4\nangle = 0.8\n")


def record_cli(*args: str) -> tuple[int, str, str]:
    result = RUNNER.invoke(app, ["record", *args])
    return result.exit_code, result.stdout, result.stderr


# --------------------------------------------------------------------------- in-process


def test_scripted_drive_makes_a_recording_check_reads(tmp_path: Path) -> None:
    out = tmp_path / "drive.mcap"
    code, stdout, stderr = record_cli("--script", "bathroom", "-o", str(out))
    assert code == 0, stderr
    found = SUMMARY.search(stdout)
    assert found is not None, stdout
    end = re.search(r"end of the script; the simulated chair truly ended at x=(\S+) m "
                    r"y=(\S+) m", stdout)
    assert end is not None, stdout
    assert math.hypot(float(end[1]) - 2.0, float(end[2]) - 1.0) < 0.01
    got = read_recording(out)
    assert int(found["samples"]) == len(got.samples) > 200
    assert int(found["stops"]) == int(got.samples.stop.sum()) >= 1
    meta = got.meta
    assert set(meta) >= {"geometry", "decimation", "bus", "dbc", "signals", "start_time",
                         "stats", "script", "sim_end_pose"}
    assert meta["bus"]["interface"] == "sirius_sim" and meta["script"].endswith("bathroom.toml")
    assert recording_geometry(got, RobotGeometry(0.5, 0.5, 100)) == RobotGeometry()
    assert run(["check", str(out)]) in (0, 1)  # check reads it (its verdict is its own)


def test_options_reach_the_recording(tmp_path: Path) -> None:
    config = tmp_path / "sirius.toml"
    config.write_text("[geometry]\nwheel_radius = 0.17\n")
    out = tmp_path / "opts.mcap"
    code, _, stderr = record_cli("-i", "sirius_sim", "--config", str(config), "--delta-max",
                                 "200000", "--stop-time", "0.3", "--duration", "5",
                                 "-o", str(out))
    assert code == 0, stderr
    meta = read_recording(out).meta
    assert meta["geometry"]["wheel_radius"] == 0.17
    assert meta["decimation"] == {"delta_max": 200000, "stop_time": 0.3,
                                  "still_counts": Decimation().still_counts}
    assert meta["script"].endswith("corridor.toml")  # -i sirius_sim drives the default
    assert meta["end"] == "duration" and meta["stats"]["elapsed"] == pytest.approx(5.0, abs=0.02)


def test_from_log_gives_the_live_recording(tmp_path: Path) -> None:
    live = tmp_path / "live.mcap"
    assert record_cli("--script", "bathroom", "--raw", "-o", str(live))[0] == 0
    frames = list(RawFrameReader(live))
    assert CODEC.command_id in {m.arbitration_id for m in frames}  # --raw: the commands too
    asc = tmp_path / "capture.asc"
    with can.Logger(asc) as writer:
        for frame in frames:
            writer(frame)
    for capture in (live, asc):
        out = tmp_path / f"from_{capture.suffix[1:]}.mcap"
        code, stdout, stderr = record_cli("--from-log", str(capture), "-o", str(out))
        assert code == 0, stderr
        assert "end of the capture" in stdout
        got = read_recording(out)
        assert got.samples == read_recording(live).samples
        assert got.meta["source_log"] == str(capture)


@pytest.mark.parametrize(("args", "message"), [
    ([], "no CAN bus: give -i/-c"),
    (["--script", "bathroom", "-i", "virtual"], "--script drives the in-process simulated"),
    (["--from-log", "x.asc", "-i", "virtual"], "--from-log reads a capture"),
    (["--from-log", "{tmp}/missing.blf"], r"missing\.blf: no such capture file"),
    (["--script", "nosuch"], "nosuch: no such drive script"),
    (["--script", "bathroom", "--duration", "0"], "--duration 0.0 must be positive"),
    (["--script", "bathroom", "--delta-max", "0"], r"decimation\.delta_max = 0"),
    (["--script", "bathroom", "--dbc", "{tmp}/none.dbc"], r"none\.dbc: DBC file not found"),
    (["-i", "no-such-interface"], "cannot open CAN bus no-such-interface"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                          args: list[str], message: str) -> None:
    out = tmp_path / "out.mcap"
    argv = ["record", *[a.format(tmp=tmp_path) for a in args], "-o", str(out)]
    assert run(argv) == 2
    err = capsys.readouterr().err.strip()
    assert re.search(message, err), err
    assert err.startswith("sirius: error: ") and "\n" not in err
    assert not out.exists()  # nothing was created for a refused run


@pytest.mark.parametrize(("out", "message"), [
    ("{tmp}", "cannot create the file: it is a directory"),
    ("{tmp}/no/dir/x.mcap", "cannot create the file: No such file or directory"),
    ("/dev/full", "/dev/full: cannot write: No space left on device"),
])
def test_unwritable_output_is_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                     out: str, message: str) -> None:
    if out == "/dev/full" and not Path(out).exists():
        pytest.skip("no /dev/full here")
    assert run(["record", "--script", "bathroom", "-o", out.format(tmp=tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("sirius: error: ") and message in err and "\n" not in err


@pytest.mark.slow
def test_live_bus_is_filtered_unless_raw(tmp_path: Path) -> None:
    """A virtual bus fed at 200 Hz from a thread: the commands reach only a --raw recording."""
    channel = f"rec-{uuid.uuid4().hex}"
    stop = threading.Event()

    def feed() -> None:
        with can.Bus(interface="virtual", channel=channel) as bus:
            n = 0
            while not stop.wait(0.005):
                n += 40
                bus.send(CODEC.encode_counts(n, n))
                bus.send(CODEC.encode_command(1.0, 1.0))

    sender = threading.Thread(target=feed, daemon=True)
    sender.start()
    try:
        for raw in (False, True):
            out = tmp_path / f"raw{raw}.mcap"
            args = ["-i", "virtual", "-c", channel, "--duration", "0.8", "-o", str(out)]
            code, stdout, stderr = record_cli(*args, *(["--raw"] if raw else []))
            assert code == 0, stderr
            assert "--duration reached" in stdout
            stats = read_recording(out).meta["stats"]
            assert stats["samples"] > 20
            assert stats["other_frames"] == (stats["raw_frames"] // 2 if raw else 0)
            assert (stats["raw_frames"] > 100) == raw
    finally:
        stop.set()
        sender.join()


def test_bus_from_python_cans_configuration(tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    monkeypatch.setenv("CAN_CHANNEL", "from-env")
    out = tmp_path / "env.mcap"
    code, stdout, stderr = record_cli("--duration", "0.2", "-o", str(out))
    assert code == 0, stderr
    assert stdout.startswith("sirius record: recording Virtual bus channel from-env")
    bus = read_recording(out).meta["bus"]
    assert (bus["interface"], bus["channel"]) == ("virtual", "from-env")


# --------------------------------------------------------------------------- signals


def popen(args: list[str], prefix: list[str] | None = None,
          env: dict[str, str] | None = None) -> subprocess.Popen[str]:
    return subprocess.Popen([*(prefix or []), *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})})


REAL_TIME = {"CAN_CONFIG": json.dumps({"clock": "real"})}


def wait_for_file(path: Path, timeout: float = 20.0) -> float:
    """Wait until the recorder has written its first chunk; return time.time() then."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and path.stat().st_size > 0:
            return time.time()
        time.sleep(0.02)
    raise AssertionError(f"{path} was not written")


@pytest.mark.slow
@pytest.mark.parametrize(("sig", "said"), [(signal.SIGINT, "Ctrl-C (SIGINT)"),
                                           (signal.SIGTERM, "SIGTERM")])
def test_live_bus_recording_stopped_by_a_signal_exits_0(tmp_path: Path, sig: int,
                                                        said: str) -> None:
    out = tmp_path / "live.mcap"
    proc = popen([*SIRIUS, "record", "-i", "virtual", "-c", "quiet", "-o", str(out)])
    assert proc.stdout is not None
    assert proc.stdout.readline().startswith("sirius record: recording")
    time.sleep(2.4)  # past the 2 s no-encoder warning
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=20)
    assert proc.returncode == 0, stderr
    assert f"stopped by {said}" in stdout
    assert "warning: no encoder frame (EncoderCounts, 0x181) for 2 s" in stderr
    got = read_recording(out)
    assert not got.recovered and got.meta["end"] == "stopped"


@pytest.mark.slow
def test_ctrl_c_during_a_script_is_130_and_the_file_is_finalised(tmp_path: Path) -> None:
    out = tmp_path / "int.mcap"
    proc = popen([*SIRIUS, "record", "--script", "corridor", "-o", str(out)], env=REAL_TIME)
    wait_for_file(out)
    time.sleep(2.0)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=20)
    assert proc.returncode == 130, stderr
    assert stderr.strip().endswith("sirius: error: interrupted") and "Traceback" not in stderr
    found = SUMMARY.search(stdout)
    assert found is not None and "stopped by Ctrl-C" in stdout
    got = read_recording(out)
    assert not got.recovered and len(got.samples) == int(found["samples"]) > 20
    assert got.samples.t[-1] > 1.5


@pytest.mark.slow
def test_sigkill_leaves_a_recovered_recording_losing_about_a_second(tmp_path: Path) -> None:
    out = tmp_path / "killed.mcap"
    proc = popen([*SIRIUS, "record", "--script", "corridor", "-o", str(out)], env=REAL_TIME)
    wait_for_file(out)
    time.sleep(3.0)
    killed_at = time.time()
    proc.kill()
    proc.communicate(timeout=20)
    got = read_recording(out)
    assert got.recovered and "footer" in got.recovery_note
    recorded_until = got.meta["start_time_ns"] / 1e9 + float(got.samples.t[-1])
    assert killed_at - recorded_until < 1.3  # flushed once a second (+ one Δ_max step)
    assert len(got.samples) > 20
    checked = subprocess.run([*SIRIUS, "check", str(out)], capture_output=True, text=True,
                             timeout=60, check=False)
    assert checked.returncode in (0, 1), checked.stderr
    assert "recovered from a truncated recording" in checked.stdout


# --------------------------------------------------------------------------- across processes


def curve_gap(a: np.ndarray, b: np.ndarray) -> float:
    """Largest distance from a point of ``a`` to the nearest point of ``b`` (m)."""
    return float(np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)).min(axis=1).max())


def dense_xy(model: PathModel) -> np.ndarray:
    return np.concatenate([np.column_stack(p.dense(8)[1][:2]) for p in model.pieces])


def stop(proc: subprocess.Popen[str], sig: int) -> tuple[int, str, str]:
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=20)
    return proc.returncode, stdout, stderr


@pytest.mark.slow
@pytest.mark.netns
def test_sim_drive_and_record_as_three_processes_over_udp_multicast(
        tmp_path: Path, netns: list[str]) -> None:
    bus = ["-i", "udp_multicast", "-c", GROUP]
    truth, out, script = tmp_path / "truth.mcap", tmp_path / "rec.mcap", tmp_path / "d.toml"
    script.write_text(SHORT)
    sim = popen([*SIRIUS, "sim", *bus, "--truth", str(truth), "--duration", "60"], netns)
    rec = popen([*SIRIUS, "record", *bus, "-o", str(out)], netns)
    try:
        assert sim.stdout is not None and rec.stdout is not None
        assert "sirius sim: chair on" in sim.stdout.readline()
        assert rec.stdout.readline().startswith("sirius record: recording")
        time.sleep(1.0)  # a standstill longer than stop_time before the drive: a stop
        drive = subprocess.run([*netns, *SIRIUS, "drive", str(script), *bus],
                               capture_output=True, text=True, timeout=60, check=False)
        assert drive.returncode == 0, drive.stderr
        time.sleep(1.0)  # the chair comes to rest, the recorder sees it
        rec_code, rec_out, rec_err = stop(rec, signal.SIGINT)
        sim_code, _, sim_err = stop(sim, signal.SIGTERM)
    finally:
        for proc in (sim, rec):
            if proc.poll() is None:
                proc.kill()
    assert (rec_code, sim_code) == (0, 0), rec_err + sim_err
    assert "stopped by Ctrl-C" in rec_out
    recording = read_recording(out)
    model = build_path(recording.samples, recording_geometry(recording, RobotGeometry()))
    poses = np.array([(p.x, p.y) for p in read_truth(truth).truth])
    assert math.hypot(*poses[-1]) > 0.8  # it drove
    # the recorded path and the chair's true path lie within 1 cm of each other, all along
    assert curve_gap(poses, dense_xy(model)) < 0.01
    assert curve_gap(dense_xy(model), poses) < 0.01
    # the standstill before the drive started is a stop (the chair creeps to rest for over
    # a second after a drive, so the script's short pauses need not be)
    assert recording.meta["stats"]["stops"] >= 1 and recording.samples.stop[1]


def test_sample_scripts_exist() -> None:
    assert sample_script("bathroom").is_file() and sample_script("corridor").is_file()
