"""Configuration: defaults from the paper, TOML loading, overrides, validation messages."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from sirius_cli.config import (
    ChairDynamics,
    Decimation,
    Gains,
    Limits,
    RobotGeometry,
    SiriusConfig,
    default_config_path,
    load_config,
)
from sirius_cli.errors import ConfigError


def test_defaults_are_the_papers_values() -> None:
    gains, limits = Gains(), Limits()
    assert (gains.k_phi, gains.b_phi, gains.k_mov) == (0.25, 0.25, 0.4)
    assert (gains.tau_xy, gains.tau_phi) == (0.3, 0.3)
    assert (limits.e_x_max, limits.e_y_max, limits.e_phi_max) == (0.1, 0.1, 0.2)
    assert (limits.epsilon, limits.delta) == (0.1, 2.0)
    assert Decimation().stop_time == 0.5


def test_sections_are_frozen() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        Gains().k_mov = 1.0  # type: ignore[misc]


def test_counts_per_rad() -> None:
    assert RobotGeometry(counts_per_rev=1000).counts_per_rad == pytest.approx(1000 / (2 * math.pi))


def test_toml_file_and_overrides(tmp_path: Path) -> None:
    path = tmp_path / "chair.toml"
    path.write_text("[gains]\nk_mov = 0.3\ntau_xy = 0.5\n[geometry]\ncounts_per_rev = 4096\n")
    config = load_config(path, {"gains.tau_xy": 0.7, "gains.k_phi": None})
    assert config.gains.k_mov == 0.3
    assert config.gains.tau_xy == 0.7  # the option wins over the file
    assert config.gains.k_phi == 0.25  # None means "not given"
    assert config.geometry.counts_per_rev == 4096
    assert config.to_dict()["gains"]["k_mov"] == 0.3


def test_default_location_from_environment(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "sirius.toml"
    path.write_text("[limits]\ne_y_max = 0.05\n")
    monkeypatch.setenv("SIRIUS_CONFIG", str(path))
    assert default_config_path() == path
    assert load_config().limits.e_y_max == 0.05


def test_xdg_location(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("SIRIUS_CONFIG", raising=False)
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path))
    assert default_config_path() == tmp_path / "sirius" / "config.toml"
    assert load_config() == SiriusConfig()  # absent file: defaults


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[gains]\nk_mov = -1.0\n", r"k_mov = -1\.0 is out of range: allowed 0 < value ≤ 3 "),
        ("[gains]\nk_mov = 'fast'\n", r"gains\.k_mov = 'fast' must be a number"),
        ("[geometry]\ncounts_per_rev = 10.5\n", r"counts_per_rev = 10\.5 must be an integer"),
        ("[gains]\nk_mov = true\n", r"gains\.k_mov = True must be a number"),
        ("[gains]\nkmov = 0.3\n", r"unknown key gains\.kmov"),
        ("[gainz]\nk_mov = 0.3\n", r"unknown section \[gainz\]"),
        ("gains = 3\n", r"\[gains\] must be a table"),
        ("[gains\n", r"not valid TOML"),
        ("[limits]\ne_phi_max = nan\n", r"limits\.e_phi_max = nan is out of range"),
        ("[can]\ndbc = 3\n", r"can\.dbc = 3 must be a string"),
    ],
)
def test_invalid_files_name_file_key_value_and_range(
    tmp_path: Path, text: str, message: str
) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message) as info:
        load_config(path)
    assert str(info.value).startswith(f"{path}: ")


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read config"):
        load_config(tmp_path / "nope.toml")


def test_invalid_override_names_the_key() -> None:
    with pytest.raises(ConfigError, match=r"gains\.tau_phi = 0 is out of range"):
        load_config(None, {"gains.tau_phi": 0})


def test_direct_construction_is_validated() -> None:
    with pytest.raises(ConfigError, match=r"geometry\.half_track"):
        RobotGeometry(half_track=0.0)


def test_each_wheel_of_the_chair_table_defaults_to_the_right_one() -> None:
    even = ChairDynamics(motor_lag=0.2, max_wheel_accel=3.0)
    assert (even.lags, even.accels) == ((0.2, 0.2), (3.0, 3.0))
    uneven = ChairDynamics(motor_lag=0.2, motor_lag_left=0.3, max_wheel_accel=3.0,
                           max_wheel_accel_left=2.0)
    assert (uneven.lags, uneven.accels) == ((0.2, 0.3), (3.0, 2.0))
    weaker = uneven.weaker()  # the slower lag with the lower limit, both wheels alike
    assert (weaker.lags, weaker.accels) == ((0.3, 0.3), (2.0, 2.0))
    assert weaker.delay == uneven.delay and weaker.max_wheel_speed == uneven.max_wheel_speed
    with pytest.raises(ConfigError, match=r"chair\.motor_lag_left"):
        ChairDynamics(motor_lag_left=-0.1)
