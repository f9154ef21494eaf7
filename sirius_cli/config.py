"""Configuration: frozen dataclasses with the paper's values as defaults (docs/design.md §6).

A configuration is read from a TOML file with one table per dataclass::

    [geometry]
    wheel_radius = 0.165      # m
    [gains]
    k_mov = 0.4               # m/s

then overridden by command-line options, and validated: a value of the wrong type or out of
its range raises :class:`~sirius_cli.errors.ConfigError` naming the key, the value and the
allowed range. The default file is ``$SIRIUS_CONFIG`` if set, else
``$XDG_CONFIG_HOME/sirius/config.toml`` (``~/.config/sirius/config.toml``) when it exists.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import MISSING, asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Self

from sirius_cli.errors import ConfigError


@dataclass(frozen=True)
class Range:
    """Allowed values of one numeric setting; ``open`` ends exclude their bound."""

    lo: float
    hi: float
    unit: str = ""
    lo_open: bool = False
    hi_open: bool = False

    def contains(self, value: float) -> bool:
        """Whether ``value`` lies in the range."""
        above = value > self.lo if self.lo_open else value >= self.lo
        below = value < self.hi if self.hi_open else value <= self.hi
        return above and below

    def __str__(self) -> str:
        lo_sign = "<" if self.lo_open else "≤"
        hi_sign = "<" if self.hi_open else "≤"
        unit = f" {self.unit}" if self.unit else ""
        return f"{self.lo:g} {lo_sign} value {hi_sign} {self.hi:g}{unit}"


def num_field(default: float, rng: Range, doc: str) -> Any:
    """A numeric setting of a :class:`Section`: its default, allowed range and one-line doc.

    Returns the :func:`dataclasses.field` (typed ``Any`` as ``field`` itself is) whose
    metadata :class:`Section` validates against on construction.
    """
    return field(default=default, metadata={"range": rng, "doc": doc})


def text_field(default: str, doc: str) -> Any:
    """A string setting of a :class:`Section`, with its default and one-line doc."""
    return field(default=default, metadata={"doc": doc})


def _check_field(section: str, name: str, value: object, default: object, meta: Any) -> None:
    key = f"{section}.{name}"
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"{key} = {value!r} must be a string")
        return
    integral = isinstance(default, int)
    kinds: tuple[type, ...] = (int,) if integral else (int, float)
    if isinstance(value, bool) or not isinstance(value, kinds):
        kind = "an integer" if integral else "a number"
        raise ConfigError(f"{key} = {value!r} must be {kind}")
    rng: Range = meta["range"]
    number = float(value)  # type: ignore[arg-type]  # checked numeric just above
    if not math.isfinite(number) or not rng.contains(number):
        raise ConfigError(f"{key} = {value!r} is out of range: allowed {rng}")


class Section:
    """Mixin of a configuration table: validation on construction, building from TOML.

    A subclass is a frozen dataclass whose ``SECTION`` names its table and whose fields are
    made with :func:`num_field` or :func:`text_field`; packages outside the core (the
    simulated chair's ``[chair]`` table) subclass it too.
    """

    SECTION = ""

    def __post_init__(self) -> None:
        for f in fields(self):  # type: ignore[arg-type]
            _check_field(self.SECTION, f.name, getattr(self, f.name), f.default, f.metadata)

    @classmethod
    def from_mapping(cls, table: Mapping[str, Any]) -> Self:
        """Build from a TOML table, rejecting keys this section does not have."""
        known = {f.name for f in fields(cls)}  # type: ignore[arg-type]
        for key in table:
            if key not in known:
                allowed = ", ".join(sorted(known))
                raise ConfigError(
                    f"unknown key {cls.SECTION}.{key} (known: {allowed})"
                )
        return cls(**table)


@dataclass(frozen=True)
class RobotGeometry(Section):
    """Wheel radius R, half-track d and encoder resolution of the chair (paper section 3).

    The defaults describe a SIRIUS-like chair: 0.165 m wheels, 0.56 m track, and a 128-line
    quadrature encoder (512 counts) on each motor behind the paper's 31:1 gearbox.
    """

    SECTION = "geometry"
    wheel_radius: float = num_field(0.165, Range(0, 2, "m", lo_open=True), "wheel radius R")
    half_track: float = num_field(0.28, Range(0, 5, "m", lo_open=True), "half the wheel track d")
    counts_per_rev: int = num_field(15872, Range(1, 2**24, "counts"), "counts per wheel turn")

    @property
    def counts_per_rad(self) -> float:
        """Encoder counts per radian of wheel rotation, c = counts_per_rev / 2π."""
        return self.counts_per_rev / (2.0 * math.pi)


@dataclass(frozen=True)
class Gains(Section):
    """Path-follower gains (paper eqs. 5, 6, 14a); defaults are the chair's (section 6)."""

    SECTION = "gains"
    k_phi: float = num_field(0.25, Range(0, 10, "m", lo_open=True), "K_φ, weight of φ in d_q")
    b_phi: float = num_field(0.25, Range(0, 10, "m", lo_open=True), "b_φ, ellipse scale")
    k_mov: float = num_field(0.4, Range(0, 3, "m/s", lo_open=True), "K_mov, whole motion")
    tau_xy: float = num_field(0.3, Range(0, 100, "s", lo_open=True), "τ_xy, position constant")
    tau_phi: float = num_field(0.3, Range(0, 100, "s", lo_open=True), "τ_φ, heading constant")


@dataclass(frozen=True)
class Limits(Section):
    """Error limits of the safety supervisor and of the uniqueness check (paper section 4)."""

    SECTION = "limits"
    e_x_max: float = num_field(0.1, Range(0, 10, "m", lo_open=True), "largest |e_x|")
    e_y_max: float = num_field(0.1, Range(0, 10, "m", lo_open=True), "largest |e_y|")
    e_phi_max: float = num_field(0.2, Range(0, math.pi, "rad", lo_open=True), "largest |e_φ|")
    epsilon: float = num_field(0.1, Range(0, 10, "m", lo_open=True), "ε, error ellipse radius")
    delta: float = num_field(2.0, Range(0, 100, "", lo_open=True), "δ, error ellipse eccentricity")


@dataclass(frozen=True)
class Decimation(Section):
    """The recorder's Δ_max rule and stop labelling (paper section 6).

    A pair is kept when (ΔN_R)² + (ΔN_L)² ≥ ``delta_max`` (counts²); the default keeps a pair
    about every centimetre of straight travel with the default geometry. A stop is labelled
    where both wheels' counts stayed within ``still_counts`` of each other for ``stop_time``
    (:mod:`sirius_cli.decimate`): a braking chair creeps on its motor lag for most of a
    second, so "unchanged counts" would miss real stops. 48 counts is 3.1 mm of wheel travel
    (6 mm/s over the default stop time): the creep folded into a stop stays within a third
    of ``recovery.jump_distance`` and 8× slower than ``recovery.k_mov_min``
    (``docs/fixed_points.md``).
    """

    SECTION = "decimation"
    delta_max: int = num_field(50_000, Range(1, 2**40, "counts²"), "Δ_max")
    stop_time: float = num_field(0.5, Range(0, 60, "s", lo_open=True), "standstill that is a stop")
    still_counts: int = num_field(48, Range(0, 10_000, "counts"), "a wheel this still stands")


@dataclass(frozen=True)
class CanLayout(Section):
    """Which DBC file, messages and signals carry the chair's frames (docs/design.md §4).

    ``dbc`` empty means the built-in layout shipped with :mod:`sirius_drivers`.
    """

    SECTION = "can"
    dbc: str = text_field("", "DBC file; empty for the built-in layout")
    encoder_message: str = text_field("EncoderCounts", "message with the encoder counts")
    counts_right: str = text_field("CountsRight", "signal: right wheel counts")
    counts_left: str = text_field("CountsLeft", "signal: left wheel counts")
    command_message: str = text_field("WheelSpeedCmd", "message with wheel speed commands")
    speed_right: str = text_field("SpeedRight", "signal: right wheel speed, rad/s")
    speed_left: str = text_field("SpeedLeft", "signal: left wheel speed, rad/s")
    status_message: str = text_field("ChairStatus", "message with the chair's status")
    status_state: str = text_field("State", "signal: chair state")
    status_estop: str = text_field("EStop", "signal: e-stop flag")
    status_counter: str = text_field("Counter", "signal: rolling counter")


@dataclass(frozen=True)
class RecoveryTuning(Section):
    """Ramp and jump thresholds of the recovery (the paper tuned them by hand).

    Defaults were chosen on the simulated chair (τ_m = 0.2 s, K_mov = 0.4 m/s): a constant
    deceleration of (0.4² − 0.05²)/(2·0.3) ≈ 0.26 m/s², well inside a loaded chair's comfort;
    jumps at ≤ 1 cm and ≤ 0.1 m/s keep the error discontinuity of a jump to about 1 cm.
    """

    SECTION = "recovery"
    ramp_distance: float = num_field(0.3, Range(0, 10, "m", lo_open=True), "ramp-down length")
    k_mov_min: float = num_field(0.05, Range(0, 3, "m/s", lo_open=True), "K_mov at a fixed point")
    jump_distance: float = num_field(0.01, Range(0, 1, "m", lo_open=True), "jump within this")
    jump_speed: float = num_field(0.1, Range(0, 3, "m/s", lo_open=True), "jump below this speed")
    ramp_up_time: float = num_field(1.0, Range(0, 30, "s"), "K_mov ramp-up after start/jump")
    encoder_timeout: float = num_field(
        0.2, Range(0, 5, "s", lo_open=True), "abort without encoders")
    stall_time: float = num_field(10.0, Range(0, 600, "s", lo_open=True), "abort without progress")
    rest_distance: float = num_field(0.003, Range(0, 1, "m", lo_open=True),
                                     "the end: the chair's predicted rest within this")
    response_time: float = num_field(0.03, Range(0, 5, "s", lo_open=True),
                                "wheel response the inner loop asks of the chair model")
    accel_share: float = num_field(0.5, Range(0, 1, lo_open=True),
                              "share of max_wheel_accel the K_mov plan may use")
    speed_share: float = num_field(0.8, Range(0, 1, lo_open=True),
                              "share of max_wheel_speed the K_mov plan may use")
    mismatch_speed: float = num_field(0.3, Range(0, 100, "rad/s", lo_open=True),
                                 "wheel speed off the model that counts as a mismatch")
    mismatch_time: float = num_field(0.5, Range(0, 60, "s", lo_open=True),
                                "abort after this long off the model")

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.k_mov_min >= self.jump_speed:  # the chair would never be slow enough to jump
            raise ConfigError(
                f"recovery.k_mov_min = {self.k_mov_min:g} m/s must be below recovery.jump_speed"
                f" = {self.jump_speed:g} m/s: the chair slows to K_mov_min at a fixed point and"
                " jumps (or ends) only below jump_speed"
            )


@dataclass(frozen=True)
class ChairDynamics(Section):
    """The chair's drive as the controller must expect it: lag, delay and limits (issue 15).

    Each wheel's motor follows its speed command θ̇* as a first-order lag with an acceleration
    limit, ``delay`` seconds late: dθ̇/dt(t) = sat_{a_max}((θ̇*(t − delay) − θ̇(t)) / τ_m)
    (:func:`sirius_drivers.chair.motor_response`). ``sirius identify`` estimates these values;
    the simulated chair takes its defaults from here, so a configured chair and its
    simulation agree.

    ``motor_lag`` and ``max_wheel_accel`` are the right wheel's, and the left's unless
    ``motor_lag_left`` / ``max_wheel_accel_left`` give it its own (0: as the right), as
    ``identify`` writes for a chair whose motors differ: the inner loop leads each wheel by
    its own lag, and the coasts the recovery predicts brake each wheel at its own limit.
    """

    SECTION = "chair"
    motor_lag: float = num_field(0.2, Range(0, 10, "s"), "τ_m, motor lag (0: none)")
    delay: float = num_field(0.03, Range(0, 1, "s"), "command-to-motor delay")
    max_wheel_accel: float = num_field(3.0, Range(0, 1e4, "rad/s²", lo_open=True),
                                  "wheel accel limit")
    max_wheel_speed: float = num_field(10.0, Range(0, 200, "rad/s", lo_open=True),
                                       "wheel speed limit")
    motor_lag_left: float = num_field(0.0, Range(0, 10, "s"), "left motor lag (0: motor_lag)")
    max_wheel_accel_left: float = num_field(0.0, Range(0, 1e4, "rad/s²"),
                                            "left wheel accel limit (0: max_wheel_accel)")

    @property
    def lags(self) -> tuple[float, float]:
        """The motors' lags τ_m (right, left), s."""
        return self.motor_lag, self.motor_lag_left or self.motor_lag

    @property
    def accels(self) -> tuple[float, float]:
        """The wheels' acceleration limits (right, left), rad/s²."""
        return self.max_wheel_accel, self.max_wheel_accel_left or self.max_wheel_accel

    def weaker(self) -> ChairDynamics:
        """Both wheels as the weaker of the two: the longer lag, the lower limit — the
        table whose coasts bound both wheels' (a stop is as long as its slower wheel's)."""
        return replace(self, motor_lag=max(self.lags), max_wheel_accel=min(self.accels),
                       motor_lag_left=0.0, max_wheel_accel_left=0.0)


@dataclass(frozen=True)
class SiriusConfig:
    """All settings of one sirius run, each section a frozen dataclass."""

    geometry: RobotGeometry = field(default_factory=RobotGeometry)
    gains: Gains = field(default_factory=Gains)
    limits: Limits = field(default_factory=Limits)
    decimation: Decimation = field(default_factory=Decimation)
    can: CanLayout = field(default_factory=CanLayout)
    recovery: RecoveryTuning = field(default_factory=RecoveryTuning)
    chair: ChairDynamics = field(default_factory=ChairDynamics)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """The settings as nested plain dicts (for file metadata and reports)."""
        return asdict(self)

    def with_overrides(self, overrides: Mapping[str, Any]) -> SiriusConfig:
        """A copy with dotted keys (``"gains.k_mov"``) replaced; ``None`` values are skipped."""
        tables: dict[str, dict[str, Any]] = {}
        for key, value in overrides.items():
            if value is None:
                continue
            section, _, name = key.partition(".")
            tables.setdefault(section, {})[name] = value
        return _merge(self, tables)


def _sections() -> dict[str, type[Section]]:
    out: dict[str, type[Section]] = {}
    for f in fields(SiriusConfig):
        factory = f.default_factory
        assert factory is not MISSING
        out[f.name] = factory  # type: ignore[assignment]
    return out


def _merge(base: SiriusConfig, tables: Mapping[str, Any]) -> SiriusConfig:
    sections = _sections()
    changes: dict[str, Any] = {}
    for name, table in tables.items():
        if name not in sections:
            raise ConfigError(f"unknown section [{name}] (known: {', '.join(sections)})")
        if not isinstance(table, Mapping):
            raise ConfigError(f"[{name}] must be a table")
        current = asdict(getattr(base, name))
        current.update(table)
        changes[name] = sections[name].from_mapping(current)
    return replace(base, **changes)


def default_config_path() -> Path:
    """Where sirius looks for a configuration file when none is given."""
    env = os.environ.get("SIRIUS_CONFIG")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(xdg) / "sirius" / "config.toml"


def config_file(path: Path | None) -> Path | None:
    """The file :func:`load_config` reads: ``path``, else ``$SIRIUS_CONFIG``, else the
    user's file if it exists, else None (the defaults).

    Raises
    ------
    ConfigError
        ``$SIRIUS_CONFIG`` names a file that does not exist (never silently ignored).
    """
    if path is not None:
        return path
    candidate = default_config_path()
    if os.environ.get("SIRIUS_CONFIG") and not candidate.is_file():
        problem = "is not a file" if candidate.exists() else "no such file"
        raise ConfigError(f"$SIRIUS_CONFIG={candidate}: {problem} (unset it to use the "
                          "defaults)")
    return candidate if candidate.is_file() else None


def load_config(
    path: Path | None = None, overrides: Mapping[str, Any] | None = None
) -> SiriusConfig:
    """Read the configuration file (if any), apply ``overrides`` and validate.

    Parameters
    ----------
    path
        A TOML file; ``None`` uses :func:`default_config_path` when that file exists.
    overrides
        Dotted keys to values, e.g. ``{"gains.k_mov": 0.3}``; ``None`` values are ignored.
    """
    config = SiriusConfig()
    path = config_file(path)
    if path is not None:
        try:
            config = _merge(config, _read_toml(path))
        except ConfigError as exc:
            if str(exc).startswith(str(path)):
                raise
            raise ConfigError(f"{path}: {exc}") from exc
    return config.with_overrides(overrides or {})


def _read_toml(path: Path) -> dict[str, Any]:
    import tomllib  # noqa: PLC0415  (2 ms of every command, for a config file only)

    try:
        with path.open("rb") as stream:
            return tomllib.load(stream)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read config: {exc.strerror or exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text (byte {exc.start}): a config file is "
                          "TOML") from exc
