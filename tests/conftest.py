"""Shared fixtures: recorded-like paths built from exact wheel-angle histories."""

from __future__ import annotations

import math
import subprocess
import uuid
from collections.abc import Iterator

import pytest

from sirius_cli.config import RobotGeometry
from sirius_cli.path import PathModel, build_path
from sirius_cli.records import EncoderSample


def segment_samples(
    geometry: RobotGeometry, legs: list[tuple[str, float, int]], dt: float = 0.05
) -> list[EncoderSample]:
    """Samples of legs ``("line", metres, n)`` or ``("spin", radians, n)``, a stop after each.

    Counts are quantised to the geometry's encoder, as a recording is.
    """
    c, wheel, half = geometry.counts_per_rad, geometry.wheel_radius, geometry.half_track
    samples = [EncoderSample(0.0, 0, 0)]
    right = left = 0.0
    t = 0.0
    for number, (kind, amount, n) in enumerate(legs):
        if kind == "line":
            d_right = d_left = amount / wheel * c / n
        else:
            d_right = half * amount / wheel * c / n
            d_left = -d_right
        for k in range(n):
            right, left, t = right + d_right, left + d_left, t + dt
            last = k == n - 1 and number < len(legs) - 1
            samples.append(EncoderSample(t, round(right), round(left), last))
    return samples


@pytest.fixture
def three_pieces() -> PathModel:
    """2 m straight, stop, a 90° zero-radius left turn, stop, 1 m straight."""
    geometry = RobotGeometry()
    legs = [("line", 2.0, 200), ("spin", math.pi / 2, 100), ("line", 1.0, 100)]
    return build_path(segment_samples(geometry, legs), geometry)


@pytest.fixture
def netns() -> Iterator[list[str]]:
    """A loopback-only network namespace with a multicast route; deleted afterwards.

    Yields the command prefix that runs a process inside it. Cross-process tests send
    udp_multicast only in here, never on the host's network; they skip where ``ip netns
    add`` is not permitted.
    """
    name = f"sirius-test-{uuid.uuid4().hex[:8]}"
    made = subprocess.run(["ip", "netns", "add", name], capture_output=True, text=True,
                          check=False)
    if made.returncode != 0:
        pytest.skip(f"cannot create a network namespace ({made.stderr.strip()})")
    try:
        subprocess.run(["ip", "-n", name, "link", "set", "lo", "up"], check=True)
        subprocess.run(["ip", "-n", name, "route", "add", "224.0.0.0/4", "dev", "lo"],
                       check=True)
        yield ["ip", "netns", "exec", name]
    finally:
        subprocess.run(["ip", "netns", "delete", name], check=False)
