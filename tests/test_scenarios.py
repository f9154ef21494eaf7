"""Scenario files: the cartesian sweep, seeds, and located errors for malformed files."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sirius_cli.errors import BadInputError
from sirius_cli.scenarios import Scenario, ScenarioPoint, default_scenario, load_scenario
from sirius_drivers.chair import ChairParams

SWEEP = """\
[scenario]
name = "lag and gain"
seeds = [5, 6, 7]
initial_error = [0.0, 0.02, 0.0]

[gains]
k_mov = [0.3, 0.4]
tau_xy = 0.3

[chair]
motor_tau = [0.1, 0.2]
slip = 6e-4
"""


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_a_2x2x3_sweep_has_12_points_in_file_order_seeds_innermost(tmp_path: Path) -> None:
    scenario = load_scenario(write(tmp_path, SWEEP))
    points = scenario.points()
    assert scenario.name == "lag and gain" and scenario.size == len(points) == 12
    expected = [(k, tau, seed) for k in (0.3, 0.4) for tau in (0.1, 0.2) for seed in (5, 6, 7)]
    got = [(dict(p.settings)["gains.k_mov"], dict(p.settings)["chair.motor_tau"], p.seed)
           for p in points]
    assert got == expected
    assert [p.index for p in points] == list(range(12))
    for p in points:
        assert [k for k, _ in p.settings] == ["gains.k_mov", "gains.tau_xy", "chair.motor_tau",
                                              "chair.slip"]
        assert p.initial_error == (0.0, 0.02, 0.0)
        assert dict(p.settings)["gains.tau_xy"] == 0.3


def test_chair_params_of_a_point(tmp_path: Path) -> None:
    point = load_scenario(write(tmp_path, SWEEP)).points()[-1]
    assert point.chair_params() == ChairParams(motor_tau=0.2, slip=6e-4)
    assert ScenarioPoint("x", 0, 1).chair_params() == ChairParams()


def test_uneven_delayed_chairs_are_swept(tmp_path: Path) -> None:
    text = ("[chair]\ndelay = [0.0, 0.03]\nmotor_tau_left = 0.3\nmax_wheel_accel_left = 4.0\n"
            "radius_scale_left = 0.996\n")
    points = load_scenario(write(tmp_path, text)).points()
    assert [p.chair_params() for p in points] == [
        ChairParams(delay=d, motor_tau_left=0.3, max_wheel_accel_left=4.0,
                    radius_scale_left=0.996) for d in (0.0, 0.03)]


def test_initial_errors_are_swept_before_the_seeds(tmp_path: Path) -> None:
    text = '[scenario]\ninitial_error = [[0, 0.01, 0], [0, -0.01, 0.1]]\ntrials = 2\n'
    points = load_scenario(write(tmp_path, text), seed=10).points()
    assert [(p.initial_error, p.seed) for p in points] == [
        ((0.0, 0.01, 0.0), 10), ((0.0, 0.01, 0.0), 11),
        ((0.0, -0.01, 0.1), 10), ((0.0, -0.01, 0.1), 11)]


def test_seed_precedence(tmp_path: Path) -> None:
    listed = write(tmp_path, SWEEP)
    assert load_scenario(listed).seeds == (5, 6, 7)
    assert load_scenario(listed, trials=2, seed=40).seeds == (40, 41)  # --trials wins
    counted = write(tmp_path, "[scenario]\ntrials = 3\n", "t.toml")
    assert load_scenario(counted, seed=8).seeds == (8, 9, 10)
    assert load_scenario(write(tmp_path, "", "e.toml"), seed=4).seeds == (4,)
    assert load_scenario(write(tmp_path, "", "e.toml")).name == "e"
    assert default_scenario(3, 2).seeds == (2, 3, 4) and default_scenario().size == 1


@pytest.mark.parametrize(
    ("text", "line", "words"),
    [
        ("[gains]\nk_mov = = 0.3\n[chair]\n", None, "not valid TOML"),
        ("[scenario]\ntrials = 2\n\n[gainz]\nk_mov = 0.3\n", 4, "unknown table [gainz]"),
        ("[gains]\ntau_xy = 0.3\nk_move = 0.3\n", 3, "unknown key gains.k_move"),
        ("[gains]\nk_mov = [0.3, 5.0]\n", 2, "gains.k_mov = 5.0 is out of range"),
        ("[chair]\nslip = 0.0\nmotor_tau = -1\n", 3, "chair.motor_tau = -1 is out of range"),
        ("[chair]\ndrop_rate = \"often\"\n", 2, "must be a number"),
        ("[chair]\ndelay = 0.03\nradius_scale_right = 3\n", 3,
         "chair.radius_scale_right = 3 is out of range"),
        ("[gains]\nk_mov = true\n", 2, "must be a number"),
        ("[geometry]\ncounts_per_rev = 4096.5\n", 2, "must be an integer"),
        ("[limits]\ne_y_max = []\n", 2, "lists no values"),
        ("[scenario]\ninitial_error = [0.1, 0.2]\n", 2, "must be [e_x, e_y, e_phi]"),
        ("[scenario]\nseeds = [1, -2]\n", 2, "must be whole numbers"),
        ("[scenario]\ntrials = 0\n", 2, "scenario.trials = 0"),
        ("[scenario]\ntrials = 2\nseeds = [1]\n", 3, "not both"),
        ("[scenario]\nrepeat = 2\n", 2, "unknown key scenario.repeat"),
        ("[scenario]\nname = 3\n", 2, "scenario.name must be"),
        ("chair = 3\n", 1, "chair must be a table"),
    ],
)
def test_malformed_files_name_the_file_line_and_key(
    tmp_path: Path, text: str, line: int | None, words: str
) -> None:
    path = write(tmp_path, text)
    with pytest.raises(BadInputError) as err:
        load_scenario(path)
    message = str(err.value)
    assert words in message and "\n" not in message
    assert message.startswith(f"{path}:{line}: " if line is not None else f"{path}: ")
    if "TOML" in words:
        assert "line" in message  # tomllib's own position


def test_an_unreadable_file_is_bad_input(tmp_path: Path) -> None:
    with pytest.raises(BadInputError, match="cannot read scenario file"):
        load_scenario(tmp_path / "missing.toml")
    with pytest.raises(BadInputError, match="--trials"):
        load_scenario(write(tmp_path, ""), trials=0)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.lists(st.floats(0.05, 2.0), min_size=1, max_size=3, unique=True),
             min_size=0, max_size=3),
    st.lists(st.integers(0, 1000), min_size=1, max_size=3, unique=True),
)
def test_points_are_exactly_the_cartesian_product(axes: list[list[float]],
                                                  seeds: list[int]) -> None:
    keys = ["gains.k_mov", "gains.tau_xy", "gains.tau_phi"][:len(axes)]
    scenario = Scenario("p", tuple((k, tuple(v)) for k, v in zip(keys, axes, strict=True)),
                        seeds=tuple(seeds))
    points = scenario.points()
    got = [(tuple(v for _, v in p.settings), p.seed) for p in points]
    assert got == list(itertools.product(itertools.product(*axes), seeds))
    assert len(points) == scenario.size
