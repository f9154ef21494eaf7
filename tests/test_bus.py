"""Opening buses the python-can way: what an unusable python-can configuration does."""

from __future__ import annotations

import logging

import pytest

from sirius_cli.bus import python_can_configured


def test_an_unusable_python_can_configuration_is_ignored_with_a_warning(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    # a typo in CAN_INTERFACE: without a bus named, replay and record would fall back to
    # the simulated chair, so the user must hear why their configuration was not used
    monkeypatch.setenv("CAN_INTERFACE", "no-such-interface")
    with caplog.at_level(logging.WARNING, logger="sirius_cli.bus"):
        assert python_can_configured() is False
    (record,) = caplog.records
    assert "ignoring python-can's configuration" in record.getMessage()
    assert "no-such-interface" in record.getMessage()


def test_a_usable_configuration_is_used_silently(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    with caplog.at_level(logging.DEBUG, logger="sirius_cli.bus"):
        assert python_can_configured() is True
    assert caplog.records == []
