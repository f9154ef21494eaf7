"""The sirius_sim python-can interface: frames, clocks, determinism, options, faults."""

from __future__ import annotations

import itertools
import math
import time
from pathlib import Path

import can
import pytest

from sirius_cli.config import RobotGeometry
from sirius_cli.errors import BadInputError, ConfigError
from sirius_cli.kinematics import wheel_speeds
from sirius_drivers.chair import Chair, ChairParams
from sirius_drivers.codec import ChairCodec, ChairState, wrap_int32
from sirius_drivers.driving import drive_in_sim
from sirius_drivers.script import parse_script
from sirius_drivers.simbus import ChairNode, SimChairBus, parse_pose

CODEC = ChairCodec()
GEOM = RobotGeometry()
STRAIGHT = parse_script("[[segment]]\nlinear = 0.4\ndistance = 2.0\n")


def sim_bus(**kwargs: object) -> SimChairBus:
    bus = can.Bus(interface="sirius_sim", channel="test", ignore_config=True, **kwargs)
    assert isinstance(bus, SimChairBus)
    return bus


def frames_for(bus: can.BusABC, seconds: float) -> list[can.Message]:
    out = []
    while True:
        msg = bus.recv(1.0)
        assert msg is not None
        if msg.timestamp > seconds + 1e-9:
            return out
        out.append(msg)


def signature(frames: list[can.Message]) -> list[tuple[float, int, bytes]]:
    return [(m.timestamp, m.arbitration_id, bytes(m.data)) for m in frames]


def test_entry_point_gives_the_simulated_chair() -> None:
    with sim_bus() as bus:
        assert "simulated chair" in bus.channel_info
        assert "sirius_sim" in can.interfaces.VALID_INTERFACES


def test_frame_schedule_in_simulated_time() -> None:
    with sim_bus() as bus:
        frames = frames_for(bus, 1.0)
    encoders = [m for m in frames if m.arbitration_id == CODEC.encoder_id]
    status = [m for m in frames if m.arbitration_id == CODEC.status_id]
    assert [m.timestamp for m in encoders] == pytest.approx([k / 100 for k in range(101)])
    assert [m.timestamp for m in status] == pytest.approx([k / 10 for k in range(11)])
    assert [CODEC.decode_status(m).counter for m in status] == list(range(11))
    assert all(CODEC.decode_status(m).state == ChairState.IDLE for m in status)
    stamps = [m.timestamp for m in frames]
    assert stamps == sorted(stamps)


def test_rates_are_configurable() -> None:
    with sim_bus(rate=50, status_rate=0) as bus:
        frames = frames_for(bus, 1.0)
    assert {m.arbitration_id for m in frames} == {CODEC.encoder_id}
    assert len(frames) == 51


def test_bus_chair_equals_the_pure_model() -> None:
    """A command read after the frame at t is applied from t, before the next tick."""
    right, left = wheel_speeds(0.4, 0.2, GEOM.wheel_radius, GEOM.half_track)
    on_wire = CODEC.decode_command(CODEC.encode_command(right, left))  # 1e-4 rad/s steps
    chair = Chair(ChairParams(delay=0.0, max_wheel_accel=15.0))  # the next tick shows it
    expected = []
    for k in range(60):
        expected.append(chair.counts())
        chair.command(*on_wire)
        chair.advance_to((k + 1) / 100)
    got = []
    with sim_bus(delay=0.0, max_wheel_accel=15.0) as bus:
        while len(got) < 60:
            msg = bus.recv()
            assert msg is not None
            if msg.arbitration_id == CODEC.encoder_id:
                got.append(CODEC.decode_counts(msg))
                bus.send(CODEC.encode_command(right, left))
    assert got == [tuple(wrap_int32(n) for n in c) for c in expected]
    assert got[1] != got[0]  # the first command moved the wheels by the next tick


def test_two_metres_straight_through_the_bus() -> None:
    result = drive_in_sim(STRAIGHT, seed=1)
    assert math.hypot(result.truth.x - 2.0, result.truth.y) < 0.01
    counts = [CODEC.decode_counts(m) for m in result.frames
              if m.arbitration_id == CODEC.encoder_id]
    n_right, n_left = counts[-1]
    expected = 2.0 / GEOM.wheel_radius * GEOM.counts_per_rad
    assert abs(n_right - expected) < 0.01 / GEOM.wheel_radius * GEOM.counts_per_rad
    assert n_right == n_left == result.final.counts_right
    assert result.final.state is ChairState.DRIVING  # still under (zero) command at the end


def test_zero_radius_turn_through_the_bus() -> None:
    turn = parse_script("[[segment]]\nturn = 6.283185307179586\n")
    result = drive_in_sim(turn, pose="0.5,0.5,0")
    assert math.hypot(result.truth.x - 0.5, result.truth.y - 0.5) < 1e-3
    assert result.truth.phi == pytest.approx(2 * math.pi, abs=5e-3)


FAULTY = {"slip": 0.01, "encoder_noise": 2.0, "drop_rate": 0.05, "delay_rate": 0.05}


def test_same_seed_same_frames() -> None:
    runs = [signature(list(drive_in_sim(STRAIGHT, seed=seed, **FAULTY).frames))
            for seed in (7, 7, 8)]
    assert runs[0] == runs[1]
    assert runs[0] != runs[2]


def test_faults_drop_and_delay_encoder_frames() -> None:
    with sim_bus(drop_rate=0.2, delay_rate=0.2, delay_max=0.05, seed=3) as bus:
        frames = [m for m in frames_for(bus, 10.0) if m.arbitration_id == CODEC.encoder_id]
        assert 700 < len(frames) < 900  # about 20 % of 1001 lost
        assert 150 < bus.node.dropped < 250
    stamps = [m.timestamp for m in frames]
    assert stamps == sorted(stamps)  # a transmit FIFO: delays never reorder
    off_grid = [t for t in stamps if abs(t * 100 - round(t * 100)) > 1e-6]
    assert off_grid  # delayed frames arrive between ticks


def test_timeout_counts_in_simulated_seconds() -> None:
    with sim_bus() as bus:
        first = bus.recv(0)
        assert first is not None and first.timestamp == 0.0
        assert bus.recv(0) is not None  # the status frame of t = 0
        assert bus.recv(0.004) is None
        assert bus.now == pytest.approx(0.004)
        msg = bus.recv(0.1)
        assert msg is not None and msg.timestamp == pytest.approx(0.01)


def test_encoder_loss_shows_as_a_recv_timeout() -> None:
    """With every encoder frame lost, a 200 ms encoder timeout fires in simulated time."""
    filters = [{"can_id": CODEC.encoder_id, "can_mask": 0x7FF}]
    with sim_bus(drop_rate=0.999999, can_filters=filters, seed=1) as bus:
        start = time.perf_counter()
        assert bus.recv(0.2) is None
        assert bus.now == pytest.approx(0.2)
        assert time.perf_counter() - start < 0.1  # simulated, not waited


def test_filters_apply() -> None:
    filters = [{"can_id": CODEC.status_id, "can_mask": 0x7FF}]
    with sim_bus(can_filters=filters) as bus:
        frames = frames_for(bus, 0.55)
    assert [m.arbitration_id for m in frames] == [CODEC.status_id] * 6


def test_receive_own_messages() -> None:
    with sim_bus(receive_own_messages=True) as bus:
        bus.recv()
        bus.recv()
        bus.send(CODEC.encode_command(1.0, 1.0))
        echo = bus.recv(0)
        assert echo is not None and echo.arbitration_id == CODEC.command_id
    with sim_bus() as bus:
        bus.recv()
        bus.recv()
        bus.send(CODEC.encode_command(1.0, 1.0))
        assert bus.recv(0) is None


def test_watchdog_and_estop_in_status_frames() -> None:
    with sim_bus() as bus:
        bus.send(CODEC.encode_command(2.0, 2.0))
        states = {}
        for msg in frames_for(bus, 0.6):
            if msg.arbitration_id == CODEC.status_id:
                states[round(msg.timestamp, 2)] = CODEC.decode_status(msg).state
        assert states[0.1] == ChairState.DRIVING and states[0.3] == ChairState.WATCHDOG
        bus.set_estop(True)
        status = next(m for m in iter(bus.recv, None) if m.arbitration_id == CODEC.status_id)
        decoded = CODEC.decode_status(status)
        assert decoded.estop and decoded.state == ChairState.ESTOP


def test_ignores_other_frames_and_counts_bad_commands() -> None:
    with sim_bus() as bus:
        bus.send(can.Message(arbitration_id=0x123, data=b"\x01"))
        bus.send(can.Message(arbitration_id=CODEC.command_id, data=b"\x01\x02", dlc=2,
                             is_extended_id=False))
        assert bus.node.bad_frames == 1 and bus.node.commands == 0
        assert bus.chair.state is ChairState.IDLE


def test_options_from_strings_like_a_config_file() -> None:
    with sim_bus(motor_tau="0.5", pose="1,2,0.5", seed="4", counts="10,-20",
                 wheel_radius="0.2", bitrate=500000) as bus:
        assert bus.chair.params.motor_tau == 0.5
        assert (bus.chair.x, bus.chair.y, bus.chair.phi) == (1.0, 2.0, 0.5)
        assert bus.chair.geometry.wheel_radius == 0.2
        assert CODEC.decode_counts(bus.recv()) == (10, -20)


def test_options_from_python_can_config_file(tmp_path: Path,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / ".canrc").write_text(
        "[default]\ninterface = sirius_sim\nchannel = bench\nmotor_tau = 0.4\nslip = 0.001\n"
    )
    monkeypatch.setenv("HOME", str(tmp_path))
    for var in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_CONFIG", "CAN_BITRATE"):
        monkeypatch.delenv(var, raising=False)
    with can.Bus() as bus:
        assert isinstance(bus, SimChairBus)
        assert bus.chair.params.motor_tau == 0.4 and bus.chair.params.slip == 0.001
        assert "bench" in bus.channel_info


def test_configured_chair_and_command_delay(tmp_path: Path) -> None:
    """The ``[chair]`` table of the sirius config is the simulated chair's; its delay holds
    the wheels still for that long after a command, and the encoders show it."""
    config = tmp_path / "sirius.toml"
    config.write_text("[chair]\nmotor_lag = 0.25\ndelay = 0.05\nmax_wheel_accel = 3.0\n")
    with sim_bus(config=str(config), motor_tau_left="0.3") as bus:
        assert bus.chair.params == ChairParams(motor_tau=0.25, delay=0.05, max_wheel_accel=3.0,
                                               motor_tau_left=0.3)
    assert first_moving_frame(config=str(config)) == first_moving_frame(
        config=str(config), delay="0") + 5  # 50 ms: five encoder frames later


def first_moving_frame(**kwargs: object) -> int:
    """Encoder frames after a command until the counts change."""
    with sim_bus(**kwargs) as bus:
        frames_for(bus, 0.1)
        bus.send(CODEC.encode_command(2.0, 2.0))  # at 0.11 s, after the frame it read
        sent = bus.now
        counts = [CODEC.decode_counts(m) for m in frames_for(bus, 0.4)
                  if m.arbitration_id == CODEC.encoder_id and m.timestamp > sent]
    return next(k for k, c in enumerate(counts) if c != counts[0])


def test_ready_objects_as_options() -> None:
    params = ChairParams(motor_tau=0.3)
    geometry = RobotGeometry(wheel_radius=0.2)
    with sim_bus(params=params, geometry=geometry, slip=0.002) as bus:
        assert bus.chair.params == ChairParams(motor_tau=0.3, slip=0.002)
        assert bus.chair.geometry == geometry


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"motor_ta": 0.1}, "unknown option.*motor_ta"),
        ({"motor_tau": "fast"}, "motor_tau = 'fast' must be a number"),
        ({"motor_tau": -1}, r"chair\.motor_tau = -1\.0 is out of range"),
        ({"clock": "warp"}, "clock"),
        ({"rate": 0}, "rate"),
        ({"pose": "1,2"}, "pose"),
        ({"counts": "a,b"}, "counts"),
        ({"receive_own_messages": "maybe"}, "receive_own_messages"),
        ({"wheel_radius": -1}, r"geometry\.wheel_radius"),
        ({"params": 3}, "ChairParams"),
    ],
)
def test_bad_options_are_config_errors(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        sim_bus(**kwargs)


def test_parse_pose() -> None:
    assert parse_pose("1, 2.5, -0.1") == (1.0, 2.5, -0.1)
    assert parse_pose([0, 0, 1]) == (0.0, 0.0, 1.0)
    for bad in ("1,2", "a,b,c", "1,2,nan"):
        with pytest.raises(BadInputError):
            parse_pose(bad)


def test_real_time_clock() -> None:
    with sim_bus(clock="real") as bus:
        start = time.time()
        frames = []
        while len(frames) < 15:
            msg = bus.recv(1.0)
            assert msg is not None
            frames.append(msg)
        elapsed = time.time() - start
    encoders = [m for m in frames if m.arbitration_id == CODEC.encoder_id]
    assert 0.08 < elapsed < 1.0  # 13-14 encoder ticks at 100 Hz take about 0.13 s
    assert encoders[0].timestamp == pytest.approx(start, abs=0.5)
    gaps = [b.timestamp - a.timestamp for a, b in itertools.pairwise(encoders)]
    assert gaps == pytest.approx([0.01] * len(gaps), abs=1e-6)


def test_real_time_watchdog_and_timeout() -> None:
    with sim_bus(clock="real", status_rate=0) as bus:
        bus.send(CODEC.encode_command(2.0, 2.0))
        time.sleep(0.1)
        assert bus.snapshot().state is ChairState.DRIVING
        time.sleep(0.15)
        assert bus.snapshot().state is ChairState.WATCHDOG
        filters = [{"can_id": 0x7FF, "can_mask": 0x7FF}]  # nothing passes
        bus.set_filters(filters)
        start = time.monotonic()
        assert bus.recv(0.05) is None
        assert time.monotonic() - start >= 0.045


def test_node_without_a_bus() -> None:
    node = ChairNode(Chair(ChairParams(delay=0.0)), CODEC, rate=100.0, status_rate=10.0, seed=0)
    frames = node.advance_to(0.1)
    assert len(frames) == 11 + 2 and node.now == 0.1
    assert node.next_time() == pytest.approx(0.11)
    assert node.handle(CODEC.encode_command(1.0, -1.0))
    assert node.chair.target() == (1.0, -1.0)
    node.chair.set_estop(True)
    assert node.chair.target() == (0.0, 0.0)


def test_truth_is_exposed() -> None:
    with sim_bus(pose="1,1,0") as bus:
        assert bus.truth().x == 1.0
        assert bus.snapshot().counts_right == 0

