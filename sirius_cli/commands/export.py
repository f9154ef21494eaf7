"""``sirius export FILE --to ros2 -o OUT.mcap``: a recording or a run log as a ROS 2 bag.

The bag's topics and types are :mod:`sirius_cli.ros2`'s. A run log's path is its source
recording's (found as ``sirius plot`` finds it: sha256 as logged), else its desired poses.
The output is written beside its final name and renamed into place only when complete, so
it never appears half-written; it may not be the input. ``-o -`` sends it to standard
output. Exit 0, or 2 for bad input or an unwritable output.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Annotated, Final

import typer

from sirius_cli import foxglove, ros2
from sirius_cli.commands.plot import PlotResult, load_input, source_path
from sirius_cli.config import RobotGeometry
from sirius_cli.errors import BadInputError
from sirius_cli.logs import Recording, RunLog, recording_geometry
from sirius_cli.odometry import Odometer
from sirius_cli.path import build_path
from sirius_cli.streams import is_std, output_path

TARGETS: Final = ("ros2",)


def odometry(recording: Recording, geometry: RobotGeometry) -> list[ros2.Pose]:
    """The odometry pose at each sample of a recording, from (0, 0, 0) (paper section 6)."""
    if not recording.samples:
        return []
    first = recording.samples[0]
    odo = Odometer(geometry, (0.0, 0.0, 0.0), first.n_right, first.n_left)
    return [odo.update(s.n_right, s.n_left) for s in recording.samples]


def bag_messages(data: Recording | RunLog, notes: list[str]) -> Iterator[ros2.BagMessage]:
    """The ROS 2 messages of a file read with :func:`load_input`."""
    start_ns = int(data.meta["start_time_ns"])
    if isinstance(data, Recording):
        geometry = recording_geometry(data, RobotGeometry())
        model = build_path(data.samples, geometry, source=str(data.path))
        return ros2.recording_messages(start_ns, data.samples, odometry(data, geometry),
                                       foxglove.path_poses(model))
    result = PlotResult()
    source = source_path(data, result)
    notes += result.notes
    poses = None if source is None else foxglove.path_poses(source.model)
    return ros2.run_log_messages(start_ns, data.states, data.truth, poses)


@contextlib.contextmanager
def complete_file(target: Path) -> Iterator[Path]:
    """A temporary name beside ``target``, renamed to it when the block ends without error."""
    folder = target.parent
    if target.is_dir():
        raise BadInputError(f"{target}: cannot write the bag: it is a directory")
    try:
        handle, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".partial",
                                        dir=folder)
    except OSError as exc:
        raise BadInputError(f"{target}: cannot write the bag: {exc.strerror}") from None
    os.close(handle)
    partial = Path(name)
    try:
        yield partial
        partial.replace(target)
    except OSError as exc:
        raise BadInputError(f"{target}: cannot write the bag: {exc.strerror}") from None
    finally:
        partial.unlink(missing_ok=True)


def export(source: Path, output: Path, to: str) -> tuple[dict[str, int], list[str]]:
    """Write ``source`` as a bag of kind ``to`` at ``output``; messages by topic, notes."""
    if to not in TARGETS:
        raise BadInputError(f"--to {to!r}: not one of {', '.join(TARGETS)}")
    if not is_std(output) and output.exists() and source.exists() \
            and os.path.samefile(source, output):
        raise BadInputError(f"-o {output} is the input {source}: choose another output")
    data = load_input(source)
    notes = [f"{source}: {data.recovery_note}"] if data.recovered else []
    messages = bag_messages(data, notes)
    with output_path(output, ".mcap") as target, complete_file(target) as partial:
        counts = ros2.write_bag(partial, messages)
    return counts, notes


def command(
    path: Annotated[Path, typer.Argument(help="A recording or a run log (MCAP).")],
    output: Annotated[Path, typer.Option(
        "-o", "--output", help="The bag to write (MCAP); - for standard output.")],
    to: Annotated[str, typer.Option("--to", help="Format: ros2 (a ROS 2 MCAP bag, CDR).")]
    = "ros2",
) -> None:
    """Export a recording or a run log as a ROS 2 bag (nav_msgs/Path, PoseStamped, /tf)."""
    counts, notes = export(path, output, to)
    for note in notes:
        typer.echo(f"note: {note}", err=True)
    topics = ", ".join(f"{topic} {n}" for topic, n in counts.items())
    typer.echo(f"{output}: ROS 2 bag, {sum(counts.values())} messages ({topics})",
               err=is_std(output))
