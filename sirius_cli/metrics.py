"""What a replay measured: errors, the end at rest, and the deviation from the path.

One formula (:func:`metrics_of`) over the :class:`Sums` of a trial's logged steps, whether
the per-trial loop takes them from a run log's records (:func:`trial_metrics`) or the
lock-step engine accumulates them step by step (:mod:`sirius_cli.fleet`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from sirius_cli.logs import RunLog
from sirius_cli.path import PathModel
from sirius_cli.records import Event, ReplayState, TruthPose

FloatArray = NDArray[np.float64]
Pose = tuple[float, float, float]

NO_TRUE_PATH = "path model (the recording carries no true path)"


@dataclass(frozen=True)
class Sums:
    """What a trial's metrics are made of: counts, sums and extremes over its logged steps.

    The per-trial loop takes them from the run log's records
    (:func:`sirius_cli.metrics.trial_metrics`), the lock-step engine accumulates them step by
    step; :func:`sirius_cli.metrics.metrics_of` turns either into the metrics. ``states``:
    finite logged steps; ``duration``: the last one's t, s; ``sum_e_y2``: Σ e_y², m²;
    ``travelled``: odometry path length, m; positions in m, angles in rad.
    """

    jumps: int = 0
    states: int = 0
    duration: float = 0.0
    sum_e_y2: float = 0.0
    max_e_y: float = 0.0
    max_e_phi: float = 0.0
    travelled: float = 0.0
    last_odometry: tuple[float, float] = (math.nan, math.nan)
    last_truth: tuple[float, float] = (math.nan, math.nan)
    max_deviation: float = math.nan


# -- metrics ---------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class PathReference:
    """The recorded path as a dense polyline, for the true pose's deviation from it, m."""

    start: Pose
    points: FloatArray
    label: str = NO_TRUE_PATH

    @classmethod
    def from_model(cls, model: PathModel, per_sample: int = 4) -> PathReference:
        """The path model's positions, ``per_sample`` points per sample interval."""
        xy = [np.column_stack(piece.dense(per_sample)[1][:2]) for piece in model.pieces]
        return cls(model.start_pose, np.concatenate(xy))

    @cached_property
    def _tree(self) -> Any:
        return cKDTree(self.points)

    def distances(self, xy: FloatArray) -> FloatArray:
        """Distance of each point (rows of ``xy``) from the polyline, m."""
        if len(xy) == 0:
            return np.zeros(0)
        nearest = np.asarray(self._tree.query(xy)[1], dtype=np.intp)
        best: FloatArray = np.full(len(xy), np.inf)
        last = len(self.points) - 1
        for shift in (-1, 0):
            a = np.clip(nearest + shift, 0, max(last - 1, 0))
            b = np.minimum(a + 1, last)
            best = np.minimum(best, _segment_distance(xy, self.points[a], self.points[b]))
        return best


def _segment_distance(p: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
    """Distance of points p from segments a–b (row-wise), m."""
    ab = b - a
    length2 = np.einsum("ij,ij->i", ab, ab)
    u = np.einsum("ij,ij->i", p - a, ab) / np.where(length2 > 0.0, length2, 1.0)
    gap = p - (a + np.clip(u, 0.0, 1.0)[:, None] * ab)
    distance: FloatArray = np.hypot(gap[:, 0], gap[:, 1])
    return distance


@dataclass(frozen=True)
class TrialMetrics:
    """What one trial measured (SI units, radians); NaN where there was no control step.

    ``mean_speed``: odometry distance over ``duration``. ``end_distance_odometry``: the
    odometry pose's distance from the recording's start at the last control step;
    ``end_distance_true``: the true pose's where the chair came to rest (the loop waits for
    the wheels to stand still after the end), m.
    ``max_deviation``: largest distance of the true position from ``deviation_reference``.
    """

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


def trial_metrics(
    outcome: str,
    reason: str,
    states: Sequence[ReplayState],
    events: Sequence[Event],
    truth: Sequence[TruthPose],
    reference: PathReference,
) -> TrialMetrics:
    """The metrics of a trial from its states, events and true poses (a run log's content)."""
    jumps = sum(1 for e in events if e.kind == "jump")
    if not states:
        return metrics_of(outcome, reason, Sums(jumps=jumps), reference)
    e_y = np.array([s.e_y for s in states])
    odo = np.array([(s.x, s.y) for s in states])
    true_xy = np.array([(p.x, p.y) for p in truth]).reshape(-1, 2)
    deviation = reference.distances(true_xy)
    sums = Sums(
        jumps=jumps, states=len(states), duration=states[-1].t,
        sum_e_y2=float(np.sum(e_y * e_y)), max_e_y=float(np.max(np.abs(e_y))),
        max_e_phi=max(abs(s.e_phi) for s in states),
        travelled=float(np.sum(np.hypot(*np.diff(odo, axis=0).T))),
        last_odometry=(float(odo[-1, 0]), float(odo[-1, 1])),
        last_truth=((float(true_xy[-1, 0]), float(true_xy[-1, 1])) if len(true_xy)
                    else (math.nan, math.nan)),
        max_deviation=float(np.max(deviation)) if len(deviation) else math.nan,
    )
    return metrics_of(outcome, reason, sums, reference)


def metrics_of(outcome: str, reason: str, sums: Sums, reference: PathReference) -> TrialMetrics:
    """The metrics of a trial (NaN where there was no logged step)."""
    if sums.states == 0:
        nan = math.nan
        return TrialMetrics(outcome, reason, 0, 0.0, sums.jumps, nan, nan, nan, nan, nan, nan,
                            nan, reference.label)
    x0, y0, _ = reference.start
    return TrialMetrics(
        outcome, reason, sums.states, sums.duration, sums.jumps,
        max_e_y=sums.max_e_y,
        rms_e_y=math.sqrt(sums.sum_e_y2 / sums.states),
        max_e_phi=sums.max_e_phi,
        mean_speed=sums.travelled / sums.duration if sums.duration > 0.0 else 0.0,
        end_distance_odometry=math.hypot(sums.last_odometry[0] - x0, sums.last_odometry[1] - y0),
        end_distance_true=math.hypot(sums.last_truth[0] - x0, sums.last_truth[1] - y0),
        max_deviation=sums.max_deviation,
        deviation_reference=reference.label,
    )


def run_log_metrics(log: RunLog, model: PathModel) -> TrialMetrics:
    """:func:`trial_metrics` of a run log written by ``sirius replay`` (or ``--keep-logs``)."""
    return trial_metrics(str(log.meta["outcome"]), str(log.meta["reason"]), log.states,
                         log.events, log.truth, PathReference.from_model(model))


