"""Opening buses the python-can way: what an unusable python-can configuration does."""

from __future__ import annotations

import logging

import pytest

from sirius_cli.bus import python_can_configured
from sirius_cli.errors import ConfigError


def test_an_unusable_python_can_configuration_is_an_error_naming_it(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # a typo in CAN_INTERFACE: without a bus named, replay and record would fall back to
    # the simulated chair, so the configuration is refused in one line (issue 16), not
    # ignored
    monkeypatch.setenv("CAN_INTERFACE", "no-such-interface")
    with pytest.raises(ConfigError, match=r"python-can configuration .*no-such-interface"):
        python_can_configured()


def test_a_usable_configuration_is_used_silently(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    with caplog.at_level(logging.DEBUG, logger="sirius_cli.bus"):
        assert python_can_configured() is True
    assert caplog.records == []
