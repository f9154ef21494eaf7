"""Shared fixtures: recorded-like paths built from exact wheel-angle histories."""

from __future__ import annotations

import math
import os
import subprocess
import uuid
from collections.abc import Iterator

import numpy as np
import pytest

from sirius_cli.cli import run
from sirius_cli.config import RobotGeometry
from sirius_cli.path import PathModel, Piece, build_path
from sirius_cli.records import EncoderSample

GEOMETRY = RobotGeometry()


def piece_from(
    t: np.ndarray, right: np.ndarray, left: np.ndarray, geo: RobotGeometry = GEOMETRY
) -> Piece:
    """The single piece of encoder samples θ·c at times t (wheel angles in rad)."""
    c = geo.counts_per_rad
    samples = [EncoderSample(float(tk), round(rk * c), round(lk * c))
               for tk, rk, lk in zip(t, right, left, strict=True)]
    (piece,) = build_path(samples, geo).pieces
    return piece


def line_piece(length: float = 12.0, speed: float = 0.5, geo: RobotGeometry = GEOMETRY) -> Piece:
    """Straight along +X from the origin at ``speed`` m/s, samples at 10 Hz."""
    t = np.arange(0.0, length / speed + 1e-9, 0.1)
    angle = speed * t / geo.wheel_radius
    return piece_from(t, angle, angle, geo)


def spin_piece(
    turn: float = 4 * math.pi, rate: float = 1.0, geo: RobotGeometry = GEOMETRY
) -> Piece:
    """A zero-radius turn about P_o at the origin: θ_R = −θ_L, ``rate`` rad/s."""
    t = np.arange(0.0, turn / rate + 1e-9, 0.1)
    angle = geo.half_track * rate * t / geo.wheel_radius
    return piece_from(t, angle, -angle, geo)


def circle_piece(radius: float, speed: float = 0.5, geo: RobotGeometry = GEOMETRY) -> Piece:
    """A full left circle of ``radius`` m centred at (0, radius)."""
    t = np.arange(0.0, 2 * math.pi * radius / speed + 1e-9, 0.1)
    w = speed / radius
    right = (speed + geo.half_track * w) * t / geo.wheel_radius
    left = (speed - geo.half_track * w) * t / geo.wheel_radius
    return piece_from(t, right, left, geo)


def sirius(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """Run the real entry point (its one error-to-exit-code mapping): code, stdout, stderr."""
    code = run(args)
    out, err = capsys.readouterr()
    return code, out, err


def popen(args: list[str], prefix: list[str] | None = None) -> subprocess.Popen[str]:
    """Start ``args`` (under the command ``prefix``, e.g. the ``netns`` fixture's), its
    output unbuffered and piped as text."""
    return subprocess.Popen([*(prefix or []), *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})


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
