"""Scripted batch evaluation: recordings × scenarios × controllers on the simulated chair.

Each **trial** is one replay of a recording (docs/design.md §2, "batch"): the chair starts at the
recording's end pose ⊕ an initial error, and :class:`~sirius_cli.recovery.Recovery` drives it
back with one controller — the paper's path follower (``pf``), Kanayama's tracking
(``kanayama``) or pure pursuit with rotate-in-place (``pure-pursuit``). A trial is built by
:func:`plan_trial`, the same function ``sirius replay`` uses, and runs through the same loop,
:func:`sirius_cli.replay.run_link`, with the same guards (200 ms encoder timeout, e-stop,
final zero command, error limits, uniqueness). Only the link differs: ``sirius replay``
reaches the in-process chair through its python-can bus (:class:`~sirius_drivers.simbus.
SimChairBus`, frames encoded and decoded), a batch trial through :class:`SimLink`, which
reads the chair node's reports directly — same node, same schedule, same seeded faults,
same command quantisation, no bus and no per-step I/O. So a trial gives the same states
whether run by ``sirius replay --seed S`` or here with seed S (tested to 1e-9).

That per-trial loop costs a few dozen microseconds of Python per control step. Every
controller's trials therefore run, by default, in the lock-step engine of
:mod:`sirius_cli.fleet`: the same formulas over arrays with one element per trial, the same
schedule and the same seeded draws, so the same rows (``engine="loop"`` runs every trial
per trial instead; tests compare the two). Run logs (``keep_logs``), chairs with delayed
frames and groups of fewer than :data:`FLEET_MIN` trials take the per-trial loop.

Python API::

    from sirius_cli.batch import evaluate, write_csv

    rows = evaluate(["drive.mcap"], ["sweep.toml"],  # or Scenario objects (load_scenario)
                    controllers=("pf", "kanayama", "pure-pursuit"), workers=2)
    write_csv(rows, "results.csv")
    worst = max(r.max_e_y for r in rows if r.controller == "pf")

Metrics per trial (:class:`TrialResult`): outcome and reason, max and RMS |e_y|, max |e_φ|
(the controller's path-frame errors), duration, jumps, mean speed (odometry distance over
duration), the distance of the final pose from the recording's start by odometry and by the
chair's true pose, and the largest distance of the true position from the recorded path.
Recordings carry no true path (the recording's path model *is* the chair's odometry during
the drive), so that deviation is measured against the path model; ``deviation_reference``
says so in every row.

Executors: ``process`` (``workers`` processes; ``workers=1`` runs in this process) and
``dask`` (dask.distributed — an optional extra — on the cluster at ``scheduler``, or a
``LocalCluster`` of ``workers`` workers; its workers need sirius installed). Trials are
independent and seeded, so every executor returns the same rows in the same order. A script
that runs more than one worker needs the usual ``if __name__ == "__main__":`` guard, as with
any :mod:`multiprocessing` program (worker processes import the main module).
"""

from __future__ import annotations

import csv
import importlib
import io
import json
import logging
import math
import multiprocessing
import statistics
import threading
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from contextlib import ExitStack
from dataclasses import asdict, dataclass, field, fields, replace
from multiprocessing.context import BaseContext
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from sirius_cli.bound import CheckSettings, Tube
from sirius_cli.config import RobotGeometry, SiriusConfig
from sirius_cli.engine import COMPLETED, follower_for
from sirius_cli.errors import BadInputError
from sirius_cli.fleet import Fleet, FleetOutcome, FleetTrial
from sirius_cli.fleet import supported as fleet_supports
from sirius_cli.logs import (
    RunLogWriter,
    file_sha256,
)
from sirius_cli.metrics import (
    NO_TRUE_PATH,
    PathReference,
    Sums,
    TrialMetrics,
    metrics_of,
    run_log_metrics,
    trial_metrics,
)
from sirius_cli.outputs import write_text
from sirius_cli.path import PathModel
from sirius_cli.samples import SampleColumns
from sirius_cli.scenarios import Scenario, ScenarioPoint, default_scenario, load_scenario
from sirius_cli.trial import (
    CONTROLLERS,
    LoadedPath,
    SimLink,
    TrialLog,
    TrialPlan,
    check_verdict,
    load_path,
    make_controller,
    parse_controllers,
    path_model,
    plan_trial,
    refuse_failing,
    simulate_trial,
    start_poses,
)
from sirius_drivers.chair import ChairParams
from sirius_drivers.codec import ChairCodec

__all__ = [
    "CONTROLLERS", "NO_TRUE_PATH", "LoadedPath", "PathReference", "SimLink", "Sums",
    "TrialLog", "TrialMetrics", "TrialPlan", "load_path", "make_controller", "metrics_of",
    "parse_controllers", "path_model", "plan_trial", "refuse_failing", "run_log_metrics",
    "simulate_trial", "trial_metrics",
]
"""Trial set-up (:mod:`sirius_cli.trial`) and metrics (:mod:`sirius_cli.metrics`) are
importable from here too, as before they had modules of their own."""

logger = logging.getLogger(__name__)

Pose = tuple[float, float, float]
FloatArray = NDArray[np.float64]

LOCK_STEP = "lock-step"
"""A row's ``engine`` when the fleet ran it (:mod:`sirius_cli.fleet`)."""
ERROR = "error"
"""Outcome of a trial that raised (the reason names the exception); the batch goes on."""
REFUSED = "refused"
"""Outcome of the trials of a recording that fails ``sirius check`` (without ``force``)."""
Executor = Literal["process", "dask"]
Engine = Literal["fleet", "loop"]
ENGINES = ("fleet", "loop")
"""``fleet``: the lock-step engine (:mod:`sirius_cli.fleet`) where it models the trial, the
per-trial loop elsewhere; ``loop``: the per-trial loop for every trial (the reference)."""


# -- trials, results -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Source:
    """A recording ready to ship to a worker: name, digest, samples and geometry."""

    name: str
    sha256: str
    samples: SampleColumns
    geometry: RobotGeometry
    refusal: str | None = None
    """Why ``sirius check`` refuses the recording (its trials are not run), else None."""
    true_end: Pose | None = None
    """Where the simulated chair that made it truly stood at its end, if known
    (:func:`sirius_cli.trial.true_end`): the simulated chairs start there."""
    tubes: tuple[Tube, ...] = ()
    """Its leaving tubes (:attr:`sirius_cli.bound.CheckReport.tubes`, with the batch's
    settings, as its refusal): the supervisor holds every trial to them."""
    rest: Pose | None = None
    """The odometry's pose at its last reading (:func:`sirius_cli.trial.rest_pose`), where
    every trial's odometry starts."""
    checked: CheckSettings | None = None
    """The settings its refusal and tubes were judged with (the batch's configuration); a
    trial whose configuration gives other settings — another ``[chair]`` table, gains,
    limits — is judged again with its own, as ``sirius replay`` would judge it."""
    force: bool = False
    """Run its trials whatever the check says (``--force``)."""

    def model(self) -> PathModel:
        """Its path model (built the same way as :func:`load_path` builds it)."""
        return path_model(self.samples, self.geometry, self.name)


@dataclass(frozen=True)
class TrialSpec:
    """One trial to run: which recording, controller and scenario point.

    ``index`` is the row's position in the batch; ``source`` the recording's position.
    """

    index: int
    source: int
    controller: str
    point: ScenarioPoint


@dataclass(frozen=True)
class TrialResult:
    """One row of a batch: the trial's parameters, then its metrics (:class:`TrialMetrics`).

    ``index``: the row's position in the batch. ``trial``: the point's position in its
    scenario's sweep. ``seed``: the chair's seed (``sirius replay --seed``).
    ``initial_error``: (e_x, e_y, e_φ) of the start, m, m, rad. ``settings``: the scenario's
    dotted keys and values (``gains.k_mov``, ``chair.slip`` …).
    """

    index: int
    recording: str
    controller: str
    scenario: str
    trial: int
    seed: int
    initial_error: Pose
    settings: tuple[tuple[str, float], ...]
    outcome: str
    reason: str
    steps: int
    duration: float
    jumps: int
    max_e_y: float
    rms_e_y: float
    max_e_phi: float
    mean_speed: float
    end_distance_odometry: float
    end_distance_true: float
    max_deviation: float
    deviation_reference: str
    engine: str = "per-trial"
    """How the trial ran: ``lock-step`` (the fleet), or ``per-trial`` (the loop: run logs,
    delayed frames, ``--engine loop``, or a fleet that failed — logged)."""

    @property
    def metrics(self) -> TrialMetrics:
        """The metrics alone."""
        return TrialMetrics(**{name: getattr(self, name) for name in _METRIC_NAMES})

    def to_dict(self) -> dict[str, Any]:
        """A flat, JSON- and CSV-ready row (settings as their dotted keys)."""
        e_x, e_y, e_phi = self.initial_error
        row: dict[str, Any] = {
            "index": self.index, "recording": self.recording, "controller": self.controller,
            "scenario": self.scenario, "trial": self.trial, "seed": self.seed,
            "initial_e_x": e_x, "initial_e_y": e_y, "initial_e_phi": e_phi,
        }
        row.update(dict(self.settings))
        row.update({name: getattr(self, name) for name in _METRIC_NAMES})
        row["engine"] = self.engine
        return row


_METRIC_NAMES = tuple(f.name for f in fields(TrialMetrics))


@dataclass(frozen=True)
class Chunk:
    """Trials of one recording run by one worker call: the unit shipped to executors."""

    source: Source
    config: SiriusConfig
    specs: tuple[TrialSpec, ...]
    log_dir: str | None = None
    engine: Engine = "fleet"


def trial_config(base: SiriusConfig, geometry: RobotGeometry,
                 point: ScenarioPoint) -> SiriusConfig:
    """``base`` with the recording's geometry, then the scenario's config keys on top."""
    return replace(base, geometry=geometry).with_overrides(point.config_settings())


def _result(spec: TrialSpec, source: Source, metrics: TrialMetrics,
            engine: str = "per-trial") -> TrialResult:
    """The row of a trial (the metrics' fields read one by one: ``asdict`` copies deeply,
    which cost more than the row itself)."""
    p = spec.point
    return TrialResult(spec.index, source.name, spec.controller, p.scenario, p.index, p.seed,
                       p.initial_error, p.settings,
                       **{name: getattr(metrics, name) for name in _METRIC_NAMES},
                       engine=engine)


def _log_path(log_dir: str, source: Source, spec: TrialSpec) -> Path:
    stem = Path(source.name).name.removesuffix(".mcap")
    return Path(log_dir) / f"{stem}.{spec.controller}.{spec.index:05d}.run.mcap"


def _log_meta(source: Source, spec: TrialSpec, config: SiriusConfig) -> dict[str, Any]:
    p = spec.point
    return {
        "source_recording": source.name, "source_sha256": source.sha256,
        "settings": config.to_dict(), "initial_error": list(p.initial_error),
        "bus": {"interface": "sirius batch (bus-free simulated chair)", "channel": None},
        "forced": False, "controller": spec.controller, "scenario": p.scenario,
        "trial": p.index, "seed": p.seed, "chair": asdict(p.chair_params(config.chair)),
    }


def run_trial(chunk: Chunk, spec: TrialSpec, model: PathModel, reference: PathReference,
              codec: ChairCodec, tubes: tuple[Tube, ...] | None = None) -> TrialResult:
    """Run one trial; any exception becomes an ``error`` row instead of ending the batch.
    ``tubes``: those its configuration's check certified (the source's when None)."""
    try:
        config = trial_config(chunk.config, chunk.source.geometry, spec.point)
        chair = spec.point.chair_params(chunk.config.chair)
        plan = plan_trial(model, config, make_controller(spec.controller, config.gains),
                          spec.point.initial_error, chair, spec.point.seed,
                          chunk.source.true_end,
                          chunk.source.tubes if tubes is None else tubes, chunk.source.rest)
        if chunk.log_dir is None:
            return _finish(spec, chunk.source, plan, TrialLog(), reference, codec)
        path = _log_path(chunk.log_dir, chunk.source, spec)
        with RunLogWriter(path, _log_meta(chunk.source, spec, config)) as writer:
            return _finish(spec, chunk.source, plan, TrialLog(writer), reference, codec)
    except Exception as exc:  # a trial's failure is a row, not the end of the batch
        failed = _no_trial(ERROR, f"{type(exc).__name__}: {exc}", reference)
        return _result(spec, chunk.source, failed)


def _finish(spec: TrialSpec, source: Source, plan: TrialPlan, log: TrialLog,
            reference: PathReference, codec: ChairCodec) -> TrialResult:
    outcome = simulate_trial(plan, log, codec)
    if log.writer is not None:
        log.writer.set_outcome(outcome.outcome, outcome.reason)
    metrics = trial_metrics(outcome.outcome, outcome.reason, log.states, log.events, log.truth,
                            reference)
    return _result(spec, source, metrics)


def run_chunk(chunk: Chunk) -> list[TrialResult]:
    """Run a chunk's trials (the function executors call; picklable); rows in spec order.

    With the ``fleet`` engine the trials go through :class:`Fleet` (one per controller and
    b_φ), and the rest — run logs, what the fleet does not model — through
    :func:`run_trial`; both give the same rows (tested).
    """
    model = chunk.source.model()
    reference = PathReference.from_model(model)
    set_ups = _SetUps(chunk, model)
    verdicts = {spec.index: set_ups.verdict(spec.point) for spec in chunk.specs}
    done = {spec.index: _result(spec, chunk.source, _no_trial(REFUSED, why, reference))
            for spec in chunk.specs if (why := verdicts[spec.index][0]) is not None}
    live = [spec for spec in chunk.specs if spec.index not in done]
    codec = ChairCodec(chunk.config.can)
    if chunk.engine == "fleet":
        done |= _run_fleets(chunk, live, set_ups, reference, codec)
    return [done.get(spec.index)
            or run_trial(chunk, spec, model, reference, codec, verdicts[spec.index][1])
            for spec in chunk.specs]


@dataclass
class _SetUps:
    """The configurations, simulated chairs and start poses of a chunk's trials, each built
    (and validated) once per distinct scenario setting or initial error rather than once
    per trial: a sweep's seeds share them, and the thousands of trials of a fleet chunk
    take about a tenth of its set-up time (the same objects, so the same rows)."""

    chunk: Chunk
    model: PathModel
    _configs: dict[tuple[tuple[str, float], ...], tuple[SiriusConfig, ChairParams]] = field(
        default_factory=dict)
    _starts: dict[Pose, tuple[Pose, Pose]] = field(default_factory=dict)
    _verdicts: dict[tuple[tuple[str, float], ...], tuple[str | None, tuple[Tube, ...]]] = field(
        default_factory=dict)
    _checks: dict[CheckSettings, tuple[str | None, tuple[Tube, ...]]] = field(
        default_factory=dict)

    def config(self, point: ScenarioPoint) -> tuple[SiriusConfig, ChairParams]:
        """:func:`trial_config` and the simulated chair at ``point`` (raises as they do)."""
        known = self._configs.get(point.settings)
        if known is None:
            base = self.chunk.config
            known = (trial_config(base, self.chunk.source.geometry, point),
                     point.chair_params(base.chair))
            self._configs[point.settings] = known
        return known

    def verdict(self, point: ScenarioPoint) -> tuple[str | None, tuple[Tube, ...]]:
        """(why the check refuses the recording with ``point``'s configuration, or None;
        its tubes): the source's own where the check's settings are the same, else judged
        once per distinct settings (:func:`~sirius_cli.trial.check_verdict`). A point whose
        configuration is invalid is not refused here: its trial words the error row."""
        known = self._verdicts.get(point.settings)
        if known is None:
            known = self._judge(point)
            self._verdicts[point.settings] = known
        return known

    def _judge(self, point: ScenarioPoint) -> tuple[str | None, tuple[Tube, ...]]:
        """:meth:`verdict`, uncached by point (the check itself once per distinct check
        settings)."""
        source = self.chunk.source
        try:
            config, _ = self.config(point)
        except Exception:  # the per-trial loop words the error row
            return None, source.tubes
        settings = CheckSettings.from_config(config)
        if source.checked is None or settings == source.checked:
            return source.refusal, source.tubes
        known = self._checks.get(settings)
        if known is None:
            known = check_verdict(self.model, config, source.name, source.force)
            self._checks[settings] = known
        return known

    def starts(self, point: ScenarioPoint) -> tuple[Pose, Pose]:
        """:func:`~sirius_cli.trial.start_poses` of ``point``'s initial error."""
        known = self._starts.get(point.initial_error)
        if known is None:
            source = self.chunk.source
            known = start_poses(self.model, point.initial_error, source.true_end, source.rest)
            self._starts[point.initial_error] = known
        return known


def _fleet_trial(chunk: Chunk, spec: TrialSpec, set_ups: _SetUps) -> FleetTrial | None:
    """The trial as the fleet runs it, or None when the per-trial loop must run it."""
    if chunk.log_dir is not None:
        return None
    try:
        config, chair = set_ups.config(spec.point)
        start, chair_start = set_ups.starts(spec.point)
    except Exception as exc:  # the per-trial loop words the error row
        logger.debug("trial %d runs in the per-trial loop: %s", spec.index, exc)
        return None
    trial = FleetTrial(config, start, chair, spec.point.seed, chair_start)
    return trial if fleet_supports(trial) else None


def _run_fleets(chunk: Chunk, specs: Sequence[TrialSpec], set_ups: _SetUps,
                reference: PathReference, codec: ChairCodec) -> dict[int, TrialResult]:
    """The trials ``specs`` that the fleet models, run in fleets of one controller, one b_φ
    (and, for a peer, one K_φ: its gains are the controller's own) and one set of tubes."""
    groups: dict[tuple[str, float, float | None, tuple[Tube, ...]],
                 list[tuple[TrialSpec, FleetTrial]]] = {}
    for spec in specs:
        trial = _fleet_trial(chunk, spec, set_ups)
        if trial is not None:
            gains = trial.config.gains
            k_phi = None if spec.controller == "pf" else gains.k_phi  # a peer's own gain
            key = (spec.controller, gains.b_phi, k_phi, set_ups.verdict(spec.point)[1])
            groups.setdefault(key, []).append((spec, trial))
    results: dict[int, TrialResult] = {}
    for (name, _, _, tubes), group in groups.items():
        if len(group) < FLEET_MIN:  # the per-trial loop is faster for so few
            continue
        try:
            follower = follower_for(make_controller(name, group[0][1].config.gains))
            outcomes = Fleet(set_ups.model, [trial for _, trial in group], codec, reference,
                             tubes=tubes, follower=follower).run()
        except Exception as exc:  # the per-trial loop runs these trials, and words any error row
            logger.warning("lock-step engine failed on %d trial(s) of %s (%s: %s); running them"
                           " in the per-trial loop, which is much slower", len(group),
                           chunk.source.name, type(exc).__name__, exc)
            continue
        for (spec, _), out in zip(group, outcomes, strict=True):
            if out.supported:
                results[spec.index] = _result(spec, chunk.source,
                                              fleet_metrics(out, reference), LOCK_STEP)
    return results


def fleet_metrics(out: FleetOutcome, reference: PathReference) -> TrialMetrics:
    """:func:`trial_metrics` of a fleet trial, from the sums it accumulated."""
    return metrics_of(out.outcome, out.reason, out.sums, reference)


def _no_trial(outcome: str, reason: str, reference: PathReference) -> TrialMetrics:
    return metrics_of(outcome, reason, Sums(), reference)


# -- the sweep -------------------------------------------------------------------------------------


def load_sources(
    recordings: Sequence[str | Path], config: SiriusConfig, force: bool = False
) -> list[Source]:
    """Read and check each recording once with ``config`` (BadInputError for one that cannot
    be read).

    A recording that fails ``sirius check`` is kept with its :attr:`Source.refusal` (its
    trials become ``refused`` rows) unless ``force``. A trial whose configuration gives other
    check settings is judged again with its own (:meth:`_SetUps.verdict`, once per distinct
    settings in a worker).
    """
    sources = []
    for item in recordings:
        path = Path(item)
        loaded = load_path(path, config)
        refusal, tubes = check_verdict(loaded.model, loaded.config, str(path), force)
        sources.append(Source(str(path), file_sha256(path), loaded.recording.samples,
                              loaded.config.geometry, refusal, loaded.true_end, tubes,
                              loaded.rest, CheckSettings.from_config(loaded.config), force))
    return sources


def plan_specs(n_sources: int, scenarios: Sequence[Scenario],
               controllers: Sequence[str]) -> list[TrialSpec]:
    """Every (recording, scenario point, controller), recording-major, controller-minor."""
    points = [point for scenario in scenarios for point in scenario.points()]
    specs: list[TrialSpec] = []
    for source in range(n_sources):
        for point in points:
            for name in controllers:
                specs.append(TrialSpec(len(specs), source, name, point))
    return specs


def make_chunks(sources: Sequence[Source], specs: Sequence[TrialSpec], config: SiriusConfig,
                workers: int, log_dir: str | None, engine: Engine = "fleet") -> list[Chunk]:
    """Specs grouped by recording, and by engine: the fleet's trials (every controller's,
    without run logs) in big chunks, the per-trial loop's in small ones (:func:`chunk_size`)."""
    chunks: list[Chunk] = []
    for number, source in enumerate(sources):
        own = [s for s in specs if s.source == number]
        fleet = engine == "fleet" and log_dir is None
        lockstep = [s for s in own if fleet]
        looped = [s for s in own if not fleet]
        for group, kind in ((lockstep, "fleet"), (looped, "loop")):
            size = chunk_size(len(group), workers, "fleet" if kind == "fleet" else "loop")
            for k in range(0, len(group), size):
                chunks.append(Chunk(source, config, tuple(group[k:k + size]), log_dir, engine))
    return chunks


FLEET_CHUNK = 4096
"""Trials a fleet chunk may grow to: big enough to vectorise, small enough to report."""
FLEET_MIN = 6
"""Trials of one controller (and b_φ) below which the per-trial loop runs them: a fleet's
set-up and its fixed cost per tick repay themselves from about five trials
(``bathroom.mcap``: the path follower's 4 trials 2.4 s in a fleet, 1.7 s one by one; 8
trials 1.7 s against 2.9 s; Kanayama and pure pursuit alike)."""
FLEET_SPLIT = 1024
"""Trials a fleet chunk keeps at least when the fleet is split between workers. A lock-step
tick costs a fixed part (about 1 ms) plus about 1.2 µs per trial, and a worker pool, when it
cannot fork (:func:`pool_context`), about 0.5–2 s to start: halving a fleet of n trials saves
about 0.6 µs × n per tick, which repays such a pool only from about 800 trials
(bathroom.mcap, 1,300 ticks). Smaller fleets stay whole, and a batch that is one chunk runs
in this process (:func:`pool_size`)."""


def chunk_size(trials: int, workers: int, engine: Engine) -> int:
    """Trials per chunk: four chunks per worker (progress, balance), but fleets of up to
    :data:`FLEET_CHUNK` trials, split between workers only into chunks of at least
    :data:`FLEET_SPLIT`."""
    size = math.ceil(trials / (4 * workers))
    if engine == "fleet":
        size = max(size, min(FLEET_CHUNK, max(math.ceil(trials / workers), FLEET_SPLIT)))
    return max(1, size)


def pool_size(chunks: int, workers: int) -> int:
    """Processes to run ``chunks`` chunks on with up to ``workers``: 1 (this process, no
    pool) for a single chunk, since a pool only adds its start-up to it."""
    return max(1, min(workers, chunks))


Progress = Callable[[int, int], None]


def evaluate(
    recordings: Sequence[str | Path],
    scenarios: Sequence[Scenario | str | Path] | None = None,
    controllers: Sequence[str] = CONTROLLERS,
    workers: int = 1,
    executor: Executor = "process",
    scheduler: str | None = None,
    seed: int = 0,
    keep_logs: str | Path | None = None,
    *,
    config: SiriusConfig | None = None,
    force: bool = False,
    progress: Progress | None = None,
    engine: Engine = "fleet",
) -> list[TrialResult]:
    """Run every recording × scenario point × controller on the simulated chair.

    Parameters
    ----------
    recordings
        Recording files (``sirius record``).
    scenarios
        Scenario sweeps: parsed (:func:`sirius_cli.scenarios.load_scenario`) or TOML files
        (read with base seed ``seed``); ``None``: one trial per recording with the default
        settings and chair seed ``seed``.
    controllers
        Names from :data:`CONTROLLERS`.
    workers
        Parallel workers (processes, or Dask workers of a LocalCluster).
    executor
        ``"process"`` or ``"dask"``.
    scheduler
        Address of a Dask scheduler (``tcp://host:8786``); ``None``: a LocalCluster.
    seed
        Base seed of the default scenario (scenario files carry their own seeds).
    keep_logs
        Directory for one run log per trial (``NAME.CONTROLLER.INDEX.run.mcap``, written by
        the worker, so on a remote Dask cluster on the workers' file system); ``None``
        keeps none.
    config
        Base settings (``load_config``); defaults when ``None``.
    force
        Run recordings that fail ``sirius check`` (else their rows are ``refused``).
    progress
        Called with (trials done, trials in all) as results come in.
    engine
        ``"fleet"`` (default): every controller's trials in lock step
        (:mod:`sirius_cli.fleet`), everything else per trial; ``"loop"``: every trial
        through the per-trial loop. Both give the same rows.

    Returns
    -------
    list[TrialResult]
        One row per trial in spec order, the same for every executor and worker count.

    Raises
    ------
    BadInputError
        A recording cannot be read, a controller name is unknown, the worker count is
        below one, or Dask is not installed.
    """
    specs, chunks = _prepare(recordings, scenarios, controllers, workers, seed, keep_logs,
                             config or SiriusConfig(), force, engine)
    report = progress or (lambda done, total: None)
    if executor == "dask":
        results = _run_dask(chunks, workers, scheduler, report, len(specs))
    elif executor == "process":
        results = _run_processes(chunks, workers, report, len(specs))
    else:
        raise BadInputError(f"unknown executor {executor!r} (known: process, dask)")
    return sorted(results, key=lambda r: r.index)


def _prepare(
    recordings: Sequence[str | Path], scenarios: Sequence[Scenario | str | Path] | None,
    controllers: Sequence[str], workers: int, seed: int, keep_logs: str | Path | None,
    config: SiriusConfig, force: bool, engine: Engine,
) -> tuple[list[TrialSpec], list[Chunk]]:
    if engine not in ENGINES:
        raise BadInputError(f"unknown engine {engine!r} (known: {', '.join(ENGINES)})")
    if workers < 1:
        raise BadInputError(f"--workers must be at least 1, not {workers}")
    for name in controllers:
        make_controller(name, config.gains)  # unknown names fail before any work
    if not recordings:
        raise BadInputError("no recordings given")
    sources = load_sources(recordings, config, force)
    log_dir = None
    if keep_logs is not None:
        try:
            Path(keep_logs).mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise BadInputError(f"{keep_logs}: cannot make the folder for run logs: "
                                f"{exc.strerror or exc}") from None
        log_dir = str(keep_logs)
    sweeps = [s if isinstance(s, Scenario) else load_scenario(s, seed=seed)
              for s in scenarios or ()] or [default_scenario(seed=seed)]
    specs = plan_specs(len(sources), sweeps, controllers)
    return specs, make_chunks(sources, specs, config, workers, log_dir, engine)


def _run_processes(chunks: Sequence[Chunk], workers: int, report: Progress,
                   total: int) -> list[TrialResult]:
    results: list[TrialResult] = []
    workers = pool_size(len(chunks), workers)
    if workers == 1:
        for chunk in chunks:
            results.extend(run_chunk(chunk))
            report(len(results), total)
        return results
    with ProcessPoolExecutor(max_workers=workers, mp_context=pool_context()) as pool:
        futures: list[Future[list[TrialResult]]] = [pool.submit(run_chunk, c) for c in chunks]
        for future in as_completed(futures):
            results.extend(future.result())
            report(len(results), total)
    return results


def pool_context() -> BaseContext:
    """How the worker processes start: forked from this process when it runs no other
    Python thread, else through a fork server.

    A forked worker has every module and the recordings already loaded, so it starts in
    milliseconds, where a fork server spends about half a second importing sirius before
    the first worker exists (``benchmarks/batch_speed.py``: 0.04 s against 0.5–0.6 s). Fork
    is safe only without other threads — one that holds a lock (a stream's, say) at the
    fork leaves it held in the child forever — so with any (a progress bar that refreshes
    itself, a caller's own) the workers come from a fork server, a process of one thread,
    preloaded with this module.
    """
    if "fork" in multiprocessing.get_all_start_methods() and threading.active_count() == 1:
        return multiprocessing.get_context("fork")
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["sirius_cli.batch"])
    return context


def _run_dask(chunks: Sequence[Chunk], workers: int, scheduler: str | None, report: Progress,
              total: int) -> list[TrialResult]:
    """The chunks on a Dask cluster: ``scheduler``'s, or a LocalCluster closed afterwards."""
    try:
        dd: Any = importlib.import_module("dask.distributed")  # the optional extra
    except ImportError:
        raise BadInputError(
            "--executor dask needs dask.distributed: pip install 'sirius[dask]'"
        ) from None
    results: list[TrialResult] = []
    with ExitStack() as stack:
        if scheduler is None:
            cluster = stack.enter_context(dd.LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=workers > 1,
                dashboard_address=None))
            client = stack.enter_context(dd.Client(cluster))
        else:
            client = stack.enter_context(_connect(dd.Client, scheduler))
        futures = [client.submit(run_chunk, chunk, pure=False) for chunk in chunks]
        for future in dd.as_completed(futures):
            results.extend(future.result())
            report(len(results), total)
    return results


def _connect(client: Any, scheduler: str) -> Any:
    try:
        return client(scheduler, timeout="10s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise BadInputError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None


# -- export and summary ----------------------------------------------------------------------------


def rows(results: Iterable[TrialResult]) -> list[dict[str, Any]]:
    """The results as flat dicts (:meth:`TrialResult.to_dict`)."""
    return [r.to_dict() for r in results]


def _columns(table: Sequence[Mapping[str, Any]]) -> list[str]:
    return list(dict.fromkeys(key for row in table for key in row))


def write_csv(results: Iterable[TrialResult], path: str | Path) -> Path:
    """Write the rows as CSV (one column per parameter and metric); returns the path."""
    table = rows(results)
    out = Path(path)
    stream = io.StringIO(newline="")
    writer = csv.DictWriter(stream, fieldnames=_columns(table), restval="")
    writer.writeheader()
    writer.writerows(table)
    write_text(out, stream.getvalue())  # atomic (sirius_cli.outputs)
    return out


def write_json(results: Iterable[TrialResult], path: str | Path) -> Path:
    """Write the rows as a JSON array (NaN as null); returns the path."""
    table = [{k: _json_value(v) for k, v in row.items()} for row in rows(results)]
    out = Path(path)
    write_text(out, json.dumps(table, indent=1) + "\n")  # atomic (sirius_cli.outputs)
    return out


def _json_value(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


SUMMARY_METRICS: tuple[tuple[str, str], ...] = (
    ("max_e_y", "max"), ("rms_e_y", "max"), ("max_e_phi", "max"), ("duration", "max"),
    ("jumps", "max"), ("mean_speed", "min"), ("end_distance_odometry", "max"),
    ("end_distance_true", "max"), ("max_deviation", "max"),
)
"""Metrics the summary shows, each with the direction that is worse."""


@dataclass(frozen=True)
class ControllerSummary:
    """Median and worst of each metric over one controller's trials."""

    controller: str
    trials: int
    completed: int
    median: dict[str, float]
    worst: dict[str, float]


def summarise(results: Iterable[TrialResult]) -> list[ControllerSummary]:
    """Per controller (in first-seen order): trials, completions, median and worst.

    ``refused`` rows (recordings that fail the check) are not trials of the controller and
    are left out.
    """
    groups: dict[str, list[TrialResult]] = {}
    for result in results:
        if result.outcome != REFUSED:
            groups.setdefault(result.controller, []).append(result)
    return [_summary(name, group) for name, group in groups.items()]


def _summary(name: str, group: Sequence[TrialResult]) -> ControllerSummary:
    median: dict[str, float] = {}
    worst: dict[str, float] = {}
    for metric, direction in SUMMARY_METRICS:
        values = [float(getattr(r, metric)) for r in group]
        finite = [v for v in values if math.isfinite(v)]
        median[metric] = statistics.median(finite) if finite else math.nan
        pick = max if direction == "max" else min
        worst[metric] = pick(finite) if finite else math.nan
    completed = sum(1 for r in group if r.outcome == COMPLETED)
    return ControllerSummary(name, len(group), completed, median, worst)
