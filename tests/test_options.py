"""``--bus-kwargs KEY=VALUE …``: parsed as python-can's tools parse it, and reaching the bus."""

from __future__ import annotations

from pathlib import Path

import pytest

from sirius_cli.commands.options import expand_bus_kwargs, parse_bus_kwargs
from sirius_cli.errors import BadInputError
from sirius_cli.logs import read_recording
from tests.conftest import sirius


def test_values_are_typed_as_python_can_types_them() -> None:
    parsed = parse_bus_kwargs(["app_name=MyApp", "serial=1234", "rate=2.5", "fd=True",
                               "receive-own-messages=false"])
    assert parsed == {"app_name": "MyApp", "serial": 1234, "rate": 2.5, "fd": True,
                      "receive_own_messages": False}


@pytest.mark.parametrize("item", ["noequals", "=1", "1x=2", "a b=1"])
def test_an_item_that_is_not_key_value_is_refused(item: str) -> None:
    with pytest.raises(BadInputError, match="not KEY=VALUE"):
        parse_bus_kwargs([item])


def test_several_values_follow_one_flag_until_another_word() -> None:
    args = ["REC", "--bus-kwargs", "a=1", "b=2", "run.mcap", "--bus-kwargs", "c=3", "--",
            "d=4"]
    assert expand_bus_kwargs(args) == [
        "REC", "--bus-kwargs", "a=1", "--bus-kwargs", "b=2", "run.mcap", "--bus-kwargs", "c=3",
        "--", "d=4"]


def test_bus_kwargs_reach_the_bus(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "drive.mcap"
    code, text, _ = sirius(["record", "-o", str(out), "--script", "corridor", "--duration", "1",
                            "--bus-kwargs", "pose=1.5,2,0", "seed=3"], capsys)
    assert code == 0
    x, y, _ = read_recording(out).meta["sim_end_pose"]
    assert y == pytest.approx(2.0)  # the simulated chair started where --bus-kwargs put it
    assert x > 1.5
    assert "y=2.0000 m" in text


def test_a_bad_bus_kwarg_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = sirius(["record", "-o", str(tmp_path / "d.mcap"), "--script", "corridor",
                           "--bus-kwargs", "nonsense"], capsys)
    assert code == 2
    assert err.strip() == "sirius: error: --bus-kwargs 'nonsense': not KEY=VALUE (KEY a name)"
    assert not (tmp_path / "d.mcap").exists()
