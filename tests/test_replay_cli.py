"""``sirius replay`` end to end (issue 7 acceptance): recorded drives recovered on the
simulated chair, the run-log contract, refusals, aborts, and a replay across processes."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from can.interfaces.udp_multicast import UdpMulticastBus
from mcap.reader import make_reader

from sirius_cli.bound import CheckSettings
from sirius_cli.cli import run
from sirius_cli.commands.replay import ReplayReport, ReplayRequest
from sirius_cli.commands.replay import replay as replay_recording
from sirius_cli.config import RobotGeometry, SiriusConfig
from sirius_cli.logs import RunLog, read_recording, read_run_log, recording_geometry
from sirius_cli.path import PathModel, build_path
from sirius_cli.recovery import motion_distance
from sirius_drivers.chair import ChairParams
from sirius_drivers.codec import ChairCodec

SIRIUS = [sys.executable, "-m", "sirius_cli"]
GROUP = UdpMulticastBus.DEFAULT_GROUP_IPv4
CODEC = ChairCodec()
STATE_FIELDS = ["t", "piece", "r", "e_x", "e_y", "e_phi", "d_q", "nu", "omega", "k_mov", "x",
                "y", "phi", "x_des", "y_des", "phi_des", "wheel_right", "wheel_left",
                "command_right", "command_left"]


@pytest.fixture(scope="module")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Drives recorded by ``sirius record`` from the simulated chair, once per module."""
    folder = tmp_path_factory.mktemp("recordings")
    out = {}
    for name in ("five_pieces", "straight", "bathroom"):
        path = folder / f"{name}.mcap"
        assert run(["record", "--script", name, "-o", str(path)]) == 0
        out[name] = path
    return out


def path_of(recording: Path) -> PathModel:
    read = read_recording(recording)
    return build_path(read.samples, recording_geometry(read, RobotGeometry()))


def replay(recording: Path, tmp_path: Path, *extra: str) -> tuple[int, RunLog | None]:
    log = tmp_path / f"{recording.stem}.run.mcap"
    code = run(["replay", str(recording), "-o", str(log), *extra])
    return code, read_run_log(log) if log.exists() else None


def distance_to_start(log: RunLog) -> float:
    last = log.states[-1]
    return math.hypot(last.x, last.y)  # recordings start at the origin


@pytest.mark.slow
def test_five_piece_drive_is_recovered(recordings: dict[str, Path], tmp_path: Path) -> None:
    code, log = replay(recordings["five_pieces"], tmp_path)
    assert code == 0 and log is not None
    assert log.meta["outcome"] == "completed"
    model = path_of(recordings["five_pieces"])
    assert len(model.pieces) == 5
    assert max(abs(s.e_y) for s in log.states) < 0.03  # the paper's figure on the chair
    jumps = [e for e in log.events if e.kind == "jump"]
    assert len(jumps) == 4  # every fixed point crossed and logged
    assert log.states[0].piece == 4 and log.states[-1].piece == 0
    assert distance_to_start(log) < 0.05
    truth = log.truth[-1]
    assert math.hypot(truth.x, truth.y) < 0.05


@pytest.mark.slow
@pytest.mark.parametrize("name", ["straight", "bathroom"])
def test_straight_and_in_place_turn_drives(recordings: dict[str, Path], tmp_path: Path,
                                           name: str) -> None:
    code, log = replay(recordings[name], tmp_path)
    assert code == 0 and log is not None
    assert max(abs(s.e_y) for s in log.states) < 0.03
    assert distance_to_start(log) < 0.05


@pytest.mark.slow
def test_initial_error_converges(recordings: dict[str, Path], tmp_path: Path) -> None:
    code, log = replay(recordings["bathroom"], tmp_path, "--initial-error", "0,0.05,0.1")
    assert code == 0 and log is not None
    assert abs(log.states[0].e_y) == pytest.approx(0.05, abs=0.005)
    assert abs(log.states[0].e_phi) == pytest.approx(0.1, abs=0.01)
    assert abs(log.states[-1].e_y) < 0.01
    assert distance_to_start(log) < 0.05


@pytest.mark.slow
def test_run_log_contract_with_the_official_reader(recordings: dict[str, Path],
                                                   tmp_path: Path) -> None:
    code, _ = replay(recordings["straight"], tmp_path)
    assert code == 0
    path = tmp_path / "straight.run.mcap"
    with path.open("rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary is not None
        topics = {c.topic: summary.schemas[c.schema_id].name
                  for c in summary.channels.values()}
        assert topics["/sirius/replay/state"] == "sirius.ReplayState"
        assert topics["/sirius/replay/events"] == "sirius.Event"
        assert topics["/sim/truth"] == "sirius.TruthPose"
        states = [json.loads(m.data) for _, c, m in reader.iter_messages()
                  if c.topic == "/sirius/replay/state"]
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert sorted(states[0]) == sorted(STATE_FIELDS)
    assert len(states) > 100
    meta = metadata["sirius.replay"]
    for key in ("sirius_version", "settings", "source_recording", "source_sha256", "outcome",
                "reason"):
        assert key in meta


@pytest.mark.slow
def test_a_path_that_fails_check_is_refused_unless_forced(tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str],
                                                          ) -> None:
    script = tmp_path / "abrupt.toml"  # a line straight into an in-place turn, no stop
    script.write_text("[[segment]]\nlinear = 0.4\ndistance = 1.0\n"
                      "[[segment]]\nturn_deg = 90\nangular = 1.0\n[[segment]]\nstop = 2\n")
    recording = tmp_path / "abrupt.mcap"
    assert run(["record", "--script", str(script), "-o", str(recording)]) == 0
    capsys.readouterr()
    code, _ = replay(recording, tmp_path)
    err = capsys.readouterr().err
    assert code == 2
    assert "fails sirius check" in err and "--force" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "abrupt.run.mcap").exists()
    code, log = replay(recording, tmp_path, "--force")
    assert code in (0, 1) and log is not None and log.meta["forced"] is True


def test_an_abort_exits_1_with_its_reason(recordings: dict[str, Path], tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    code, log = replay(recordings["straight"], tmp_path, "--initial-error", "0,0.2,0")
    err = capsys.readouterr().err
    assert code == 1
    assert "replay aborted: e_y" in err and "limit" in err
    assert log is not None and log.meta["outcome"] == "aborted"
    assert [e.kind for e in log.events][-1] == "abort"


@pytest.mark.parametrize(
    ("args", "problem"),
    [
        (["--initial-error", "0,1"], "--initial-error takes three numbers"),
        (["--kmov", "-1"], "gains.k_mov = -1.0 is out of range"),
    ],
)
def test_bad_options_are_one_line_exit_2(recordings: dict[str, Path], tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str], args: list[str],
                                         problem: str) -> None:
    code, _ = replay(recordings["straight"], tmp_path, *args)
    err = capsys.readouterr().err
    assert code == 2 and problem in err and len(err.strip().splitlines()) == 1


def test_not_a_recording_is_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bogus = tmp_path / "bogus.mcap"
    bogus.write_bytes(b"not an mcap file at all")
    assert run(["replay", str(bogus)]) == 2
    err = capsys.readouterr().err
    assert str(bogus) in err and "Traceback" not in err


# --------------------------------------------------------------------------- across processes


def popen(args: list[str], prefix: list[str]) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen([*prefix, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env)


def frames(log: Path) -> list[tuple[float, int, bytes]]:
    """(time, id, data) of a candump-format log written by can.logger."""
    out = []
    for line in log.read_text().splitlines():
        stamp, _, frame = line.split()[:3]
        can_id, data = frame.split("#")
        out.append((float(stamp.strip("()")), int(can_id, 16), bytes.fromhex(data)))
    return out


def wait_for(predicate: object, timeout: float = 40.0) -> None:
    assert callable(predicate)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.1)
    raise AssertionError("timed out")


@pytest.mark.slow
@pytest.mark.netns
def test_killing_the_chair_mid_replay_aborts_within_200_ms(
    recordings: dict[str, Path], tmp_path: Path, netns: list[str]
) -> None:
    recording = recordings["straight"]
    x, y, phi = path_of(recording).end_pose
    bus = ["-i", "udp_multicast", "-c", GROUP]
    capture = tmp_path / "bus.log"
    logger = popen([sys.executable, "-m", "can.logger", *bus, "-f", str(capture)], netns)
    sim = popen([*SIRIUS, "sim", *bus, "--pose", f"{x},{y},{phi}"], netns)
    replay = None
    try:
        wait_for(lambda: capture.exists() and capture.read_text().count(" 181#") > 20)
        replay = popen([*SIRIUS, "replay", str(recording), *bus, "-o",
                        str(tmp_path / "run.mcap")], netns)
        wait_for(lambda: capture.read_text().count(" 201#") > 100)  # replaying for 1 s
        sim.kill()
        sim.wait(timeout=10)
        code = replay.wait(timeout=30)
        err = replay.stderr.read() if replay.stderr else ""
        time.sleep(0.5)
    finally:
        for proc in (replay, sim):
            if proc is not None and proc.poll() is None:
                proc.kill()
        logger.send_signal(signal.SIGINT)
        logger.wait(timeout=10)
    assert code == 1, err
    assert "no encoder frame for 200 ms" in err and "Traceback" not in err
    seen = frames(capture)
    last_encoder = max(t for t, i, _ in seen if i == CODEC.encoder_id)
    commands = [(t, d) for t, i, d in seen if i == CODEC.command_id]
    assert commands[-1][1] == bytes(CODEC.encode_command(0.0, 0.0).data)
    assert any(d != commands[-1][1] for _, d in commands[-20:-1])  # it was moving
    assert 0.19 <= commands[-1][0] - last_encoder <= 0.2 + 0.05  # abort within 200 ms
    log = read_run_log(tmp_path / "run.mcap")
    assert log.meta["outcome"] == "aborted"


def test_initial_error_is_refused_on_a_real_bus(recordings: dict[str, Path], tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    # only the simulated chair is really placed off the path; on a bus the odometry would
    # start from a pose the chair is not at and steer it off the path
    code, _ = replay(recordings["straight"], tmp_path, "-i", "virtual", "-c", "sirius-test",
                     "--initial-error", "0,0.05,0")
    err = capsys.readouterr().err
    assert code == 2 and "--initial-error" in err and "real bus" in err
    assert not (tmp_path / "straight.run.mcap").exists()


def _part_size(folder: Path) -> int:
    """Bytes of the temporary file an atomic output is being written to (0: none)."""
    return sum(p.stat().st_size for p in folder.iterdir() if p.name.endswith(".part"))


@pytest.mark.slow
@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 130), (signal.SIGINT, 130)])
def test_a_signal_ends_a_real_time_replay_cleanly(recordings: dict[str, Path], tmp_path: Path,
                                                  sig: int, code: int) -> None:
    log = tmp_path / "run.mcap"
    proc = subprocess.Popen([*SIRIUS, "replay", str(recordings["straight"]), "--realtime",
                             "-o", str(log)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        wait_for(lambda: _part_size(tmp_path) > 2000, timeout=60)  # under way (atomic: a .part)
        assert not log.exists()
        time.sleep(1.0)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == code, err
    assert "interrupted" in err and "Traceback" not in err
    run_log = read_run_log(log)
    assert sorted(tmp_path.iterdir()) == [log]  # renamed into place, no leftover
    assert run_log.meta["outcome"] == "interrupted" and not run_log.recovered
    assert run_log.events[-1].kind == "abort" and len(run_log.states) > 50


def _truncated(recording: Path, tmp_path: Path) -> Path:
    """The recording cut at 80 % of its bytes, as a killed recorder leaves it."""
    cut = tmp_path / f"{recording.stem}.cut.mcap"
    data = recording.read_bytes()
    cut.write_bytes(data[: int(len(data) * 0.8)])
    assert read_recording(cut).recovered
    return cut


@pytest.mark.slow
def test_a_truncated_recording_is_refused_on_a_real_bus_unless_accepted(
        recordings: dict[str, Path], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    cut = _truncated(recordings["five_pieces"], tmp_path)
    code, log = replay(cut, tmp_path, "-i", "virtual", "-c", "sirius-trunc")
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and log is None
    assert line.startswith(f"sirius: error: {cut}: truncated (the file is cut off at byte")
    assert "--accept-truncated" in line
    code, log = replay(cut, tmp_path, "-i", "virtual", "-c", "sirius-trunc",
                       "--accept-truncated")
    assert code == 1 and log is not None  # accepted; no chair on this bus: encoder timeout
    assert "encoder" in log.meta["reason"]


@pytest.mark.slow
def test_a_truncated_recording_replays_on_the_simulated_chair_with_a_note(
        recordings: dict[str, Path], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    cut = _truncated(recordings["five_pieces"], tmp_path)
    code, log = replay(cut, tmp_path)
    out = capsys.readouterr().out
    assert code == 0 and log is not None and log.meta["outcome"] == "completed"
    assert "note: the recording is truncated: the file is cut off at byte" in out


# -- an uneven chair (issue 19): recorded and recovered across its fixed points' neighbourhoods

UNEVEN = ChairParams(motor_tau=0.15, motor_tau_left=0.3, radius_scale_left=0.996, delay=0.02,
                     max_wheel_accel=4.0)
"""The chair of issue 19: motors 0.15 s (right) and 0.3 s (left), left wheel 0.4 % small,
20 ms delay, 4 rad/s²."""
SAMPLES = Path(__file__).resolve().parent.parent / "sample_logs"


def record_uneven(name: str, tmp_path: Path) -> Path:
    """``sirius record --script`` of a sample script on the uneven simulated chair."""
    path = tmp_path / f"{name}.mcap"
    kwargs = [f"{k}={getattr(UNEVEN, k)}" for k in
              ("motor_tau", "motor_tau_left", "radius_scale_left", "delay", "max_wheel_accel")]
    assert run(["record", "--script", str(SAMPLES / f"{name}.toml"), "-o", str(path),
                "--bus-kwargs", *kwargs]) == 0
    return path


def replay_uneven(recording: Path, tmp_path: Path,
                  chair: ChairParams = UNEVEN) -> tuple[ReplayReport, RunLog]:
    """The replay on the same uneven chair (the core ``sirius replay`` calls; not forced:
    the recording must pass ``check``)."""
    output = tmp_path / f"{recording.stem}.run.mcap"
    report = replay_recording(ReplayRequest(recording=recording, output=output,
                                            config=SiriusConfig(), chair=chair))
    return report, read_run_log(output)


def leaving_speeds(model: PathModel, log: RunLog, stretch: float) -> list[float]:
    """K_mov (m/s) of the run's steps within ``stretch`` m of motion distance after the
    fixed point their leg leaves (the leg's piece end, r_max)."""
    tables = {p.index: motion_distance(p, SiriusConfig().gains.b_phi) for p in model.pieces}
    out = []
    for state in log.states:
        r, metres = tables[state.piece]
        if metres[-1] - float(np.interp(state.r, r, metres)) <= stretch:
            out.append(state.k_mov)
    return out


@pytest.mark.slow
@pytest.mark.parametrize(("name", "pieces"),
                         [("five_pieces", 5), ("bathroom", 3), ("long_mixed", 10)])
def test_uneven_chair_recording_passes_check_and_is_recovered(
    name: str, pieces: int, tmp_path: Path
) -> None:
    """A sample drive recorded on the uneven chair: every stop labelled where the chair came
    to rest (no line runs into a turn); ``check`` passes it — its braking curls reach past
    the 10.7 mm the ramp-up alone crosses slowly, within the 23 mm braking creep where the
    projection is unique for d_q up to well over the 20 mm the recovery leaves a fixed
    point with (docs/fixed_points.md); and the replay on the same chair, not forced,
    completes with a clean jump at every fixed point, crosses every leaving neighbourhood
    below jump_speed, and stays within issue 15's targets."""
    recording = record_uneven(name, tmp_path)
    model = path_of(recording)
    assert len(model.pieces) == pieces
    report_json = tmp_path / "check.json"
    assert run(["check", str(recording), "--json", str(report_json)]) == 0
    checked = json.loads(report_json.read_text())
    braking = [w for w in checked["waivers"] if w["side"] == "end"]
    settings = CheckSettings()
    assert braking
    assert all(w["reach"] <= settings.neighbourhood_end for w in braking)
    assert all(w["unique_within"] is None or w["unique_within"] > settings.leaving_error
               for w in braking)
    report, log = replay_uneven(recording, tmp_path)
    assert report.outcome.outcome == "completed", report.outcome.reason
    jumps = [e for e in log.events if e.kind == "jump"]
    assert report.outcome.jumps == len(jumps) == len(model.pieces) - 1
    assert max(abs(s.e_y) for s in log.states) < 0.015  # measured 0.43–0.86 cm
    # each leg leaves its fixed point with d_q ≤ 2 jump_distance (measured ≤ 1.3 cm), and the
    # law does not let it grow while the chair creeps out of the neighbourhood
    assert max(s.d_q for s in log.states) < settings.leaving_error
    speeds = leaving_speeds(model, log, settings.neighbourhood_end)
    assert speeds and max(speeds) <= SiriusConfig().recovery.jump_speed + 1e-9
    # the true pose at rest: the replaying chair starts where the recording's truly ended,
    # and the recording truly started at the origin
    assert report.outcome.rest_truth is not None
    x, y, _ = report.outcome.rest_truth
    assert math.hypot(x, y) < 0.015


@pytest.mark.slow
def test_a_real_bus_with_the_default_chair_table_is_reminded_to_identify(
        recordings: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """On a bus (here one where no chair answers: the replay aborts at the encoder timeout)
    the default ``[chair]`` table gets a note; a configured table and the simulated chair
    (whose table it is) do not."""
    code, _ = replay(recordings["straight"], tmp_path, "-i", "virtual", "-c", "sirius-table")
    out = capsys.readouterr().out
    assert code == 1 and "run `sirius identify`" in out
    config = tmp_path / "chair.toml"
    config.write_text("[chair]\nmotor_lag = 0.15\ndelay = 0.02\n")
    code, _ = replay(recordings["straight"], tmp_path, "-i", "virtual", "-c", "sirius-table",
                     "--config", str(config))
    assert code == 1 and "sirius identify" not in capsys.readouterr().out
    code, _ = replay(recordings["straight"], tmp_path)
    assert code == 0 and "sirius identify" not in capsys.readouterr().out
