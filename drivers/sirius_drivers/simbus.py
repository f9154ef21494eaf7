"""The simulated chair as a python-can interface: ``can.Bus(interface="sirius_sim")``.

:class:`ChairNode` puts a :class:`~sirius_drivers.chair.Chair` on a CAN bus: it sends
``EncoderCounts`` at ``rate`` (100 Hz) and ``ChairStatus`` at ``status_rate`` (10 Hz) through
:class:`~sirius_drivers.codec.ChairCodec`, obeys ``WheelSpeedCmd``, and injects the seeded
frame faults of :class:`~sirius_drivers.chair.ChairParams` (lost and delayed encoder frames;
a delayed frame holds back those behind it, as a transmit FIFO does).

:class:`SimChairBus` is the python-can backend around one node, registered through the
``can.interface`` entry point as ``sirius_sim``. It has two clocks:

``clock="sim"`` (default)
    Simulated time, starting at 0 s. Reading the bus advances time to the next chair frame,
    so a loop that reads a frame, computes and sends a command has that command applied from
    the time of the frame it read, before the next tick. ``recv(timeout)`` counts the timeout
    in simulated seconds. Deterministic for a seed; far faster than real time.
``clock="real"``
    Wall-clock time: frames come at their real times, timestamps are ``time.time()``-based.

Every option is a keyword of ``can.Bus`` (so also of python-can's config file,
``CAN_CONFIG`` and ``--bus-kwargs``): ``clock``, ``rate``, ``status_rate``, ``seed``,
``pose`` ("x,y,phi"), ``counts`` ("n_right,n_left", initial unwrapped counts),
``receive_own_messages``, each :class:`ChairParams` field (``motor_tau``, ``delay``,
``motor_tau_left``, ``radius_scale_left``, ``slip``, …), the geometry fields ``wheel_radius``,
``half_track``, ``counts_per_rev``, ``dbc`` (a DBC file with the default names), ``config`` (a
sirius config file; default: sirius' own lookup — its ``[chair]`` table gives the chair's lag,
delay and limits unless set here), or ready objects ``params``, ``geometry``, ``layout``.
The channel is only a label: each bus is its own chair.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import can
import numpy as np
from can.typechecking import AutoDetectedConfig

from sirius_cli.config import CanLayout, RobotGeometry, SiriusConfig, load_config
from sirius_cli.errors import BadInputError, ConfigError, FrameError
from sirius_cli.records import TruthPose
from sirius_drivers.chair import Chair, ChairParams, ChairSnapshot, Pose
from sirius_drivers.codec import ChairCodec, ChairStatus

INTERFACE_NAME = "sirius_sim"
_PYTHON_CAN_KEYS = frozenset(  # generic python-can keys (its CLI adds single_handle): unused
    {"bitrate", "data_bitrate", "fd", "timing", "single_handle"}
)
_GEOMETRY_KEYS = ("wheel_radius", "half_track", "counts_per_rev")
_RX_LIMIT = 100_000  # frames a real-time bus keeps for a slow reader, like a driver's buffer


def parse_pose(text: str | Sequence[float]) -> Pose:
    """A pose from ``"x,y,phi"`` (m, m, rad) or a 3-sequence; BadInputError otherwise."""
    parts = text.split(",") if isinstance(text, str) else list(text)
    try:
        values = tuple(float(p) for p in parts)
    except (TypeError, ValueError):
        raise BadInputError(f"pose {text!r} must be x,y,phi (three numbers)") from None
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise BadInputError(f"pose {text!r} must be x,y,phi (three finite numbers)")
    return values[0], values[1], values[2]


def _parse_counts(text: str | Sequence[int]) -> tuple[int, int]:
    parts = text.split(",") if isinstance(text, str) else list(text)
    try:
        values = tuple(int(p) for p in parts)
    except (TypeError, ValueError):
        raise ConfigError(f"{INTERFACE_NAME}: counts {text!r} must be two integers") from None
    if len(values) != 2:
        raise ConfigError(f"{INTERFACE_NAME}: counts {text!r} must be two integers")
    return values[0], values[1]


@dataclass(frozen=True)
class SimOptions:
    """Everything a :class:`SimChairBus` is built from (see the module docstring)."""

    clock: str = "sim"
    rate: float = 100.0
    status_rate: float = 10.0
    seed: int | None = None
    pose: Pose = (0.0, 0.0, 0.0)
    counts: tuple[int, int] = (0, 0)
    receive_own_messages: bool = False
    params: ChairParams = field(default_factory=ChairParams)
    geometry: RobotGeometry = field(default_factory=RobotGeometry)
    layout: CanLayout = field(default_factory=CanLayout)

    def __post_init__(self) -> None:
        if self.clock not in ("sim", "real"):
            raise ConfigError(f"{INTERFACE_NAME}: clock = {self.clock!r} must be 'sim' or 'real'")
        if not 0.0 < self.rate <= 10_000.0:
            raise ConfigError(f"{INTERFACE_NAME}: rate = {self.rate} must be in (0, 10000] Hz")
        if not 0.0 <= self.status_rate <= 1_000.0:
            raise ConfigError(
                f"{INTERFACE_NAME}: status_rate = {self.status_rate} must be in [0, 1000] Hz"
            )


def _number(key: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise ConfigError(f"{INTERFACE_NAME}: {key} = {value!r} must be a number")
    try:
        return float(value)
    except ValueError:
        raise ConfigError(f"{INTERFACE_NAME}: {key} = {value!r} must be a number") from None


def _integer(key: str, value: object) -> int:
    number = _number(key, value)
    if not number.is_integer():
        raise ConfigError(f"{INTERFACE_NAME}: {key} = {value!r} must be an integer")
    return int(number)


def _flag(key: str, value: object) -> bool:
    if isinstance(value, bool):
        return value
    if isinstance(value, str) and value.lower() in ("true", "false", "1", "0"):
        return value.lower() in ("true", "1")
    if isinstance(value, int) and value in (0, 1):
        return bool(value)
    raise ConfigError(f"{INTERFACE_NAME}: {key} = {value!r} must be true or false")


def _known_keys() -> set[str]:
    own = {f.name for f in fields(SimOptions)} | {f.name for f in fields(ChairParams)}
    return own | set(_GEOMETRY_KEYS) | {"dbc", "config"}


def sim_options(kwargs: Mapping[str, object]) -> SimOptions:
    """Build :class:`SimOptions` from ``can.Bus`` keyword arguments; ConfigError on bad ones."""
    unknown = set(kwargs) - _known_keys() - _PYTHON_CAN_KEYS
    if unknown:
        raise ConfigError(
            f"{INTERFACE_NAME}: unknown option(s) {', '.join(sorted(unknown))} "
            f"(known: {', '.join(sorted(_known_keys()))})"
        )
    config = _config(kwargs)
    geometry, layout = _geometry_and_layout(kwargs, config)
    return SimOptions(
        clock=str(kwargs.get("clock", "sim")),
        rate=_number("rate", kwargs.get("rate", 100.0)),
        status_rate=_number("status_rate", kwargs.get("status_rate", 10.0)),
        seed=None if kwargs.get("seed") is None else _integer("seed", kwargs["seed"]),
        pose=_pose_option(kwargs.get("pose", (0.0, 0.0, 0.0))),
        counts=_parse_counts(kwargs.get("counts", (0, 0))),  # type: ignore[arg-type]
        receive_own_messages=_flag("receive_own_messages",
                                   kwargs.get("receive_own_messages", False)),
        params=_chair_params(kwargs, config),
        geometry=geometry,
        layout=layout,
    )


def _pose_option(value: object) -> Pose:
    try:
        return parse_pose(value)  # type: ignore[arg-type]
    except BadInputError as exc:
        raise ConfigError(f"{INTERFACE_NAME}: {exc}") from None


def _chair_params(kwargs: Mapping[str, object], config: SiriusConfig) -> ChairParams:
    base = kwargs.get("params", ChairParams.from_dynamics(config.chair))
    if not isinstance(base, ChairParams):
        raise ConfigError(f"{INTERFACE_NAME}: params must be a ChairParams")
    changes = {f.name: _number(f.name, kwargs[f.name]) for f in fields(ChairParams)
               if f.name in kwargs}
    return replace(base, **changes) if changes else base


def _overrides(kwargs: Mapping[str, object]) -> dict[str, Any]:
    """The geometry and DBC options as dotted configuration keys."""
    overrides: dict[str, Any] = {}
    for key in _GEOMETRY_KEYS:
        if key in kwargs:
            number = _number(key, kwargs[key])
            overrides[f"geometry.{key}"] = int(number) if key == "counts_per_rev" else number
    if "dbc" in kwargs:
        overrides["can.dbc"] = str(kwargs["dbc"])
    return overrides


def _config(kwargs: Mapping[str, object]) -> SiriusConfig:
    """The sirius configuration (``config`` option or sirius' lookup) with the options."""
    config_file = kwargs.get("config")
    return load_config(Path(str(config_file)) if config_file else None, _overrides(kwargs))


def _geometry_and_layout(
    kwargs: Mapping[str, object], config: SiriusConfig
) -> tuple[RobotGeometry, CanLayout]:
    overrides = _overrides(kwargs)
    geometry = kwargs.get("geometry", config.geometry)
    layout = kwargs.get("layout", config.can)
    if not isinstance(geometry, RobotGeometry) or not isinstance(layout, CanLayout):
        raise ConfigError(f"{INTERFACE_NAME}: geometry/layout must be RobotGeometry/CanLayout")
    if "geometry" in kwargs and overrides:
        geometry = replace(geometry, **{k.split(".")[1]: v for k, v in overrides.items()
                                        if k.startswith("geometry.")})
    return geometry, layout


def chair_node(
    options: SimOptions, epoch: float = 0.0, codec: ChairCodec | None = None
) -> ChairNode:
    """The chair and its node as :class:`SimChairBus` builds them from ``options``.

    ``codec`` defaults to one for ``options.layout`` (pass one to reuse a loaded DBC).
    """
    chair = Chair(options.params, options.geometry, options.pose, options.counts, options.seed)
    codec = codec if codec is not None else ChairCodec(options.layout)
    return ChairNode(chair, codec, options.rate, options.status_rate, options.seed, epoch)


@dataclass(frozen=True, slots=True)
class ChairReport:
    """A frame in the chair's transmit FIFO, before it is encoded; delivered at ``arrival``.

    ``arrival`` is chair time, s. ``counts``: the (unwrapped, noisy) encoder counts of an
    ``EncoderCounts`` frame, else ``None``; ``status``: the content of a ``ChairStatus`` frame.
    The batch engine reads these directly, without the frame round trip.
    """

    arrival: float
    counts: tuple[int, int] | None = None
    status: ChairStatus | None = None


class ChairNode:
    """A :class:`Chair` on a CAN bus: its frame schedule, its faults and its command input.

    Parameters
    ----------
    chair
        The chair model; the node steps it.
    codec
        The frame layout.
    rate, status_rate
        Encoder and status frame rates, Hz (status 0: none). Frames go out at k / rate s.
    seed
        Seed of the frame-fault generator.
    epoch
        Added to chair time to make frame timestamps (0 in simulated time).
    """

    def __init__(
        self,
        chair: Chair,
        codec: ChairCodec,
        rate: float = 100.0,
        status_rate: float = 10.0,
        seed: int | None = None,
        epoch: float = 0.0,
    ) -> None:
        self.chair = chair
        self.codec = codec
        self.rate = rate
        self.status_rate = status_rate
        self.epoch = epoch
        self._k_enc = 0
        self._k_sta = 0
        self._fifo: deque[ChairReport] = deque()
        self._fault_rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(3)[2])
        self.sent = 0
        self.dropped = 0
        self.commands = 0
        self.bad_frames = 0

    @property
    def now(self) -> float:
        """Chair time, s."""
        return self.chair.t

    def _next_encoder(self) -> float:
        return self._k_enc / self.rate

    def _next_status(self) -> float:
        return self._k_sta / self.status_rate if self.status_rate > 0 else math.inf

    def next_time(self) -> float:
        """When something next happens on the node: a tick or a delayed frame's arrival, s."""
        head = self._fifo[0].arrival if self._fifo else math.inf
        return min(self._next_encoder(), self._next_status(), head)

    def advance_to(self, t: float) -> list[can.Message]:
        """Run the chair to time ``t`` (s); the frames delivered by then, in order."""
        return [self.frame(report) for report in self.advance_reports(t)]

    def advance_reports(self, t: float) -> list[ChairReport]:
        """:meth:`advance_to`, giving the frames' contents instead of encoded frames."""
        while min(self._next_encoder(), self._next_status()) <= t:
            self._tick()
        self.chair.advance_to(t)
        out: list[ChairReport] = []
        while self._fifo and self._fifo[0].arrival <= t:
            out.append(self._fifo.popleft())
        self.sent += len(out)
        return out

    def frame(self, report: ChairReport) -> can.Message:
        """The CAN frame of a report, stamped with its arrival (plus the epoch)."""
        stamp = self.epoch + report.arrival
        if report.counts is not None:
            return self.codec.encode_counts(*report.counts, timestamp=stamp)
        assert report.status is not None
        return self.codec.encode_status(report.status, timestamp=stamp)

    def _tick(self) -> None:
        t_enc, t_sta = self._next_encoder(), self._next_status()
        t = min(t_enc, t_sta)
        self.chair.advance_to(t)
        if t_enc == t:
            self._k_enc += 1
            self._queue_encoder(t)
        if t_sta == t:
            self._k_sta += 1
            status = ChairStatus(int(self.chair.state), self.chair.estop, self._k_sta - 1)
            self._queue(ChairReport(t, status=status))

    def _queue_encoder(self, t: float) -> None:
        p = self.chair.params
        if p.drop_rate > 0.0 and self._fault_rng.random() < p.drop_rate:
            self.dropped += 1
            return
        delay = 0.0
        if p.delay_rate > 0.0 and self._fault_rng.random() < p.delay_rate:
            delay = float(self._fault_rng.uniform(0.0, p.delay_max))
        self._queue(ChairReport(t + delay, counts=self.chair.read_encoders()))

    def _queue(self, report: ChairReport) -> None:
        """Append to the FIFO; a frame behind a delayed one waits for it."""
        if self._fifo and self._fifo[-1].arrival > report.arrival:
            report = replace(report, arrival=self._fifo[-1].arrival)
        self._fifo.append(report)

    def handle(self, msg: can.Message) -> bool:
        """Take a frame from the bus; True when it was a wheel-speed command and is obeyed."""
        if not self.codec.is_command(msg):
            return False
        try:
            right, left = self.codec.decode_command(msg)
        except FrameError:
            self.bad_frames += 1
            return False
        self.chair.command(right, left)
        self.commands += 1
        return True


class SimChairBus(can.BusABC):
    """python-can backend ``sirius_sim``: an in-process simulated chair (module docstring).

    Parameters
    ----------
    channel
        A label only (default ``"sim"``).
    can_filters
        python-can filters, applied to what :meth:`recv` returns.
    **kwargs
        The options of :func:`sim_options`.
    """

    def __init__(
        self, channel: Any = "sim", can_filters: Any = None, **kwargs: object
    ) -> None:
        self.options = sim_options(kwargs)
        opts = self.options
        self._real = opts.clock == "real"
        self._mono0 = time.monotonic()
        self.node = chair_node(opts, epoch=time.time() if self._real else 0.0)
        self._rx: deque[can.Message] = deque(maxlen=_RX_LIMIT)
        self._lock = threading.Lock()
        self.channel_info = f"sirius simulated chair {channel!r} ({opts.clock} time)"
        super().__init__(channel, can_filters=can_filters)

    @property
    def chair(self) -> Chair:
        """The chair model (read its true pose, press its e-stop)."""
        return self.node.chair

    @property
    def now(self) -> float:
        """The bus clock, s: simulated time, or seconds since the bus opened in real time."""
        return time.monotonic() - self._mono0 if self._real else self.node.now

    def truth(self) -> TruthPose:
        """The chair's true pose now (for tests, batch runs and ``sirius sim --truth``)."""
        with self._lock:
            self._catch_up()
            return self.chair.truth()

    def snapshot(self) -> ChairSnapshot:
        """The whole chair state now."""
        with self._lock:
            self._catch_up()
            return self.chair.snapshot()

    def set_estop(self, engaged: bool) -> None:
        """Press or release the chair's e-stop."""
        with self._lock:
            self._catch_up()
            self.chair.set_estop(engaged)

    def _catch_up(self) -> None:
        """In real time, run the chair to now, keeping the frames it sent for the reader."""
        if self._real:
            self._rx.extend(self.node.advance_to(self.now))

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Deliver a frame to the chair now; it obeys ``WheelSpeedCmd`` and ignores others."""
        with self._lock:
            self._catch_up()
            self.node.handle(msg)
            if self.options.receive_own_messages:
                echo = can.Message(
                    timestamp=self.node.epoch + self.now, arbitration_id=msg.arbitration_id,
                    is_extended_id=msg.is_extended_id, data=msg.data, is_rx=False,
                )
                self._rx.append(echo)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """The next frame that passes the filters; in simulated time ``timeout`` is simulated.

        python-can's ``BusABC.recv`` counts its timeout in wall-clock seconds, which would
        let simulated time run on unboundedly while it waits; simulated time filters here.
        """
        if self._real:
            return super().recv(timeout)
        deadline = math.inf if timeout is None else self.node.now + max(timeout, 0.0)
        while True:
            msg = self._next_sim_frame(deadline)
            if msg is None or self._matches_filters(msg):
                return msg

    def _next_sim_frame(self, deadline: float) -> can.Message | None:
        with self._lock:
            while not self._rx:
                upcoming = self.node.next_time()
                if upcoming > deadline:
                    self.node.advance_to(deadline)
                    return None
                self._rx.extend(self.node.advance_to(upcoming))
            return self._rx.popleft()

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if not self._real:
            deadline = math.inf if timeout is None else self.node.now + max(timeout, 0.0)
            return self._next_sim_frame(deadline), False
        deadline = math.inf if timeout is None else self.now + timeout
        while True:
            with self._lock:
                self._catch_up()
                if self._rx:
                    return self._rx.popleft(), False
                upcoming = self.node.next_time()
            now = self.now
            if now >= deadline:
                return None, False
            time.sleep(max(0.0, min(upcoming, deadline) - now))

    @staticmethod
    def _detect_available_configs() -> list[AutoDetectedConfig]:
        return [{"interface": INTERFACE_NAME, "channel": "sim"}]
