"""The ``sirius`` command group: subcommands imported only when used, flags shown as flags.

``sirius --help``, ``--version`` and shell completion must start fast (a fraction of a
second): importing every command module up front costs the numerical stack (numpy, scipy,
the batch engine). :class:`LazyGroup` lists each subcommand from a :class:`LazyCommand`
entry (its module and one-line help) and imports the module only when the subcommand is
resolved — to run it, to show its ``--help``, or to complete its options.

Typer shows a flag's type as ``<bool>`` as if it took a value (``--raw <bool>``);
:class:`FlagsAsFlags` shows no type for a flag, as ``ls --help`` or python-can's tools do.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from typer import _click
from typer.core import TyperCommand, TyperGroup, TyperOption
from typer.main import get_command_from_info
from typer.models import CommandInfo

from sirius_cli.commands.options import expand_bus_kwargs


def show_flags_as_flags(params: Sequence[_click.Parameter]) -> None:
    """Give every boolean flag an empty metavar, so that help shows no ``<bool>`` for it."""
    for param in params:
        if isinstance(param, TyperOption) and param.is_flag and param.metavar is None:
            param.metavar = ""


class FlagsAsFlags(_click.Command):
    """A command whose help shows flags (``--raw``) without a value type (``<bool>``)."""

    def get_params(self, ctx: _click.Context) -> list[_click.Parameter]:
        params = super().get_params(ctx)
        show_flags_as_flags(params)
        return params


class SiriusCommand(FlagsAsFlags, TyperCommand):
    """A sirius subcommand: typer's, flags shown as flags, ``--bus-kwargs`` as python-can's.

    ``--bus-kwargs a=1 b=2`` takes several values as python-can's tools do
    (:func:`sirius_cli.commands.options.expand_bus_kwargs`).
    """

    def parse_args(self, ctx: _click.Context, args: list[str]) -> list[str]:
        return super().parse_args(ctx, expand_bus_kwargs(args))


def quiet_python_can() -> None:
    """Give python-can's logger a handler that drops what it logs: its readers log parse
    warnings (TRC, ASC) through :mod:`logging`'s "last resort" handler, and sirius reports
    a bad capture in its own one line instead."""
    import logging  # noqa: PLC0415  (6 ms: only for the commands that may use python-can)

    logger = logging.getLogger("can")
    if not any(isinstance(h, logging.NullHandler) for h in logger.handlers):
        logger.addHandler(logging.NullHandler())


@dataclass(frozen=True)
class LazyCommand:
    """A subcommand not yet imported: its name, module and the one line ``--help`` lists.

    ``module`` must define ``command``, the typer command function; its docstring's first
    line is the ``summary`` (a test keeps the two equal).
    """

    name: str
    module: str
    summary: str
    uses_python_can: bool = True
    """False for a command that never imports python-can (``check``: a test keeps it so),
    which then imports no :mod:`logging` for it either (:func:`quiet_python_can`)."""

    def placeholder(self) -> _click.Command:
        """A stand-in that only lists the command (name and one-line help)."""
        return TyperCommand(self.name, help=self.summary)

    def load(self, rich_markup_mode: Any) -> _click.Command:
        """Import the module and build the real command."""
        if self.uses_python_can:
            quiet_python_can()
        function = importlib.import_module(self.module).command
        info = CommandInfo(name=self.name, callback=function, cls=SiriusCommand)
        return get_command_from_info(info, pretty_exceptions_short=True,
                                     rich_markup_mode=rich_markup_mode)


class LazyGroup(FlagsAsFlags, TyperGroup):
    """Typer's group with subcommands from :attr:`lazy`, imported when resolved.

    Listing the commands (the group's ``--help``, completing a command name) uses their
    placeholders; everything else (:meth:`get_command`) gets the real, imported command.
    """

    lazy: tuple[LazyCommand, ...] = ()

    def __init__(self, **attrs: Any) -> None:
        super().__init__(**attrs)
        registered = dict(self.commands)
        self.commands = {entry.name: entry.placeholder() for entry in self.lazy}
        self.commands.update(registered)
        self._pending = {entry.name: entry for entry in self.lazy}
        self._listing = False

    @contextmanager
    def _placeholders(self) -> Iterator[None]:
        self._listing = True
        try:
            yield
        finally:
            self._listing = False

    def get_command(self, ctx: _click.Context, cmd_name: str) -> _click.Command | None:
        entry = None if self._listing else self._pending.pop(cmd_name, None)
        if entry is not None:
            self.commands[cmd_name] = entry.load(self.rich_markup_mode)
        return super().get_command(ctx, cmd_name)

    def format_help(self, ctx: _click.Context, formatter: _click.HelpFormatter) -> None:
        with self._placeholders():
            super().format_help(ctx, formatter)

    def shell_complete(self, ctx: _click.Context,
                       incomplete: str) -> list[_click.shell_completion.CompletionItem]:
        with self._placeholders():
            return super().shell_complete(ctx, incomplete)
