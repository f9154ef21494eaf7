"""Messages in Foxglove's own schemas (JSON encoding), so Foxglove's 3D panel shows a file.

Run logs carry, beside their ``sirius.*`` channels:

- ``/foxglove/path`` (``foxglove.PosesInFrame``, frame ``odom``): the recorded path, once,
  and ``/foxglove/path/stops`` the poses where it stops (piece ends: the fixed points);
- ``/foxglove/odom`` (``foxglove.PoseInFrame``): the odometry pose at each control step, and
  ``/foxglove/desired`` the projected path pose q_des;
- ``/tf`` (``foxglove.FrameTransform``): ``odom`` → ``base_link`` (odometry) and, on the
  simulated chair, ``odom`` → ``base_link_true`` with ``/foxglove/truth`` its pose;
- ``/foxglove/events`` (``foxglove.Log``): the replay's events.

The schema documents registered with these channels are Foxglove's published JSON Schemas,
copied unchanged from the npm package ``@foxglove/schemas`` (``foxglove_schemas.json``
beside this module; ``tests/test_foxglove.py`` checks it against the package and validates
every message against it). Poses are planar: z = 0, the heading a rotation about z.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from functools import cache
from importlib import resources
from typing import TYPE_CHECKING, Any, Final

import msgspec
import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from sirius_cli.path import PathModel

Pose = tuple[float, float, float]
FloatArray = NDArray[np.float64]
Message = dict[str, Any]

ODOM: Final = "odom"
BASE_LINK: Final = "base_link"
BASE_LINK_TRUE: Final = "base_link_true"
POSE_IN_FRAME: Final = "foxglove.PoseInFrame"
POSES_IN_FRAME: Final = "foxglove.PosesInFrame"
FRAME_TRANSFORM: Final = "foxglove.FrameTransform"
LOG: Final = "foxglove.Log"
LOG_INFO: Final = 2
LOG_WARNING: Final = 3
LOG_ERROR: Final = 4
_EVENT_LEVELS: Final = {"abort": LOG_ERROR, "jump": LOG_WARNING}
PATH_STEP_M: Final = 0.02
"""Spacing of the path's poses along each piece, m (or rad of turn on the spot)."""
_FINE: Final = 4  # points per sample interval of the grid the spacing is measured on


@cache
def schemas() -> Mapping[str, Mapping[str, Any]]:
    """Foxglove's JSON Schemas by name (``foxglove.PoseInFrame``, …), as published."""
    text = resources.files("sirius_cli").joinpath("foxglove_schemas.json").read_text()
    loaded: dict[str, Mapping[str, Any]] = json.loads(text)
    return loaded


def schema_data(name: str) -> bytes:
    """The schema document to register for a channel of schema ``name``."""
    return json.dumps(schemas()[name]).encode()


def timestamp(ns: int) -> dict[str, int]:
    """Foxglove's time: whole seconds and nanoseconds since the Unix epoch."""
    sec, nsec = divmod(ns, 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def pose(x: float, y: float, phi: float) -> Message:
    """A planar pose as ``foxglove.Pose``: z = 0, heading φ a rotation about z (quaternion)."""
    return {"position": {"x": x, "y": y, "z": 0.0},
            "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(phi / 2), "w": math.cos(phi / 2)}}


def pose_in_frame(ns: int, xyphi: Pose, frame: str = ODOM) -> Message:
    """``foxglove.PoseInFrame`` of a planar pose."""
    return {"timestamp": timestamp(ns), "frame_id": frame, "pose": pose(*xyphi)}


class _Vector3(msgspec.Struct, gc=False):
    """``foxglove.Vector3`` (a position), encoded as :func:`pose` writes it."""

    x: float
    y: float
    z: float


class _Quaternion(msgspec.Struct, gc=False):
    """``foxglove.Quaternion``, encoded as :func:`pose` writes it."""

    x: float
    y: float
    z: float
    w: float


class _Pose(msgspec.Struct, gc=False):
    """``foxglove.Pose``: the JSON of :func:`pose`, field for field and byte for byte. A path
    has tens of thousands of poses; these objects cost a third of the dicts (no cyclic GC)."""

    position: _Vector3
    orientation: _Quaternion


def poses_in_frame(ns: int, poses: Iterable[Pose] | FloatArray, frame: str = ODOM) -> Message:
    """``foxglove.PosesInFrame``: a path or a set of marked poses.

    Each pose encodes (``msgspec.json``) exactly as :func:`pose`'s dict; the quaternions of
    all of them come from one complex exponential, cos(φ/2) + i sin(φ/2), the values
    ``math.cos`` and ``math.sin`` give (tests compare).
    """
    listed = poses if isinstance(poses, np.ndarray) else list(poses)
    x, y, phi = np.asarray(listed, dtype=np.float64).reshape(-1, 3).T
    turn = np.exp(0.5j * phi)
    return {"timestamp": timestamp(ns), "frame_id": frame, "poses": [
        _Pose(_Vector3(px, py, 0.0), _Quaternion(0.0, 0.0, qz, qw))
        for px, py, qz, qw in zip(x.tolist(), y.tolist(), turn.imag.tolist(),
                                  turn.real.tolist(), strict=True)]}


def frame_transform(ns: int, xyphi: Pose, child: str = BASE_LINK,
                    parent: str = ODOM) -> Message:
    """``foxglove.FrameTransform`` placing ``child`` at the planar pose in ``parent``."""
    placed = pose(*xyphi)
    return {"timestamp": timestamp(ns), "parent_frame_id": parent, "child_frame_id": child,
            "translation": placed["position"], "rotation": placed["orientation"]}


def log(ns: int, kind: str, detail: str, name: str = "sirius.replay") -> Message:
    """``foxglove.Log`` of a replay event: an abort is an error, a jump a warning."""
    text = f"{kind}: {detail}" if detail else kind
    return {"timestamp": timestamp(ns), "level": _EVENT_LEVELS.get(kind, LOG_INFO),
            "message": text, "name": name, "file": "", "line": 0}


def path_poses(model: PathModel, step: float = PATH_STEP_M) -> list[Pose]:
    """The path's poses in driving order, about ``step`` apart along each piece."""
    x, y, phi = path_pose_array(model, step).T
    return list(zip(x.tolist(), y.tolist(), phi.tolist(), strict=True))


def path_pose_array(model: PathModel, step: float = PATH_STEP_M) -> FloatArray:
    """:func:`path_poses` as an array of rows (X m, Y m, φ rad), for
    :func:`poses_in_frame` (no tuple a pose)."""
    rows: list[FloatArray] = []
    for piece in model.pieces:
        r = np.linspace(0.0, piece.r_max, _FINE * max(piece.n_samples, 2))
        x, y, phi = piece.poses(r)
        moves = np.maximum(np.hypot(np.diff(x), np.diff(y)), np.abs(np.diff(phi)))
        arc = np.concatenate(([0.0], np.cumsum(moves)))  # m along the path, rad turning on it
        # about ``step`` apart, but never more poses per piece than its fine grid has
        # (a path of a wild capture can be kilometres long: its poses must not be millions)
        count = max(2, min(math.ceil(arc[-1] / step) + 1, len(r)))
        at = np.interp(np.linspace(0.0, arc[-1], count), arc, r) if arc[-1] > 0.0 else (
            np.array([0.0, piece.r_max]))
        at[0], at[-1] = 0.0, piece.r_max
        rows.append(np.column_stack(piece.poses(at)))
    return np.concatenate(rows) if rows else np.empty((0, 3))


def stop_poses(model: PathModel) -> list[Pose]:
    """Where the path stops: the start, and the end of every piece (the fixed points)."""
    return [model.start_pose, *(piece.end_pose for piece in model.pieces)]
