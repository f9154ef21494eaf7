"""One trial: a recording's path, its checks, and one replay on the simulated chair.

What ``sirius replay`` and ``sirius batch`` both build a replay from (docs/design.md §11):
the recording read back with its geometry (:func:`load_path`), the refusal of a path that
fails ``sirius check`` (:func:`refuse_failing`), the controller (:func:`make_controller`),
the recovery with its start pose and simulated chair (:func:`plan_trial`), and the bus-free
link to that chair that the per-trial loop of ``sirius batch`` drives (:class:`SimLink`,
:func:`simulate_trial`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

from sirius_cli.bound import CheckReport, CheckSettings, Tube, check_path
from sirius_cli.config import Decimation, Gains, RobotGeometry, SiriusConfig
from sirius_cli.control import Controller, PathFollower
from sirius_cli.engine import Recovery
from sirius_cli.errors import BadInputError
from sirius_cli.kinematics import offset_pose
from sirius_cli.logs import Recording, RunLogWriter, read_recording, recording_geometry
from sirius_cli.odometry import odometry_step
from sirius_cli.path import PathModel, build_path
from sirius_cli.peers import Kanayama, KanayamaGains, PurePursuit, PursuitParams
from sirius_cli.records import REST_COUNTS, SIM_END_POSE, Event, ReplayState, TruthPose
from sirius_cli.replay import Reading, ReplayOutcome, ReplaySink, run_link
from sirius_cli.samples import SampleColumns
from sirius_drivers.chair import ChairParams
from sirius_drivers.codec import ChairCodec, wrap_int32
from sirius_drivers.simbus import ChairNode, ChairReport, SimOptions, chair_node

Pose = tuple[float, float, float]

CONTROLLERS = ("pf", "kanayama", "pure-pursuit")
"""Controller names: the paper's path follower and its two peers (:mod:`sirius_cli.peers`)."""


# -- controllers --------------------------------------------------------------------------------


def make_controller(name: str, gains: Gains) -> Controller:
    """The controller ``name`` (one of :data:`CONTROLLERS`) with K_φ and b_φ from ``gains``.

    The peers report d_q with the same K_φ and regulate their speed on the same ellipse (5)
    (b_φ); their own gains keep the defaults of :mod:`sirius_cli.peers`.
    """
    if name == "pf":
        return PathFollower(gains)
    if name == "kanayama":
        return Kanayama(KanayamaGains(b_phi=gains.b_phi, k_phi=gains.k_phi))
    if name == "pure-pursuit":
        return PurePursuit(PursuitParams(b_phi=gains.b_phi, k_phi=gains.k_phi))
    raise BadInputError(f"unknown controller {name!r} (known: {', '.join(CONTROLLERS)})")


def parse_controllers(text: str) -> tuple[str, ...]:
    """``"pf,kanayama"`` → ("pf", "kanayama"); BadInputError for an unknown or empty list."""
    names = tuple(dict.fromkeys(n.strip() for n in text.split(",") if n.strip()))
    if not names:
        raise BadInputError("--controller needs at least one of " + ", ".join(CONTROLLERS))
    for name in names:
        if name not in CONTROLLERS:
            raise BadInputError(f"unknown controller {name!r} (known: {', '.join(CONTROLLERS)})")
    return names


# -- one trial, as sirius replay builds it --------------------------------------------------------


@dataclass(frozen=True)
class LoadedPath:
    """A recording read back, the configuration with its geometry, and its path model."""

    recording: Recording
    config: SiriusConfig
    model: PathModel

    @property
    def true_end(self) -> Pose | None:
        """Where a simulated chair truly stood at the recording's end (:func:`true_end`)."""
        return true_end(self.recording.meta)

    @property
    def rest(self) -> Pose | None:
        """Where the odometry puts the chair when the recording closed (:func:`rest_pose`)."""
        return rest_pose(self.model, self.recording.meta)


def true_end(meta: Mapping[str, object]) -> Pose | None:
    """The true end pose a recording of the simulated chair carries (``sim_end_pose``: x m,
    y m, φ rad), or None — a real chair's recording, an older file, or a value that is not
    three finite numbers (then the odometry's end pose stands for it)."""
    value = meta.get(SIM_END_POSE)
    if not isinstance(value, list | tuple) or len(value) != 3:
        return None
    if not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
               for v in value):
        return None
    return float(value[0]), float(value[1]), float(value[2])


def rest_pose(model: PathModel, meta: Mapping[str, object]) -> Pose | None:
    """The pose at the recording's last encoder reading (``rest_counts``,
    :data:`~sirius_cli.records.REST_COUNTS`): the path's end pose moved on by the wheels'
    turns since the last sample of its last piece, exactly along the arc
    (:func:`~sirius_cli.kinematics.arc_step`), m, m, rad. The replay's odometry starts
    there: the creep a stop folds in turns an uneven chair a little, and over a long
    recovery that heading is the distance from the start it comes to rest at.

    None — the path's end pose stands for it — for an older file, a value that is not two
    integers, or counts that the recorder would have kept as a sample ((ΔN_R)² + (ΔN_L)² ≥
    the recording's Δ_max from its last sample: not this recording's rest).
    """
    value = meta.get(REST_COUNTS)
    if (not isinstance(value, list | tuple) or len(value) != 2
            or not all(isinstance(v, int) and not isinstance(v, bool) for v in value)):
        return None
    columns, last = model.samples, model.pieces[-1].last_sample
    turned = (int(value[0]) - int(columns.n_right[last]), int(value[1]) - int(columns.n_left[last]))
    final = (int(value[0]) - int(columns.n_right[-1]), int(value[1]) - int(columns.n_left[-1]))
    if final[0] ** 2 + final[1] ** 2 >= _delta_max(meta):
        return None
    return odometry_step(model.end_pose, turned[0], turned[1], model.geometry)


def _delta_max(meta: Mapping[str, object]) -> int:
    """The recording's Δ_max (counts², its ``decimation`` metadata; the default if absent)."""
    decimation = meta.get("decimation")
    value = decimation.get("delta_max") if isinstance(decimation, Mapping) else None
    if isinstance(value, int) and not isinstance(value, bool) and value > 0:
        return value
    return Decimation().delta_max


def load_path(path: Path, config: SiriusConfig) -> LoadedPath:
    """Read a recording and build its path model with the recording's own geometry."""
    recording = read_recording(path)
    geometry = recording_geometry(recording, config.geometry)
    model = path_model(recording.samples, geometry, str(path))
    return LoadedPath(recording, replace(config, geometry=geometry), model)


def path_model(samples: SampleColumns, geometry: RobotGeometry, source: str) -> PathModel:
    """The path model of a recording's samples (the one call replay and batch both make)."""
    return build_path(samples, geometry, source=source)


def check_verdict(model: PathModel, config: SiriusConfig, source: str,
                  force: bool) -> tuple[str | None, tuple[Tube, ...]]:
    """:func:`refuse_failing` as values: (why ``sirius check`` refuses the path with
    ``config``'s settings, or None; the tubes it certified, () when refused)."""
    try:
        return None, refuse_failing(model, config, source, force).tubes
    except BadInputError as exc:
        return str(exc), ()


def refuse_failing(model: PathModel, config: SiriusConfig, source: str,
                   force: bool) -> CheckReport:
    """The path's ``sirius check`` report; BadInputError when it fails (unless ``force``)."""
    report = check_path(model, CheckSettings.from_config(config))
    if report.ok or force:
        return report
    listed = "; ".join(v.describe() for v in report.violations[:3])
    more = f" (+{len(report.violations) - 3} more)" if len(report.violations) > 3 else ""
    raise BadInputError(
        f"{source}: fails sirius check: {listed}{more}; use --force to replay anyway"
    )


@dataclass(frozen=True)
class TrialPlan:
    """One replay on the simulated chair: the recovery, the start pose and the chair.

    ``chair`` holds what :class:`~sirius_drivers.simbus.SimChairBus` (``sirius replay``) and
    :class:`SimLink` (batch) both build the chair and its node from (simulated clock).
    """

    recovery: Recovery
    start: Pose
    chair: SimOptions


def start_poses(model: PathModel, initial_error: Pose = (0.0, 0.0, 0.0),
                true_end: Pose | None = None, rest: Pose | None = None) -> tuple[Pose, Pose]:
    """(odometry start, simulated chair's true start) of a trial (:func:`plan_trial`): the
    pose at the recording's rest (:func:`rest_pose`; the recorded end pose when ``rest`` is
    None) ⊕ ``initial_error``, and where the chair truly ended ⊕ the same error (the
    odometry start when ``true_end`` is not known)."""
    start = offset_pose(model.end_pose if rest is None else rest, initial_error)
    return start, start if true_end is None else offset_pose(true_end, initial_error)


def plan_trial(
    model: PathModel,
    config: SiriusConfig,
    controller: Controller,
    initial_error: Pose = (0.0, 0.0, 0.0),
    chair: ChairParams | None = None,
    seed: int | None = None,
    true_end: Pose | None = None,
    tubes: Sequence[Tube] = (),
    rest: Pose | None = None,
) -> TrialPlan:
    """The recovery of ``model`` from its end pose ⊕ ``initial_error`` (e_x, e_y m; e_φ rad).

    ``config.geometry`` is the replaying chair's (odometry and the simulated chair); the path
    model keeps the recording's. ``true_end``: where the simulated chair truly stands at the
    end of the recording (:func:`true_end`), when known; it starts there ⊕ the error, while
    the odometry starts from the recorded end pose, as on a real chair. ``tubes``: where
    ``sirius check`` certified a leg's start only for small errors (:attr:`CheckReport.tubes`),
    which the supervisor then holds the recovery to. ``rest``: the odometry's pose at the
    recording's last reading (:func:`rest_pose`), where the odometry starts (the path's
    end pose when None).
    """
    start, chair_start = start_poses(model, initial_error, true_end, rest)
    params = chair or ChairParams.from_dynamics(config.chair)
    options = SimOptions(clock="sim", seed=seed, pose=chair_start, params=params,
                         geometry=config.geometry, layout=config.can)
    return TrialPlan(Recovery(model, controller, config, tuple(tubes)), start, options)


@dataclass
class SimLink:
    """The simulated chair without a bus, as :class:`SimChairBus` shows it in simulated time.

    :meth:`receive` advances the node to its next delivery (or to the deadline) exactly as
    ``SimChairBus.recv`` does, and hands over the reports' contents instead of frames:
    counts wrapped to int32 as on the wire. Commands reach the chair quantised as the
    ``WheelSpeedCmd`` frame quantises them.
    """

    node: ChairNode
    _pending: list[ChairReport] = field(default_factory=list)

    @classmethod
    def open(cls, options: SimOptions, codec: ChairCodec | None = None) -> SimLink:
        """The link to a chair built from ``options`` (as :class:`SimChairBus` builds it)."""
        return cls(chair_node(options, codec=codec))

    @property
    def now(self) -> float:
        """Simulated time, s."""
        return self.node.now

    def truth(self) -> TruthPose:
        """The chair's true pose now."""
        return self.node.chair.truth()

    def receive(self, timeout: float) -> Reading | None:
        """The next report within ``timeout`` simulated seconds, decoded; else ``None``."""
        node = self.node
        deadline = node.now + max(timeout, 0.0)
        while not self._pending:
            upcoming = node.next_time()
            if upcoming > deadline:
                node.advance_reports(deadline)
                return None
            self._pending = node.advance_reports(upcoming)[::-1]
        report = self._pending.pop()
        stamp = node.epoch + report.arrival
        if report.counts is not None:
            return Reading(stamp, counts=(wrap_int32(report.counts[0]),
                                          wrap_int32(report.counts[1])))
        assert report.status is not None
        return Reading(stamp, estop=report.status.estop)

    def command(self, wheel_right: float, wheel_left: float) -> None:
        """Apply a command now, quantised as its ``WheelSpeedCmd`` frame quantises it."""
        self.node.chair.command(*self.node.codec.quantise_command(wheel_right, wheel_left))

    def stop(self) -> bool:
        """Command zero; always delivered."""
        self.command(0.0, 0.0)
        return True


@dataclass
class TrialLog:
    """A :class:`~sirius_cli.replay.ReplaySink` that keeps a trial in memory (and a run log).

    ``writer``: also write every record to a run log (``--keep-logs``); ``None`` for none.
    """

    writer: RunLogWriter | None = None
    states: list[ReplayState] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    truth: list[TruthPose] = field(default_factory=list)

    def add_state(self, state: ReplayState) -> None:
        """Keep one control step."""
        self.states.append(state)
        if self.writer is not None:
            self.writer.add_state(state)

    def add_event(self, event: Event) -> None:
        """Keep one event."""
        self.events.append(event)
        if self.writer is not None:
            self.writer.add_event(event)

    def add_truth(self, pose: TruthPose) -> None:
        """Keep one true pose."""
        self.truth.append(pose)
        if self.writer is not None:
            self.writer.add_truth(pose)


def simulate_trial(plan: TrialPlan, sink: ReplaySink, codec: ChairCodec | None = None,
                   ) -> ReplayOutcome:
    """Run one planned trial on a bus-free chair to its end (no I/O unless ``sink`` writes)."""
    link = SimLink.open(plan.chair, codec)
    return run_link(link, plan.recovery, plan.start, sink, truth=link.truth,
                    clock=lambda: link.node.chair.t)


