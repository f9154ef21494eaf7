"""Drive scripts: the stand-in for the user's joystick, as TOML segments.

A script is a list of segments, each holding a joystick position for a while::

    [joystick]                # optional; these are the defaults
    rate = 50                 # Hz, command rate
    linear_accel = 0.5        # m/s², how fast the joystick moves ν
    angular_accel = 1.0       # rad/s², how fast it moves ω
    max_linear = 1.5          # m/s, largest |linear| a segment may ask for
    max_angular = 1.5         # rad/s, largest |angular|
    turn_speed = 0.5          # rad/s, default speed of zero-radius turns

    [[segment]]               # straight: linear speed and one of duration / distance
    linear = 0.4              # m/s (negative: backwards)
    distance = 2.0            # m (or: duration = 5.0 s)

    [[segment]]
    stop = 1.5                # s standing still

    [[segment]]               # zero-radius turn, positive is counter-clockwise (left)
    turn_deg = 90             # or: turn = 1.5708 (rad); optional angular = 0.5 rad/s

    [[segment]]               # an arc: linear and angular, with duration / distance / angle
    linear = 0.3
    angular = 0.2
    duration = 4.0

Each segment sets the joystick target (ν*, ω*); the command follows it at the acceleration
limits, both axes together along a straight line (one stick), sampled at ``rate``. A ramp
up at the start of a segment is mirrored by the ramp down after it, so a segment that
starts and ends at rest, and is long enough to reach its speed,
covers its distance (or angle) exactly. Segment durations are rounded to whole command periods
and their speeds scaled by the same small factor, which keeps the distances and angles. The
commands end at rest.
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, fields
from importlib.resources import files
from pathlib import Path
from typing import Any

import numpy as np

from sirius_cli.config import RobotGeometry
from sirius_cli.errors import BadInputError, FileFormatError
from sirius_cli.kinematics import arc_step, wheel_speeds
from sirius_drivers.chair import Pose

_MOVE_KEYS = frozenset({"linear", "angular", "duration", "distance", "angle", "name"})
_TURN_KEYS = frozenset({"turn", "turn_deg", "angular", "name"})
_STOP_KEYS = frozenset({"stop", "name"})


@dataclass(frozen=True)
class Joystick:
    """The joystick's limits (the ``[joystick]`` table); see the module docstring."""

    rate: float = 50.0
    linear_accel: float = 0.5
    angular_accel: float = 1.0
    max_linear: float = 1.5
    max_angular: float = 1.5
    turn_speed: float = 0.5


MAX_SEGMENT_S = 3600.0
"""Longest segment, s: an hour of one joystick position (a longer one is a typo)."""
MAX_SCRIPT_S = 4 * 3600.0
"""Longest script (sum of its segments), s."""
MAX_SEGMENTS = 10_000
"""Most segments in one script."""
MAX_COMMANDS = 2_000_000
"""Most commands a script may become (duration × rate): bounds the memory it takes."""

_JOYSTICK_MAX = {"rate": 1000.0, "linear_accel": 10.0, "angular_accel": 20.0,
                 "max_linear": 5.0, "max_angular": 10.0, "turn_speed": 10.0}


@dataclass(frozen=True)
class Segment:
    """One joystick position: targets ν* (m/s), ω* (rad/s) held for ``duration`` s."""

    kind: str  # "move", "stop" or "turn"
    linear: float
    angular: float
    duration: float
    line: int  # line of the segment in its script (1-based; 0 when unknown)
    name: str = ""


@dataclass(frozen=True)
class DriveScript:
    """A parsed script: its segments in order, its joystick, and where it came from."""

    segments: tuple[Segment, ...]
    joystick: Joystick
    source: str

    @property
    def duration(self) -> float:
        """Sum of the segment durations, s (the commands run on until at rest)."""
        return sum(s.duration for s in self.segments)


@dataclass(frozen=True, eq=False)
class CommandSeries:
    """Commands at a fixed rate: command k holds on [t_k, t_k + 1/rate).

    Attributes
    ----------
    t
        Command times, s, t_k = k / rate.
    nu, omega
        Body speeds, m/s and rad/s.
    wheel_right, wheel_left
        The same as wheel angular speeds, rad/s.
    segment
        Index of the script segment whose target each command follows (−1 after the last).
    rate
        Commands per second, Hz.
    """

    t: np.ndarray
    nu: np.ndarray
    omega: np.ndarray
    wheel_right: np.ndarray
    wheel_left: np.ndarray
    segment: np.ndarray
    rate: float

    def __len__(self) -> int:
        return len(self.t)

    @property
    def duration(self) -> float:
        """Time until the last command (at rest) has been given, s."""
        return len(self.t) / self.rate

    def index_at(self, elapsed: float) -> int:
        """Index of the command that holds ``elapsed`` s after the start (the last after)."""
        return min(max(math.floor(elapsed * self.rate + 1e-9), 0), len(self.t) - 1)


def commanded_end(series: CommandSeries, start: Pose = (0.0, 0.0, 0.0)) -> Pose:
    """Where the commands would take an ideal, lag-free chair: exact arcs of each command."""
    x, y, phi = start
    period = 1.0 / series.rate
    for nu, omega in zip(series.nu.tolist(), series.omega.tolist(), strict=True):
        x, y, phi = arc_step(x, y, phi, nu * period, omega * period)
    return x, y, phi


def _ramp(v: float, w: float, tv: float, tw: float, dv: float, dw: float) -> tuple[float, float]:
    """One command period of the stick moving from (ν, ω) towards (ν*, ω*).

    A joystick is one stick: both axes move together, along the straight line to the target,
    at the pace of the axis that needs longer at its acceleration limit (dv, dw per period).
    From rest, a segment therefore keeps its curvature ω*/ν* all through its ramps — a
    diagonal deflection does not start as a straight line and curl up.
    """
    periods = max(abs(tv - v) / dv, abs(tw - w) / dw)
    if periods <= 1.0:
        return tv, tw
    return v + (tv - v) / periods, w + (tw - w) / periods


def script_commands(
    script: DriveScript, geometry: RobotGeometry, rate: float | None = None
) -> CommandSeries:
    """Turn a script into commands at ``rate`` Hz (default: the script's joystick rate).

    ν and ω each follow their segment's target at the joystick's acceleration limits; wheel
    speeds are θ̇ = (ν ± d ω)/R (:func:`sirius_cli.kinematics.wheel_speeds`). After the last
    segment the targets are zero and the series ends with its first command at rest.
    """
    joy = script.joystick
    hz = joy.rate if rate is None else rate
    if not 0.0 < hz <= _JOYSTICK_MAX["rate"]:
        raise BadInputError(f"{script.source}: command rate {hz} must be in (0, 1000] Hz")
    if not script.duration * hz <= MAX_COMMANDS:
        raise BadInputError(f"{script.source}: {script.duration:.6g} s at {hz:g} Hz is "
                            f"{script.duration * hz:.3g} commands; at most {MAX_COMMANDS:g}")
    targets = _target_samples(script, hz)
    dv, dw = joy.linear_accel / hz, joy.angular_accel / hz
    nu: list[float] = []
    omega: list[float] = []
    seg: list[int] = []
    v = w = 0.0
    while True:
        k = len(nu)
        index, tv, tw = targets[k] if k < len(targets) else (-1, 0.0, 0.0)
        v, w = _ramp(v, w, tv, tw, dv, dw)
        nu.append(v)
        omega.append(w)
        seg.append(index)
        if len(nu) >= len(targets) and v == 0.0 and w == 0.0:
            break
    return _series(np.array(nu), np.array(omega), np.array(seg), hz, geometry)


def _target_samples(script: DriveScript, hz: float) -> list[tuple[int, float, float]]:
    """(segment index, ν*, ω*) at each command time.

    Segment ends are rounded to whole periods and the segment's targets scaled by the same
    small factor, so that ν*·T and ω*·T, the distance and angle of the segment, are kept.
    """
    out: list[tuple[int, float, float]] = []
    end = 0.0
    for i, seg in enumerate(script.segments):
        end += seg.duration
        count = round(end * hz) - len(out)
        if count < 1:
            raise _error(script.source, seg.line, f"segment {i + 1}: {seg.duration:g} s is "
                                                  f"shorter than one command period at {hz:g} Hz")
        scale = seg.duration * hz / count  # keeps ν*·T and ω*·T: distances, angles exact
        out.extend([(i, seg.linear * scale, seg.angular * scale)] * count)
    return out


def _series(
    nu: np.ndarray, omega: np.ndarray, seg: np.ndarray, hz: float, geometry: RobotGeometry
) -> CommandSeries:
    pairs = [wheel_speeds(v, w, geometry.wheel_radius, geometry.half_track)
             for v, w in zip(nu.tolist(), omega.tolist(), strict=True)]
    wheels = np.array(pairs, dtype=float).reshape(-1, 2)
    return CommandSeries(
        t=np.arange(len(nu)) / hz, nu=nu, omega=omega, wheel_right=wheels[:, 0],
        wheel_left=wheels[:, 1], segment=seg, rate=hz,
    )


# --------------------------------------------------------------------------- parsing


def load_script(path: str | Path) -> DriveScript:
    """Read and parse a script file; FileFormatError naming the file (and line) if bad."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FileFormatError(path, "no such drive script") from None
    except UnicodeDecodeError:
        raise FileFormatError(path, "not a text (UTF-8) file") from None
    except OSError as exc:
        raise FileFormatError(path, f"cannot read: {exc.strerror or exc}") from None
    return parse_script(text, str(path))


def sample_script(name: str) -> Path:
    """The path of a sample script shipped with sirius (e.g. ``"bathroom"``)."""
    root = files("sirius_drivers") / "scripts"
    path = Path(str(root / f"{name}.toml"))
    if not path.is_file():
        known = ", ".join(sample_scripts())
        raise BadInputError(f"no sample drive script {name!r} (known: {known})")
    return path


def sample_scripts() -> list[str]:
    """Names of the sample scripts shipped with sirius."""
    root = Path(str(files("sirius_drivers") / "scripts"))
    return sorted(p.stem for p in root.glob("*.toml"))


def parse_script(text: str, source: str = "<script>") -> DriveScript:
    """Parse a script's TOML text; ``source`` names it in error messages."""
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise _toml_error(source, exc) from None
    finder = _LineFinder(text)
    unknown = set(table) - {"joystick", "segment"}
    if unknown:
        key = sorted(unknown)[0]
        raise _error(source, finder.top_level(key),
                     f"unknown table or key {key!r} (expected [joystick] and [[segment]])")
    joystick = _joystick(table.get("joystick", {}), source, finder)
    raw = table.get("segment")
    if not isinstance(raw, list) or not raw:
        raise _error(source, 0, "no [[segment]] tables: a script needs at least one segment")
    if len(raw) > MAX_SEGMENTS:
        raise _error(source, 0, f"{len(raw)} segments; a script has at most {MAX_SEGMENTS}")
    segments = tuple(
        _segment(entry, i, joystick, source, finder) for i, entry in enumerate(raw)
    )
    script = DriveScript(segments=segments, joystick=joystick, source=source)
    if not script.duration <= MAX_SCRIPT_S:
        raise _error(source, 0, f"the segments last {script.duration:.6g} s together; a script "
                     f"lasts at most {MAX_SCRIPT_S:g} s")
    return script


def _error(source: str, line: int, problem: str) -> FileFormatError:
    return FileFormatError(source, f"line {line}: {problem}" if line else problem)


def _toml_error(source: str, exc: tomllib.TOMLDecodeError) -> FileFormatError:
    message = str(exc)
    found = re.search(r"\s*\(at line (\d+), column (\d+)\)", message)
    if found is None:
        return FileFormatError(source, f"not valid TOML: {message}")
    what = message[: found.start()] + message[found.end():]
    return FileFormatError(
        source, f"line {found.group(1)}, column {found.group(2)}: not valid TOML: {what}"
    )


class _LineFinder:
    """Finds the line of a segment (its ``[[segment]]`` header) or of a key inside it."""

    _HEADER = re.compile(r"^\s*\[")
    _SEGMENT = re.compile(r"^\s*\[\[\s*segment\s*\]\]")

    def __init__(self, text: str) -> None:
        self.lines = text.splitlines()
        self.segments = [i for i, ln in enumerate(self.lines) if self._SEGMENT.match(ln)]

    def _key_in(self, start: int, key: str) -> int:
        pattern = re.compile(rf"^\s*[\"']?{re.escape(key)}[\"']?\s*=")
        for i in range(start, len(self.lines)):
            if i > start and self._HEADER.match(self.lines[i]):
                break
            if pattern.match(self.lines[i]):
                return i + 1
        return 0

    def segment(self, index: int, key: str | None = None) -> int:
        """1-based line of segment ``index`` (of ``key`` in it when found); 0 if unknown."""
        if index >= len(self.segments):
            return 0
        start = self.segments[index]
        return (self._key_in(start, key) if key else 0) or start + 1

    def table_key(self, table: str, key: str) -> int:
        """1-based line of ``key`` in ``[table]``, else of the table header; 0 if unknown."""
        header = re.compile(rf"^\s*\[\s*{re.escape(table)}\s*\]")
        for i, ln in enumerate(self.lines):
            if header.match(ln):
                return self._key_in(i, key) or i + 1
        return 0

    def top_level(self, key: str) -> int:
        """1-based line of a top-level key or table named ``key``; 0 if unknown."""
        pattern = re.compile(rf"^\s*(\[+\s*{re.escape(key)}\b|{re.escape(key)}\s*=)")
        return next((i + 1 for i, ln in enumerate(self.lines) if pattern.match(ln)), 0)


def _number(value: object) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    number = float(value)
    return number if math.isfinite(number) else None


def _joystick(raw: object, source: str, finder: _LineFinder) -> Joystick:
    if not isinstance(raw, Mapping):
        raise _error(source, finder.top_level("joystick"), "[joystick] must be a table")
    values: dict[str, float] = {}
    known = {f.name for f in fields(Joystick)}
    for key, value in raw.items():
        line = finder.table_key("joystick", key)
        if key not in known:
            raise _error(source, line,
                         f"unknown key joystick.{key} (known: {', '.join(sorted(known))})")
        number = _number(value)
        if number is None or not 0.0 < number <= _JOYSTICK_MAX[key]:
            raise _error(source, line, f"joystick.{key} = {value!r} must be a number in "
                                       f"(0, {_JOYSTICK_MAX[key]:g}]")
        values[key] = number
    return Joystick(**values)


def _segment(entry: object, index: int, joy: Joystick, source: str,
             finder: _LineFinder) -> Segment:
    where = f"segment {index + 1}"
    if not isinstance(entry, Mapping):
        raise _error(source, finder.segment(index), f"{where} must be a table")
    spec = _SegmentSpec(entry, index, joy, source, finder)
    if "stop" in entry:
        return spec.stop()
    if "turn" in entry or "turn_deg" in entry:
        return spec.turn()
    return spec.move()


class _SegmentSpec:
    """Validates one ``[[segment]]`` table and builds its :class:`Segment`."""

    def __init__(self, entry: Mapping[str, Any], index: int, joy: Joystick, source: str,
                 finder: _LineFinder) -> None:
        self.entry, self.index, self.joy = entry, index, joy
        self.source, self.finder = source, finder
        self.line = finder.segment(index)
        self.name = self._name()

    def fail(self, problem: str, key: str | None = None) -> FileFormatError:
        line = self.finder.segment(self.index, key)
        return _error(self.source, line, f"segment {self.index + 1}: {problem}")

    def _name(self) -> str:
        name = self.entry.get("name", "")
        if not isinstance(name, str):
            raise self.fail(f"name = {name!r} must be a string", "name")
        return name

    def _only(self, allowed: frozenset[str], kind: str) -> None:
        extra = sorted(set(self.entry) - allowed)
        if extra:
            raise self.fail(f"{extra[0]!r} does not belong in a {kind} segment "
                            f"(allowed: {', '.join(sorted(allowed))})", extra[0])

    def number(self, key: str, default: float | None = None, positive: bool = False) -> float:
        if key not in self.entry:
            if default is None:
                raise self.fail(f"needs {key!r}")
            return default
        number = _number(self.entry[key])
        if number is None or (positive and number <= 0.0):
            kind = "a positive number" if positive else "a finite number"
            raise self.fail(f"{key} = {self.entry[key]!r} must be {kind}", key)
        return number

    def _make(self, kind: str, linear: float, angular: float, duration: float) -> Segment:
        if not duration <= MAX_SEGMENT_S:
            key = next((k for k in ("stop", "duration", "distance", "angle", "turn", "turn_deg")
                        if k in self.entry), None)
            given = f"{key} = {self.entry[key]!r} makes " if key else ""
            raise self.fail(f"{given}a segment of {duration:.6g} s; one segment lasts at most "
                            f"{MAX_SEGMENT_S:g} s (split it, or check the units)", key)
        if abs(linear) > self.joy.max_linear:
            raise self.fail(f"linear = {linear} exceeds max_linear = {self.joy.max_linear} m/s",
                            "linear")
        if abs(angular) > self.joy.max_angular:
            raise self.fail(f"angular = {angular} exceeds max_angular = "
                            f"{self.joy.max_angular} rad/s", "angular")
        return Segment(kind, linear, angular, duration, self.line, self.name)

    def stop(self) -> Segment:
        self._only(_STOP_KEYS, "stop")
        return self._make("stop", 0.0, 0.0, self.number("stop", positive=True))

    def turn(self) -> Segment:
        self._only(_TURN_KEYS, "turn")
        if "turn" in self.entry and "turn_deg" in self.entry:
            raise self.fail("give turn (rad) or turn_deg, not both", "turn_deg")
        if "turn" in self.entry:
            angle = self.number("turn")
        else:
            angle = math.radians(self.number("turn_deg"))
        if angle == 0.0:
            raise self.fail("a turn of zero", "turn" if "turn" in self.entry else "turn_deg")
        speed = self.number("angular", self.joy.turn_speed, positive=True)
        return self._make("turn", 0.0, math.copysign(speed, angle), abs(angle) / speed)

    def move(self) -> Segment:
        self._only(_MOVE_KEYS, "move")
        linear, angular = self.number("linear", 0.0), self.number("angular", 0.0)
        given = [k for k in ("duration", "distance", "angle") if k in self.entry]
        if len(given) != 1:
            raise self.fail("needs exactly one of duration, distance, angle (or stop / turn)"
                            + (f", got {', '.join(given)}" if given else ""),
                            given[1] if len(given) > 1 else None)
        amount = self.number(given[0], positive=True)
        speed = {"duration": 1.0, "distance": abs(linear), "angle": abs(angular)}[given[0]]
        if speed == 0.0:
            need = "linear" if given[0] == "distance" else "angular"
            raise self.fail(f"{given[0]} needs a non-zero {need}", given[0])
        return self._make("move", linear, angular, amount / speed)
