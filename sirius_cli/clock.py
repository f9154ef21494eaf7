"""One clock per file: moving records between two files' time bases (docs/design.md §10).

Every sirius file stores ``start_time_ns`` (ns since the Unix epoch) and times ``t`` in s
since it. A pose taken from one file into another keeps its epoch time:
t' = t + (start − start') / 1e9. Pure functions, no I/O.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

from sirius_cli.records import TruthPose

NS_PER_S = 1_000_000_000


def epoch_span(start_ns: int, times: Sequence[float]) -> tuple[float, float] | None:
    """First and last time of a file's records, s since the Unix epoch; None if empty."""
    if not times:
        return None
    base = start_ns / NS_PER_S
    return base + min(times), base + max(times)


def overlap(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Length of the common part of two time intervals, s (negative: the gap between them)."""
    return min(a[1], b[1]) - max(a[0], b[0])


def rebase(poses: Sequence[TruthPose], from_ns: int, to_ns: int) -> tuple[TruthPose, ...]:
    """Poses timed from ``from_ns`` retimed from ``to_ns``: t' = t + (from − to) / 1e9 s."""
    shift = (from_ns - to_ns) / NS_PER_S
    return tuple(replace(p, t=p.t + shift) for p in poses)
