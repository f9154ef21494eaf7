"""The consoles reports are printed on (:mod:`sirius_cli.commands.rendering`)."""

from __future__ import annotations

import io
from collections.abc import Callable

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rich.console import Console, JustifyMethod, RenderableType
from rich.measure import Measurement
from rich.text import Text

from sirius_cli.commands.rendering import PlainCell, cell, report_console


def test_a_pipe_gets_the_width_asked_for_not_eighty_columns() -> None:
    console = report_console(160)
    assert not console.is_terminal  # pytest captures standard output
    assert console.width == 160


def test_the_report_console_writes_to_stderr_when_asked(capsys: pytest.CaptureFixture[str]) -> None:
    report_console(100, stderr=True).print("to the error stream")
    out, err = capsys.readouterr()
    assert out == "" and "to the error stream" in err


def test_numbers_are_not_recoloured_by_the_highlighter() -> None:
    console = report_console(80)
    text = console.render_str("98552 samples, [red]1 violation[/red]")
    assert text.plain == "98552 samples, 1 violation"
    assert [(span.start, span.end, span.style) for span in text.spans] == [(15, 26, "red")]


def _table_text(cells: list[str], make: Callable[[str], RenderableType], width: int,
                justify: JustifyMethod, terminal: bool) -> str:
    """A two-column table of ``cells`` (rows of two) as printed on a ``width`` console."""
    from rich.table import Table  # noqa: PLC0415

    console = Console(width=width, force_terminal=terminal, color_system="truecolor" if
                      terminal else None, highlight=False, emoji=False, record=True,
                      file=io.StringIO())
    table = Table(title="cells")
    table.add_column("a", justify=justify, style="bold")
    table.add_column("b b", justify=justify)
    for left, right in zip(cells[::2], cells[1::2], strict=False):
        table.add_row(make(left), make(right))
    console.print(table)
    return console.export_text(styles=True)


texts = st.text(st.sampled_from("ab 1.5–∞−°φ(),-x中\u200b\u00e9🙂"), max_size=14)


@settings(max_examples=150, deadline=None)
@given(cells=st.lists(texts, min_size=2, max_size=8),
       width=st.sampled_from([12, 20, 30, 60, 160]),
       justify=st.sampled_from(["left", "right", "center", "full", "default"]),
       terminal=st.booleans())
def test_cells_print_as_rich_text_does(cells: list[str], width: int,
                                       justify: JustifyMethod, terminal: bool) -> None:
    """Every cell prints, measures and wraps (where it must) as ``Text`` does, on a pipe or
    on a colour terminal, in columns of any justification and width."""
    want = _table_text(cells, Text, width, justify, terminal)
    assert _table_text(cells, cell, width, justify, terminal) == want
    console = Console(width=width, file=io.StringIO())
    for text in cells:
        assert (Measurement.get(console, console.options, cell(text))
                == Measurement.get(console, console.options, Text(text)))


def test_a_plain_cell_is_made_only_of_a_printable_line() -> None:
    assert isinstance(cell("1.69"), PlainCell) and isinstance(cell("(1.0, -2.0, 3.0°)"), PlainCell)
    assert isinstance(cell("[red]-0.5[/red]"), Text)  # markup
    assert all(isinstance(cell(t), Text) for t in ("two\nlines", " padded ", "tab\there"))
