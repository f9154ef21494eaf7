"""Scenario files for ``sirius batch``: what to vary, as a cartesian sweep (TOML).

A scenario file has one table per settings section it changes; every value is either one
value (fixed) or a list of values (swept). The sweep is the cartesian product of all lists,
in file order, then the initial errors, then the seeds (innermost)::

    [scenario]
    name = "lag and gain"           # default: the file's stem
    trials = 3                      # chair seeds base, base+1, base+2 (base: --seed)
    # seeds = [11, 12, 13]          # or the chair seeds themselves
    initial_error = [[0.0, 0.03, 0.0], [0.0, -0.03, 0.1]]   # e_x m, e_y m, e_φ rad

    [gains]                         # the path follower's gains (paper eqs. 5, 6, 14a)
    k_mov = [0.3, 0.4]              # m/s, swept
    tau_xy = 0.3                    # s, fixed

    [chair]                         # the simulated chair (sirius_drivers.chair.ChairParams)
    motor_tau = [0.1, 0.2]          # s, motor lag (both wheels, unless motor_tau_left)
    motor_tau_left = 0.0            # s, the left motor's lag; 0: as motor_tau
    delay = [0.0, 0.03, 0.06]       # s, command-to-motor delay
    max_wheel_accel = 3.0           # rad/s² (max_wheel_accel_left: the left's; 0: same)
    radius_scale_left = 0.996       # true / nominal wheel radius (also radius_scale_right)
    slip = 6e-4                     # std of the relative wheel slip
    drop_rate = 0.01                # probability of a lost encoder frame
    encoder_noise = 0.0             # counts

    [model]                         # the controller's chair model ([chair] of a config)
    motor_lag = [0.1, 0.3]          # s: a model off the simulated chair's 0.2 s
    delay = 0.03                    # s (also max_wheel_accel, max_wheel_speed)

    [geometry]                      # the replaying chair (its encoder resolution …)
    counts_per_rev = 4096

Tables: ``scenario``, ``gains``, ``limits``, ``recovery``, ``geometry`` (of
:mod:`sirius_cli.config`), ``model`` (the configuration's ``[chair]``: the chair the
controller expects) and ``chair`` (the simulated chair it gets; lag, delay and limits not
set there are the model's base values). Every value is validated by the same frozen
dataclasses that validate a configuration file, so ranges live in one place; a malformed
file raises :class:`~sirius_cli.errors.BadInputError` naming the file, the line and the key.

Seeds, in order of precedence: ``--trials N`` on the command line (base … base+N−1), the
file's ``seeds``, the file's ``trials``, else one trial with the base seed. The same seeds
serve every combination and controller (common random numbers: paired comparisons).
"""

from __future__ import annotations

import itertools
import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sirius_cli.config import ChairDynamics, SiriusConfig
from sirius_cli.errors import BadInputError, ConfigError
from sirius_drivers.chair import ChairParams

Pose = tuple[float, float, float]
Setting = tuple[str, float]

CONFIG_TABLES = ("gains", "limits", "recovery", "geometry", "model")
"""Scenario tables that are sections of :class:`~sirius_cli.config.SiriusConfig`;
``model`` is the controller's chair model, the configuration's ``[chair]`` table
(:class:`~sirius_cli.config.ChairDynamics`), while ``chair`` is the simulated chair."""
CHAIR_TABLE = "chair"
MODEL_TABLE = "model"
SCENARIO_KEYS = ("name", "trials", "seeds", "initial_error")


@dataclass(frozen=True)
class ScenarioPoint:
    """One point of a sweep: the settings of one trial (before the controller is chosen).

    ``index``: position in the sweep. ``seed``: the simulated chair's seed.
    ``initial_error``: (e_x, e_y, e_φ) m, m, rad. ``settings``: dotted keys and values,
    ``gains.k_mov`` … for the configuration, ``chair.motor_tau`` … for the chair.
    """

    scenario: str
    index: int
    seed: int
    initial_error: Pose = (0.0, 0.0, 0.0)
    settings: tuple[Setting, ...] = ()

    def chair_params(self, dynamics: ChairDynamics | None = None) -> ChairParams:
        """The simulated chair's parameters at this point; lag, delay and limits not set
        here are those of ``dynamics`` (the configuration's ``[chair]``; default: its
        defaults), so a configured chair and its simulation agree."""
        values = {k.partition(".")[2]: v for k, v in self.settings if k.startswith("chair.")}
        return ChairParams.from_dynamics(dynamics or ChairDynamics(), **values)

    def config_settings(self) -> dict[str, float]:
        """The configuration's dotted keys at this point (``model.*`` as ``chair.*``)."""
        return {(f"chair.{k.partition('.')[2]}" if k.startswith(f"{MODEL_TABLE}.") else k): v
                for k, v in self.settings if not k.startswith(f"{CHAIR_TABLE}.")}


@dataclass(frozen=True)
class Scenario:
    """A parsed sweep: the swept axes, initial errors and seeds.

    ``axes``: (dotted key, values) in file order; a fixed value is an axis of one.
    """

    name: str
    axes: tuple[tuple[str, tuple[float, ...]], ...] = ()
    initial_errors: tuple[Pose, ...] = ((0.0, 0.0, 0.0),)
    seeds: tuple[int, ...] = (0,)

    @property
    def size(self) -> int:
        """Number of points of the sweep."""
        return math.prod(len(v) for _, v in self.axes) * len(self.initial_errors) * len(
            self.seeds)

    def points(self) -> tuple[ScenarioPoint, ...]:
        """Every point of the cartesian product, seeds innermost."""
        keys = [key for key, _ in self.axes]
        combos = itertools.product(*(values for _, values in self.axes))
        grid = itertools.product(combos, self.initial_errors, self.seeds)
        return tuple(
            ScenarioPoint(self.name, index, seed, error, tuple(zip(keys, values, strict=True)))
            for index, (values, error, seed) in enumerate(grid)
        )


def default_scenario(trials: int = 1, seed: int = 0) -> Scenario:
    """No changes: ``trials`` trials with chair seeds ``seed`` … ``seed + trials − 1``."""
    return Scenario("default", seeds=_seed_range(trials, seed, "--trials"))


def _seed_range(trials: int, seed: int, where: str) -> tuple[int, ...]:
    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
        raise BadInputError(f"{where} = {trials!r} must be a whole number ≥ 1")
    if seed < 0:
        raise BadInputError(f"seed {seed} must be ≥ 0")
    return tuple(range(seed, seed + trials))


def load_scenario(path: str | Path, trials: int | None = None, seed: int = 0) -> Scenario:
    """Read a scenario file (module docstring); ``trials`` replaces the file's seeds.

    Raises
    ------
    BadInputError
        The file cannot be read, is not TOML, or has an unknown table or key, a value of the
        wrong type or out of range; the message names the file, the line and the key.
    """
    file = Path(path)
    try:
        text = file.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise BadInputError(f"{file}: cannot read scenario file: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise BadInputError(f"{file}: not valid TOML: {exc}") from None
    return _Parser(file, text).scenario(data, trials, seed)


@dataclass(frozen=True)
class _Parser:
    """Turns a scenario file's tables into a :class:`Scenario`, with located errors."""

    file: Path
    text: str

    def fail(self, problem: str, table: str, key: str | None = None) -> BadInputError:
        line = _line_of(self.text, table, key)
        if line is None and key is None:  # a top-level "table = value"
            line = _line_of(self.text, "", table)
        where = f"{self.file}:{line}" if line is not None else str(self.file)
        return BadInputError(f"{where}: {problem}")

    def scenario(self, data: Mapping[str, Any], trials: int | None, seed: int) -> Scenario:
        known = (*CONFIG_TABLES, CHAIR_TABLE, "scenario")
        for table, value in data.items():
            if table not in known:
                raise self.fail(f"unknown table [{table}] (known: {', '.join(known)})", table)
            if not isinstance(value, Mapping):
                raise self.fail(f"{table} must be a table", table)
        head = data.get("scenario", {})
        for key in head:
            if key not in SCENARIO_KEYS:
                raise self.fail(f"unknown key scenario.{key} (known: {', '.join(SCENARIO_KEYS)})",
                                "scenario", key)
        axes = [axis for table, values in data.items() if table != "scenario"
                for axis in self.axes(table, values)]  # file order (tomllib keeps it)
        return Scenario(self.name(head), tuple(axes), self.errors(head),
                        self.seeds(head, trials, seed))

    def name(self, head: Mapping[str, Any]) -> str:
        name = head.get("name", self.file.stem)
        if not isinstance(name, str) or not name:
            raise self.fail("scenario.name must be a non-empty string", "scenario", "name")
        return name

    def axes(self, table: str, values: Mapping[str, Any]) -> list[tuple[str, tuple[float, ...]]]:
        out = []
        for key, value in values.items():
            listed = tuple(value) if isinstance(value, list) else (value,)
            if not listed:
                raise self.fail(f"{table}.{key} lists no values", table, key)
            for item in listed:
                self.validate(table, key, item)
            out.append((f"{table}.{key}", listed))
        return out

    def validate(self, table: str, key: str, value: Any) -> None:
        """Check one value with the section's own dataclass (its ranges and types)."""
        try:
            if table == CHAIR_TABLE:
                ChairParams.from_mapping({key: value})
            elif table == MODEL_TABLE:
                SiriusConfig().with_overrides({f"chair.{key}": value})
            else:
                SiriusConfig().with_overrides({f"{table}.{key}": value})
        except (ConfigError, TypeError) as exc:
            raise self.fail(str(exc), table, key) from None

    def errors(self, head: Mapping[str, Any]) -> tuple[Pose, ...]:
        value = head.get("initial_error", [0.0, 0.0, 0.0])
        listed = value if isinstance(value, list) and value and isinstance(value[0], list) \
            else [value]
        return tuple(self.triple(item) for item in listed)

    def triple(self, item: Any) -> Pose:
        numbers = item if isinstance(item, list) else []
        ok = len(numbers) == 3 and all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            for v in numbers)
        if not ok:
            raise self.fail(f"scenario.initial_error {item!r} must be [e_x, e_y, e_phi] "
                            "(m, m, rad) or a list of such triples", "scenario", "initial_error")
        return float(numbers[0]), float(numbers[1]), float(numbers[2])

    def seeds(self, head: Mapping[str, Any], trials: int | None, seed: int) -> tuple[int, ...]:
        if trials is not None:
            return _seed_range(trials, seed, "--trials")
        if "seeds" in head and "trials" in head:
            raise self.fail("give scenario.seeds or scenario.trials, not both", "scenario",
                            "seeds")
        if "seeds" in head:
            return self.seed_list(head["seeds"])
        try:
            return _seed_range(head.get("trials", 1), seed, "scenario.trials")
        except BadInputError as exc:
            raise self.fail(str(exc), "scenario", "trials") from None

    def seed_list(self, value: Any) -> tuple[int, ...]:
        listed = value if isinstance(value, list) else [value]
        ok = bool(listed) and all(isinstance(v, int) and not isinstance(v, bool) and v >= 0
                                  for v in listed)
        if not ok:
            raise self.fail(f"scenario.seeds = {value!r} must be whole numbers ≥ 0",
                            "scenario", "seeds")
        return tuple(listed)


def _line_of(text: str, table: str, key: str | None = None) -> int | None:
    """1-based line of ``[table]`` (``key`` None) or of ``key = …`` inside it, if found.

    ``table`` "" is the top level, before any header.
    """
    current = ""
    pattern = re.compile(rf"{re.escape(key)}\s*=") if key is not None else None
    for number, line in enumerate(text.splitlines(), 1):
        stripped = line.strip()
        if stripped.startswith("["):
            current = stripped.strip("[] \t").split("]")[0].strip()
            if pattern is None and current == table:
                return number
        elif pattern is not None and current == table and pattern.match(stripped):
            return number
    return None


def describe(point: ScenarioPoint) -> str:
    """A short human label of a point's settings: ``gains.k_mov=0.3 chair.slip=0``."""
    parts = [f"{k}={v:g}" for k, v in point.settings]
    e_x, e_y, e_phi = point.initial_error
    parts.append(f"error=({e_x:g},{e_y:g},{e_phi:g}) seed={point.seed}")
    return " ".join(parts)
