"""Options several commands share, parsed the way python-can's own tools parse them.

``--bus-kwargs KEY=VALUE …`` passes keyword arguments down to the bus class, as
``can.logger``/``can.player`` do (``-i vector -c 1 --bus-kwargs app_name=MyApp serial=1234``
opens ``can.Bus('vector', channel=1, app_name='MyApp', serial=1234)``); values are typed by
python-can's own rule (:func:`can.util.cast_from_string`: int, float, bool, else text).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Annotated, Final

import typer

from sirius_cli.errors import BadInputError

BUS_KWARGS_FLAG: Final = "--bus-kwargs"
_KWARG: Final = re.compile(r"^(?P<name>[_a-zA-Z][-_a-zA-Z0-9]*)=(?P<value>\S*)$")

BusKwargs = Annotated[list[str] | None, typer.Option(
    BUS_KWARGS_FLAG, metavar="KEY=VALUE…",
    help="Keyword arguments for the python-can bus, as python-can's tools take them "
    "(--bus-kwargs clock=real receive_own_messages=True).", show_default=False)]
"""The ``--bus-kwargs`` option of every command that opens a bus."""


def is_kwarg(token: str) -> bool:
    """Whether a command-line word is ``KEY=VALUE`` (KEY a Python name)."""
    return _KWARG.match(token) is not None


def expand_bus_kwargs(args: Sequence[str]) -> list[str]:
    """``--bus-kwargs a=1 b=2`` → ``--bus-kwargs a=1 --bus-kwargs b=2`` (python-can's form).

    click takes one value per option; python-can's tools take one or more after the flag.
    The words after ``--bus-kwargs`` that are ``KEY=VALUE`` belong to it; ``--`` ends them.
    """
    end = list(args).index("--") if "--" in args else len(args)
    out: list[str] = []
    taking = False
    for token in args[:end]:
        if taking and is_kwarg(token) and out[-1] != BUS_KWARGS_FLAG:
            out.append(BUS_KWARGS_FLAG)
        elif not (taking and out[-1] == BUS_KWARGS_FLAG):
            taking = token == BUS_KWARGS_FLAG
        out.append(token)
    return out + list(args[end:])


def parse_bus_kwargs(items: Sequence[str] | None) -> dict[str, str | int | float | bool]:
    """``["clock=real", "serial=1234"]`` → ``{"clock": "real", "serial": 1234}``.

    Raises
    ------
    BadInputError
        An item that is not ``KEY=VALUE``.
    """
    from can.util import cast_from_string  # noqa: PLC0415  (python-can only when a bus opens)

    parsed: dict[str, str | int | float | bool] = {}
    for item in items or ():
        match = _KWARG.match(item)
        if match is None:
            raise BadInputError(f"{BUS_KWARGS_FLAG} {item!r}: not KEY=VALUE (KEY a name)")
        parsed[match["name"].replace("-", "_")] = cast_from_string(match["value"])
    return parsed
