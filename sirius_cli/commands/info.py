"""``sirius info FILE``: what a recording, run log, truth file or capture holds.

Prints the kind, sirius version, start time and duration, samples and pieces, geometry, a
run log's outcome, reason and source recording (sha256), the channels with their message
counts, and whether the file is complete; ``--json`` prints the same as one JSON object.
FILE ``-`` reads standard input. Exit 0, or 2 for a file that cannot be read.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Annotated

import typer

from sirius_cli.info import FileInfo, describe
from sirius_cli.streams import STDIN_NAME, input_path, is_std


def render(info: FileInfo) -> list[str]:
    """The human-readable lines (fields that do not apply are left out)."""
    rows: list[tuple[str, str]] = [("file", info.path), ("kind", info.kind)]
    if info.sirius_version:
        rows.append(("sirius", info.sirius_version))
    if info.start_time:
        rows.append(("start", info.start_time))
    if info.duration is not None:
        rows.append(("duration", f"{info.duration:.3f} s"))
    if info.samples is not None:
        extra = f" in {info.pieces} piece(s), {info.stops} stop(s)" if info.pieces is not None \
            else ""
        rows.append(("samples", f"{info.samples}{extra}"))
    if info.geometry:
        rows.append(("geometry", ", ".join(f"{k} {v:g}" for k, v in info.geometry.items())))
    for key in ("outcome", "reason", "source_recording", "source_sha256"):
        value = getattr(info, key)
        if value:
            rows.append((key.replace("_", " "), value))
    rows.append(("complete", f"no: {info.note}" if info.truncated else "yes"))
    width = max(len(key) for key, _ in rows) + 2
    lines = [f"{key + ':':<{width}}{value}" for key, value in rows]
    lines.append(f"channels: {len(info.channels)}")
    if info.channels:
        topic_w = max(len(c.topic) for c in info.channels)
        schema_w = max(len(c.schema) for c in info.channels)
        lines += [f"  {c.topic:<{topic_w}}  {c.schema:<{schema_w}}  {c.encoding:<8}"
                  f"  {c.messages:>9} msgs" for c in info.channels]
    return lines


def command(
    path: Annotated[Path, typer.Argument(
        help="A recording, run log, truth file (MCAP) or capture; - reads standard input.")],
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Show what a sirius file or capture holds: kind, times, samples, outcome, channels."""
    with input_path(path, ".mcap") as readable:
        info = describe(readable)
    if is_std(path):
        info = dataclasses.replace(info, path=STDIN_NAME)
    if as_json:
        typer.echo(json.dumps(info.to_dict(), indent=2))
        return
    for line in render(info):
        typer.echo(line)
