"""ROS 2 messages of a recording or a run log, for ``sirius export --to ros2``.

A ROS 2 MCAP bag (profile ``ros2``, CDR encoded by ``mcap-ros2-support``) that ``ros2 bag
play``, RViz, Foxglove and PlotJuggler open:

- ``/sirius/path`` (``nav_msgs/msg/Path``, frame ``odom``): the recorded path, once at the
  start (poses about 2 cm apart along each piece); for a run log whose source recording is
  not found, its desired poses q_des;
- ``/sirius/odom`` (``geometry_msgs/msg/PoseStamped``): the odometry pose at each sample of a
  recording, at each control step of a run log; ``/tf`` (``tf2_msgs/msg/TFMessage``) the
  same as ``odom`` → ``base_link``;
- run logs also: ``/sirius/desired`` (PoseStamped, q_des), ``/sirius/truth`` (PoseStamped,
  the simulated chair's true pose, with ``odom`` → ``base_link_true`` on ``/tf``) where the
  file has ``/sim/truth``, and ``/sirius/errors`` (``diagnostic_msgs/msg/DiagnosticArray``):
  e_x, e_y (m), e_phi (rad), K_mov (m/s) and d_q (m) of each step as key/value pairs.

Times: every message is stamped and logged at ``start_time_ns`` + t, the file's one clock.
Poses are planar (z = 0, the heading a rotation about z). The message definitions below are
those of ROS 2 Humble in the concatenated form rosbag2 stores (``tests/test_ros2.py`` checks
them against an independent reader's own). Message builders are pure; :func:`write_bag` is
the only function with I/O.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from sirius_cli import foxglove
from sirius_cli.clock import NS_PER_S
from sirius_cli.records import EncoderSample, ReplayState, TruthPose

Pose = tuple[float, float, float]
Message = dict[str, Any]

ODOM: Final = foxglove.ODOM
BASE_LINK: Final = foxglove.BASE_LINK
BASE_LINK_TRUE: Final = foxglove.BASE_LINK_TRUE
PATH: Final = "nav_msgs/msg/Path"
POSE_STAMPED: Final = "geometry_msgs/msg/PoseStamped"
TF_MESSAGE: Final = "tf2_msgs/msg/TFMessage"
DIAGNOSTIC_ARRAY: Final = "diagnostic_msgs/msg/DiagnosticArray"
DIAGNOSTIC_OK: Final = 0
ERROR_KEYS: Final = ("e_x", "e_y", "e_phi", "k_mov", "d_q")
"""The :class:`ReplayState` fields sent on ``/sirius/errors``."""

_FIELDS: Final = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Quaternion": "float64 x\nfloat64 y\nfloat64 z\nfloat64 w",
    "geometry_msgs/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation",
    "geometry_msgs/PoseStamped": "std_msgs/Header header\ngeometry_msgs/Pose pose",
    "geometry_msgs/Transform": "geometry_msgs/Vector3 translation\n"
                               "geometry_msgs/Quaternion rotation",
    "geometry_msgs/TransformStamped": "std_msgs/Header header\nstring child_frame_id\n"
                                      "geometry_msgs/Transform transform",
    "nav_msgs/Path": "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses",
    "tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms",
    "diagnostic_msgs/KeyValue": "string key\nstring value",
    "diagnostic_msgs/DiagnosticStatus": "byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\n"
                                        "byte level\nstring name\nstring message\n"
                                        "string hardware_id\n"
                                        "diagnostic_msgs/KeyValue[] values",
    "diagnostic_msgs/DiagnosticArray": "std_msgs/Header header\n"
                                       "diagnostic_msgs/DiagnosticStatus[] status",
}
_SEPARATOR: Final = "=" * 80


def _short(name: str) -> str:
    """``nav_msgs/msg/Path`` → ``nav_msgs/Path`` (the form message definitions use)."""
    package, _, base = name.rpartition("/")
    return f"{package.split('/')[0]}/{base}"


def _uses(short: str) -> Iterator[str]:
    for line in _FIELDS[short].splitlines():
        kind = line.split()[0].removesuffix("[]")
        if "/" in kind:
            yield kind


def msgdef(name: str) -> str:
    """The message definition of ``name`` with its dependencies, as rosbag2 stores it."""
    top = _short(name)
    seen: list[str] = []

    def visit(short: str) -> None:
        for used in _uses(short):
            if used not in seen:
                seen.append(used)
                visit(used)

    visit(top)
    parts = [_FIELDS[top], *(f"{_SEPARATOR}\nMSG: {s}\n{_FIELDS[s]}" for s in seen)]
    return "\n".join(parts) + "\n"


# --------------------------------------------------------------------------- messages


def stamp(ns: int) -> Message:
    """``builtin_interfaces/Time`` of a time in ns since the Unix epoch."""
    sec, nanosec = divmod(ns, NS_PER_S)
    return {"sec": sec, "nanosec": nanosec}


def header(ns: int, frame: str = ODOM) -> Message:
    """``std_msgs/Header``."""
    return {"stamp": stamp(ns), "frame_id": frame}


def pose_stamped(ns: int, xyphi: Pose, frame: str = ODOM) -> Message:
    """``geometry_msgs/PoseStamped`` of a planar pose (heading φ about z)."""
    return {"header": header(ns, frame), "pose": foxglove.pose(*xyphi)}


def path(ns: int, poses: Iterable[Pose], frame: str = ODOM) -> Message:
    """``nav_msgs/Path`` through the poses, each stamped ``ns``."""
    return {"header": header(ns, frame), "poses": [pose_stamped(ns, p, frame) for p in poses]}


def tf(ns: int, xyphi: Pose, child: str = BASE_LINK, parent: str = ODOM) -> Message:
    """``tf2_msgs/TFMessage`` with one transform placing ``child`` at the pose in ``parent``."""
    placed = foxglove.pose(*xyphi)
    return {"transforms": [{"header": header(ns, parent), "child_frame_id": child,
                            "transform": {"translation": placed["position"],
                                          "rotation": placed["orientation"]}}]}


def errors(ns: int, state: ReplayState) -> Message:
    """``diagnostic_msgs/DiagnosticArray`` of a control step's errors (paper eq. 2), K_mov
    and d_q (eq. 6), as key/value strings (``repr`` of the float: exact)."""
    values = [{"key": key, "value": repr(float(getattr(state, key)))} for key in ERROR_KEYS]
    status = {"level": DIAGNOSTIC_OK, "name": "sirius/path_follower",
              "message": f"piece {state.piece}", "hardware_id": "sirius", "values": values}
    return {"header": header(ns), "status": [status]}


@dataclass(frozen=True)
class BagMessage:
    """One message of the bag: topic, ROS 2 type name, content, log time (ns)."""

    topic: str
    type_name: str
    message: Message
    ns: int


def _ns(start_ns: int, t: float) -> int:
    return start_ns + round(t * NS_PER_S)


def _poses(topic: str, ns: int, xyphi: Pose, child: str) -> Iterator[BagMessage]:
    yield BagMessage(topic, POSE_STAMPED, pose_stamped(ns, xyphi), ns)
    yield BagMessage("/tf", TF_MESSAGE, tf(ns, xyphi, child), ns)


def recording_messages(start_ns: int, samples: Sequence[EncoderSample],
                       odometry: Sequence[Pose], path_poses: Sequence[Pose],
                       ) -> Iterator[BagMessage]:
    """A recording's messages in time order: the path, then the odometry at each sample."""
    yield BagMessage("/sirius/path", PATH, path(start_ns, path_poses), start_ns)
    for sample, xyphi in zip(samples, odometry, strict=True):
        yield from _poses("/sirius/odom", _ns(start_ns, sample.t), xyphi, BASE_LINK)


def run_log_messages(start_ns: int, states: Sequence[ReplayState],
                     truth: Sequence[TruthPose], path_poses: Sequence[Pose] | None,
                     ) -> Iterator[BagMessage]:
    """A run log's messages in time order; the path is q_des when ``path_poses`` is None."""
    if path_poses is None:
        path_poses = [(s.x_des, s.y_des, s.phi_des) for s in reversed(states)]
    yield BagMessage("/sirius/path", PATH, path(start_ns, path_poses), start_ns)
    steps = iter(states)
    poses = iter(truth)
    state, pose = next(steps, None), next(poses, None)
    while state is not None or pose is not None:
        if pose is None or (state is not None and state.t <= pose.t):
            assert state is not None
            ns = _ns(start_ns, state.t)
            yield from _poses("/sirius/odom", ns, (state.x, state.y, state.phi), BASE_LINK)
            yield BagMessage("/sirius/desired", POSE_STAMPED,
                             pose_stamped(ns, (state.x_des, state.y_des, state.phi_des)), ns)
            yield BagMessage("/sirius/errors", DIAGNOSTIC_ARRAY, errors(ns, state), ns)
            state = next(steps, None)
        else:
            yield from _poses("/sirius/truth", _ns(start_ns, pose.t),
                              (pose.x, pose.y, pose.phi), BASE_LINK_TRUE)
            pose = next(poses, None)


# --------------------------------------------------------------------------- writing


def write_bag(target: Path, messages: Iterable[BagMessage]) -> dict[str, int]:
    """Write the messages as a ROS 2 MCAP bag to ``target`` (created); count by topic.

    Raises
    ------
    OSError
        The file cannot be written (the caller names it).
    """
    from mcap_ros2.writer import Writer  # noqa: PLC0415  (only when exporting)

    counts: dict[str, int] = {}
    with target.open("wb") as stream:
        writer = Writer(stream)
        schemas: dict[str, Any] = {}
        for item in messages:
            schema = schemas.get(item.type_name)
            if schema is None:
                schema = schemas[item.type_name] = writer.register_msgdef(
                    item.type_name, msgdef(item.type_name))
            writer.write_message(item.topic, schema, item.message, log_time=item.ns,
                                 publish_time=item.ns, sequence=counts.get(item.topic, 0))
            counts[item.topic] = counts.get(item.topic, 0) + 1
        writer.finish()  # type: ignore[no-untyped-call]
    return counts

