"""The consoles reports are printed on (:mod:`sirius_cli.commands.rendering`)."""

from __future__ import annotations

import pytest

from sirius_cli.commands.rendering import report_console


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
