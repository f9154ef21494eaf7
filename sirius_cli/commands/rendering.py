"""Rendering shared by the commands that run for a while: a live status line."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator

from rich.console import Console
from rich.live import Live


@contextlib.contextmanager
def live_line(refresh_per_second: float = 8.0) -> Iterator[Callable[[str], None]]:
    """A one-line rich live display on a terminal; elsewhere updates are dropped."""
    console = Console()
    if not console.is_terminal:
        yield lambda text: None
        return
    with Live("", console=console, refresh_per_second=refresh_per_second,
              transient=True) as live:
        yield live.update
