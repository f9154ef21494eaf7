"""Drive scripts: parsing, line-numbered errors, joystick-limited commands."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from sirius_cli.config import RobotGeometry
from sirius_cli.errors import BadInputError, FileFormatError
from sirius_cli.kinematics import body_speeds
from sirius_drivers.script import (
    CommandSeries,
    Joystick,
    commanded_end,
    load_script,
    parse_script,
    sample_script,
    sample_scripts,
    script_commands,
)

GEOM = RobotGeometry()


def commands(text: str, rate: float | None = None) -> CommandSeries:
    return script_commands(parse_script(text, "s.toml"), GEOM, rate)


def test_segment_kinds_and_durations() -> None:
    script = parse_script(
        "[[segment]]\nlinear = 0.4\ndistance = 2.0\n"
        "[[segment]]\nstop = 1.5\n"
        "[[segment]]\nturn_deg = -90\nangular = 0.25\n"
        "[[segment]]\nlinear = 0.3\nangular = 0.2\nangle = 0.4\nname = 'arc'\n"
        "[[segment]]\nlinear = -0.2\nduration = 2\n"
    )
    kinds = [(s.kind, s.linear, s.angular) for s in script.segments]
    assert kinds == [("move", 0.4, 0.0), ("stop", 0.0, 0.0), ("turn", 0.0, -0.25),
                     ("move", 0.3, 0.2), ("move", -0.2, 0.0)]
    assert_allclose([s.duration for s in script.segments], [5.0, 1.5, 2 * math.pi, 2.0, 2.0])
    assert [s.line for s in script.segments] == [1, 4, 6, 9, 14]
    assert script.segments[3].name == "arc"
    assert script.joystick == Joystick()


def test_straight_distance_is_exact_and_ends_at_rest() -> None:
    series = commands("[[segment]]\nlinear = 0.4\ndistance = 2.0\n", rate=100)
    assert_allclose(commanded_end(series), (2.0, 0.0, 0.0), atol=1e-12)
    assert series.nu[-1] == 0.0 and series.omega[-1] == 0.0
    assert series.nu[0] == pytest.approx(0.5 / 100)  # the joystick ramps from rest
    assert series.nu.max() == pytest.approx(0.4)
    assert series.segment[0] == 0 and series.segment[-1] == -1


def test_turn_angle_is_exact_and_on_the_spot() -> None:
    series = commands("[[segment]]\nturn = 6.283185307179586\n[[segment]]\nstop = 0.5\n")
    x, y, phi = commanded_end(series)
    assert (x, y) == (0.0, 0.0)
    assert phi == pytest.approx(2 * math.pi, abs=1e-12)
    assert_allclose(series.wheel_right, -series.wheel_left)


def test_durations_round_to_periods_keeping_the_distance() -> None:
    series = commands("[[segment]]\nlinear = 0.3\ndistance = 1.0\n", rate=50)
    assert commanded_end(series)[0] == pytest.approx(1.0, abs=1e-12)


def test_wheel_speeds_agree_with_body_speeds() -> None:
    series = commands("[[segment]]\nlinear = 0.3\nangular = 0.5\nduration = 2\n")
    for wr, wl, nu, om in zip(series.wheel_right, series.wheel_left, series.nu, series.omega,
                              strict=True):
        assert_allclose(body_speeds(wr, wl, GEOM.wheel_radius, GEOM.half_track), (nu, om),
                        atol=1e-12)


def test_joystick_table_sets_rate_and_limits() -> None:
    series = commands("[joystick]\nrate = 20\nlinear_accel = 0.2\n"
                      "[[segment]]\nlinear = 0.4\nduration = 3\n")
    assert series.rate == 20.0
    assert np.abs(np.diff(series.nu)).max() == pytest.approx(0.2 / 20)
    assert series.index_at(0.0) == 0 and series.index_at(0.05) == 1
    assert series.index_at(1e6) == len(series) - 1


segments = st.one_of(
    st.builds(lambda v, t: f"linear = {v}\nduration = {t}\n",
              st.floats(-1.5, 1.5).map(lambda v: round(v, 3)), st.floats(0.1, 3.0)),
    st.builds(lambda v, w, t: f"linear = {v}\nangular = {w}\nduration = {t}\n",
              st.floats(-1.0, 1.0), st.floats(-1.5, 1.5), st.floats(0.1, 3.0)),
    st.builds(lambda a: f"turn = {a}\n", st.floats(0.1, 7.0) | st.floats(-7.0, -0.1)),
    st.builds(lambda t: f"stop = {t}\n", st.floats(0.05, 2.0)),
)


@settings(max_examples=60, deadline=None)
@given(parts=st.lists(segments, min_size=1, max_size=5), rate=st.sampled_from([20, 50, 100]))
def test_commands_respect_the_joystick_and_end_at_rest(parts: list[str], rate: int) -> None:
    series = commands("".join(f"[[segment]]\n{p}" for p in parts), rate=rate)
    joy = Joystick()
    assert np.all(np.abs(np.diff(np.concatenate([[0.0], series.nu]))) <= joy.linear_accel / rate
                  + 1e-12)
    assert np.all(np.abs(np.diff(np.concatenate([[0.0], series.omega])))
                  <= joy.angular_accel / rate + 1e-12)
    assert series.nu[-1] == 0.0 and series.omega[-1] == 0.0
    assert_allclose(series.t, np.arange(len(series)) / rate)


@settings(max_examples=40, deadline=None)
@given(speed=st.floats(0.05, 1.5), distance=st.floats(0.5, 5.0))
def test_distance_is_kept_when_the_segment_reaches_its_speed(speed: float,
                                                             distance: float) -> None:
    if distance / speed < speed / Joystick().linear_accel + 2 / 50:
        return  # too short to reach its speed (within a period or two): no mirrored ramp
    series = commands(f"[[segment]]\nlinear = {speed}\ndistance = {distance}\n", rate=50)
    assert commanded_end(series)[0] == pytest.approx(distance, abs=1e-9)


def test_sample_scripts_parse() -> None:
    names = sample_scripts()
    assert "bathroom" in names
    for name in names:
        series = script_commands(load_script(sample_script(name)), GEOM)
        assert len(series) > 100
    with pytest.raises(BadInputError, match="no sample drive script 'nope'"):
        sample_script("nope")


BAD = [
    ("[[segment]]\nlinear = 0.4\nduration = \n", r"s\.toml: line 3, column 12: not valid TOML"),
    ("[[segment]]\nlinear = 0.4\nduration = -1\n", r"line 3: segment 1: duration = -1 must"),
    ("[[segment]]\nstop = 1\n[[segment]]\nlinear = 0.4\nspeed = 2\nduration = 1\n",
     r"line 5: segment 2: 'speed' does not belong"),
    ("[[segment]]\nlinear = 0.4\n", r"line 1: segment 1: needs exactly one of"),
    ("[[segment]]\nlinear = 0.4\nduration = 1\ndistance = 2\n",
     r"line 4: segment 1: needs exactly one of duration, distance, angle .*got duration, "),
    ("[[segment]]\nangular = 0.4\ndistance = 2\n", r"line 3: .*distance needs a non-zero linear"),
    ("[[segment]]\nlinear = 4\nduration = 2\n", r"line 2: .*exceeds max_linear"),
    ("[[segment]]\nturn = 0\n", r"line 2: .*a turn of zero"),
    ("[[segment]]\nturn = 1\nturn_deg = 5\n", r"line 3: .*not both"),
    ("[[segment]]\nturn = 1\nangular = -0.5\n", r"line 3: .*angular = -0\.5 must be a positive"),
    ("[[segment]]\nstop = true\n", r"line 2: .*stop = True must be a positive number"),
    ("[[segment]]\nstop = 1\nname = 3\n", r"line 3: .*name = 3 must be a string"),
    ("[[segment]]\nstop = 1\nlinear = 1\n", r"line 3: .*'linear' does not belong in a stop"),
    ("[joystick]\nrate = 50\nlinear_accel = 0\n[[segment]]\nstop = 1\n",
     r"line 3: joystick\.linear_accel = 0 must be a number in \(0, 10\]"),
    ("[joystick]\nspeed = 1\n[[segment]]\nstop = 1\n", r"line 2: unknown key joystick\.speed"),
    ("joystick = 3\n[[segment]]\nstop = 1\n", r"line 1: \[joystick\] must be a table"),
    ("[drive]\nrate = 1\n[[segment]]\nstop = 1\n", r"line 1: unknown table or key 'drive'"),
    ("[joystick]\nrate = 50\n", r"no \[\[segment\]\] tables"),
    ("segment = [1]\n", r"segment 1 must be a table"),
    ("[[segment]]\nstop = 0.001\n", r"line 1: segment 1: 0.001 s is shorter than one command"),
]


@pytest.mark.parametrize(("text", "match"), BAD)
def test_malformed_scripts_name_file_and_line(text: str, match: str) -> None:
    with pytest.raises(FileFormatError, match=match) as info:
        script_commands(parse_script(text, "s.toml"), GEOM)
    assert str(info.value).startswith("s.toml: ")
    assert "\n" not in str(info.value)


def test_load_script_file_errors(tmp_path: Path) -> None:
    with pytest.raises(FileFormatError, match="no such drive script"):
        load_script(tmp_path / "missing.toml")
    binary = tmp_path / "b.toml"
    binary.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(FileFormatError, match=r"b\.toml: not a text"):
        load_script(binary)
    with pytest.raises(FileFormatError, match="cannot read"):
        load_script(tmp_path)
    good = tmp_path / "g.toml"
    good.write_text("[[segment]]\nstop = 1\n")
    assert load_script(good).source == str(good)


def test_rate_override_is_checked() -> None:
    with pytest.raises(BadInputError, match="command rate"):
        commands("[[segment]]\nstop = 1\n", rate=0)
