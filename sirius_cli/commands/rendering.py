"""Rendering shared by the commands: the console a report is printed on, and a live status
line for the commands that run for a while."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator

from rich.console import Console


def report_console(width: int, *, stderr: bool = False) -> Console:
    """The console a report's tables are printed on: the terminal's width on a terminal,
    ``width`` columns on a pipe or a file (where rich would squeeze the tables into 80).

    Without rich's highlighter: the report marks up what it colours itself, and the
    highlighter's regular expressions over every cell were 40 % of printing ``sirius check``'s
    tables of an hour's recording (issue 18); the text is the same. Without emoji codes: a
    file name with ``:name:`` in it is printed as it is, and rich's table of emoji names
    (3 ms to import) stays unread.
    """
    console = Console(stderr=stderr, highlight=False, emoji=False)
    if console.is_terminal:
        return console
    return Console(width=width, stderr=stderr, highlight=False, emoji=False)


@contextlib.contextmanager
def live_line(refresh_per_second: float = 8.0) -> Iterator[Callable[[str], None]]:
    """A one-line rich live display on a terminal; elsewhere updates are dropped."""
    console = Console()
    if not console.is_terminal:
        yield lambda text: None
        return
    from rich.live import Live  # noqa: PLC0415  (only on a terminal: not for the reports)

    with Live("", console=console, refresh_per_second=refresh_per_second,
              transient=True) as live:
        yield live.update
