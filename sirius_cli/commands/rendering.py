"""Rendering shared by the commands: the console a report is printed on, table cells, and a
live status line for the commands that run for a while."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator

from rich.cells import cell_len
from rich.console import Console, ConsoleOptions, RenderableType
from rich.measure import Measurement
from rich.segment import Segment
from rich.text import Text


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


class PlainCell:
    """A table cell of plain one-line text, printed as rich prints ``Text(text)`` — the
    same measurement and the same segments — without its wrapping and justifying machinery
    where the text fits its column (almost always: a third of the time of printing ``sirius
    check``'s tables of an hour's recording, issue 18). Where it does not fit, or the column
    centres or fills its text, rich's ``Text`` prints it. Make cells with :func:`cell`."""

    __slots__ = ("text", "width")

    def __init__(self, text: str) -> None:
        self.text = text
        self.width = cell_len(text)

    def __rich_measure__(self, console: Console, options: ConsoleOptions) -> Measurement:
        """``Text``'s measurement of one line: its longest word, its width."""
        words = self.text.split()
        return Measurement(max(cell_len(w) for w in words) if words else self.width,
                           self.width)

    def __rich_console__(self, console: Console,
                         options: ConsoleOptions) -> Iterator[Segment | RenderableType]:
        """The text, padded to the width as ``Text`` justifies a line that fits it (left:
        on the right; right: on the left; rich's default: not at all), and the line end."""
        room = options.max_width - self.width
        justify = options.justify or "default"
        if room < 0 or justify not in ("left", "right", "default"):
            yield Text(self.text)
            return
        if justify == "right":
            yield Segment(" " * room + self.text)
        else:
            yield Segment(self.text + " " * room if justify == "left" else self.text)
        yield Segment("\n")


def cell(text: str) -> PlainCell | Text:
    """A table cell of ``text``: rich's markup where it has any (``[red]…[/red]``; no emoji
    codes, as :func:`report_console`), else a :class:`PlainCell` of a printable line
    without surrounding blanks, else rich's ``Text``."""
    if "[" in text:
        return Text.from_markup(text, emoji=False)
    if text.isprintable() and text == text.strip():
        return PlainCell(text)
    return Text(text)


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
