"""Opening python-can buses the python-can way, and signals for long-running bus commands.

Bus selection follows python-can (docs/design.md §4): ``--interface/-i``, ``--channel/-c`` and
``--bitrate`` when given, else python-can's own configuration (``~/.canrc``, ``can.ini``,
``CAN_INTERFACE``/``CAN_CHANNEL``/``CAN_CONFIG``).
"""

from __future__ import annotations

import logging
import signal
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any

import can
import can.util

from sirius_cli.errors import BusError, SiriusError

logger = logging.getLogger(__name__)


def python_can_configured() -> bool:
    """Whether python-can's own configuration names an interface."""
    try:
        return bool(can.util.load_config().get("interface"))
    except (can.CanInterfaceNotImplementedError, ValueError) as exc:
        logger.warning("ignoring python-can's configuration, which python-can cannot use: %s",
                       exc)
        return False


def open_bus(
    interface: str | None, channel: str | None, bitrate: int | None = None, **kwargs: Any
) -> can.BusABC:
    """Open a python-can bus; a missing interface/channel comes from python-can's config.

    Raises
    ------
    BusError
        The bus cannot be opened (unknown interface, missing driver, no such channel, …).
    """
    if bitrate is not None:
        kwargs["bitrate"] = bitrate
    try:
        return can.Bus(channel=channel, interface=interface, **kwargs)
    except SiriusError:
        raise
    except (can.CanError, NotImplementedError, ValueError, TypeError, OSError, ImportError) as exc:
        where = f"{interface or '(interface from python-can config)'}"
        where += f" channel {channel}" if channel is not None else ""
        hint = "" if interface else "; give --interface/-i or set CAN_INTERFACE"
        raise BusError(f"cannot open CAN bus {where}: {exc}{hint}") from None


def _interrupt(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt(signal.Signals(signum).name)


@contextmanager
def sigterm_interrupts() -> Iterator[None]:
    """Within the block, SIGTERM raises :class:`KeyboardInterrupt` as Ctrl-C does.

    So a loop's ``finally`` (the zero command, closing a file) runs for both signals.
    """
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextmanager
def signals_held() -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM are ignored (in the main thread; elsewhere a no-op).

    For the last command of a replay: a second Ctrl-C while the zero goes out must not skip
    it. Signals that arrive meanwhile are dropped, not deferred; the caller is ending anyway.
    """
    try:
        previous = [(sig, signal.signal(sig, signal.SIG_IGN))
                    for sig in (signal.SIGINT, signal.SIGTERM)]
    except ValueError:  # not the main thread: no handlers to hold
        yield
        return
    try:
        yield
    finally:
        for sig, handler in previous:
            signal.signal(sig, handler)


class StopFlag:
    """Set by SIGTERM while installed (``with StopFlag() as stop``); ``stop()`` tells."""

    def __init__(self) -> None:
        self.raised = False
        self._previous: Any = None

    def __call__(self) -> bool:
        return self.raised

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.raised = True

    def __enter__(self) -> StopFlag:
        try:
            self._previous = signal.signal(signal.SIGTERM, self._handle)
        except ValueError:  # not the main thread: no handler, no flag
            logger.debug("SIGTERM not watched: signal handlers need the main thread")
        return self

    def __exit__(self, *exc: object) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGTERM, self._previous)
