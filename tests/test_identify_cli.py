"""``sirius identify``: live on the in-process chair, from run logs, raw recordings and
captures; the [chair] table it writes; exit 1 for a poor fit, 2 for bad input."""

from __future__ import annotations

from pathlib import Path

import can
import pytest
from conftest import sirius

from sirius_cli.config import ChairDynamics, load_config
from sirius_cli.logs import RawFrameReader
from sirius_drivers.codec import ChairCodec

CODEC = ChairCodec()


def chair_config(tmp_path: Path, lag: float, delay: float, accel: float) -> Path:
    path = tmp_path / "sirius.toml"
    path.write_text(f"[chair]\nmotor_lag = {lag}\ndelay = {delay}\nmax_wheel_accel = {accel}\n")
    return path


def test_live_on_the_simulated_chair_writes_a_chair_table(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = chair_config(tmp_path, 0.3, 0.045, 6.0)
    out = tmp_path / "chair.toml"
    code, stdout, _ = sirius(["identify", "--config", str(config), "-o", str(out)], capsys)
    assert code == 0, stdout
    assert "live manoeuvre on the simulated chair" in stdout and "right wheel" in stdout
    found = load_config(out).chair  # the table --config accepts
    assert found.motor_lag == pytest.approx(0.3, rel=0.1)
    assert found.delay == pytest.approx(0.045, abs=0.005)
    assert found.max_wheel_accel == pytest.approx(6.0, rel=0.1)
    assert found.max_wheel_speed == ChairDynamics().max_wheel_speed


def test_an_uneven_chair_gets_a_table_with_the_left_wheels_own_lag(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = chair_config(tmp_path, 0.15, 0.02, 4.0)
    config.write_text(config.read_text() + "motor_lag_left = 0.3\n")  # the simulated chair's
    out = tmp_path / "chair.toml"
    code, stdout, _ = sirius(["identify", "--config", str(config), "-o", str(out)], capsys)
    assert code == 0, stdout
    assert "the right wheel's, the left's below" in out.read_text()
    found = load_config(out).chair
    assert found.motor_lag == pytest.approx(0.15, rel=0.1)
    assert found.motor_lag_left == pytest.approx(0.3, rel=0.1)
    assert found.max_wheel_accel_left == 0.0  # alike: the symmetric fit's


@pytest.fixture(scope="module")
def drive(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A raw recording of a scripted drive and the run log of its replay (default chair)."""
    folder = tmp_path_factory.mktemp("drive")
    rec, run = folder / "rec.mcap", folder / "rec.run.mcap"
    script = folder / "s.toml"
    script.write_text("[[segment]]\nlinear = 0.4\ndistance = 1.0\n[[segment]]\nstop = 0.6\n"
                      "[[segment]]\nlinear = 0.3\nangular = 0.4\nduration = 3\n"
                      "[[segment]]\nstop = 0.6\n")
    from sirius_cli.cli import run as cli  # noqa: PLC0415

    assert cli(["record", "--script", str(script), "--raw", "-o", str(rec)]) == 0
    assert cli(["replay", str(rec), "-o", str(run)]) == 0
    return {"rec": rec, "run": run, "folder": folder}


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["rec", "run"])
def test_from_a_raw_recording_and_a_run_log(
    drive: dict[str, Path], kind: str, capsys: pytest.CaptureFixture[str]
) -> None:
    code, stdout, _ = sirius(["identify", str(drive[kind])], capsys)
    assert code == 0, stdout
    assert {"rec": "(raw frames)", "run": "(run log)"}[kind] in stdout
    row = next(line for line in stdout.splitlines() if "both wheels" in line)
    lag, delay = float(row.split()[2]), float(row.split()[6])
    assert lag == pytest.approx(0.2, rel=0.05) and abs(delay - 30.0) < 5.0  # the default chair


@pytest.mark.slow
def test_from_any_capture_and_refusing_a_poor_fit(
    drive: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    good, bad = drive["folder"] / "bus.asc", drive["folder"] / "bad.asc"
    with can.Logger(str(good)) as keep, can.Logger(str(bad)) as spoil:
        for msg in RawFrameReader(drive["rec"]):
            keep(msg)
            spoilt = msg
            if msg.arbitration_id == CODEC.command_id:  # commands the chair did not obey
                right, left = CODEC.decode_command(msg)
                spoilt = CODEC.encode_command(-left, right, timestamp=msg.timestamp)
            spoil(spoilt)
    out = drive["folder"] / "chair.toml"
    code, stdout, _ = sirius(["identify", str(good), "-o", str(out)], capsys)
    assert code == 0 and "(capture)" in stdout and out.exists()
    out.unlink()
    code, _, err = sirius(["identify", str(bad), "-o", str(out)], capsys)
    assert code == 1 and "fit too poor to trust" in err and not out.exists()


def test_bad_input_is_one_line_and_exit_2(
    tmp_path: Path, drive: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    plain = tmp_path / "plain.mcap"
    assert sirius(["record", "--script", "corridor", "--duration", "3", "-o", str(plain)],
                  capsys)[0] == 0
    cases = [
        ([str(plain)], "no WheelSpeedCmd frame"),
        ([str(tmp_path / "missing.mcap")], "no such file"),
        ([str(drive["run"]), "-i", "virtual"], "not both"),
        ([str(drive["run"]), "-o", str(drive["run"])], "is an input of this run"),
    ]
    for args, words in cases:
        code, _, err = sirius(["identify", *args], capsys)
        assert code == 2 and words in err and err.count("\n") == 1, err


def test_a_real_bus_needs_confirmation(capsys: pytest.CaptureFixture[str],
                                       monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("sys.stdin", __import__("io").StringIO("n\n"))
    with can.Bus(interface="virtual", channel="identify-ask") as chair_side:
        code, out, _ = sirius(["identify", "-i", "virtual", "-c", "identify-ask"], capsys)
        assert code == 130 and "clear to move?" in out
        assert chair_side.recv(0.1) is None  # nothing was sent
