"""``sirius export --to ros2``: bags read back with an independent ROS 2 reader (rosbags),
decoded with rosbags' own ROS 2 Humble type definitions, not ours."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from numpy.testing import assert_allclose
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from sirius_cli import foxglove, ros2
from sirius_cli.config import RobotGeometry
from sirius_cli.logs import read_recording, read_run_log, recording_geometry
from sirius_cli.path import build_path
from tests.conftest import sirius

TYPESTORE = get_typestore(Stores.ROS2_HUMBLE)


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    from sirius_cli.cli import run  # noqa: PLC0415

    folder = tmp_path_factory.mktemp("ros2")
    rec, log = folder / "drive.mcap", folder / "drive.run.mcap"
    assert run(["record", "--script", "bathroom", "--duration", "6", "-o", str(rec)]) == 0
    assert run(["replay", str(rec), "-o", str(log)]) == 0
    out = {"recording": rec, "run log": log}
    for name, source in list(out.items()):
        bag = folder / f"{source.stem}.ros2.mcap"
        assert run(["export", str(source), "--to", "ros2", "-o", str(bag)]) == 0
        out[f"{name} bag"] = bag
    return out


def read_bag(path: Path) -> dict[str, list[tuple[str, int, object]]]:
    out: dict[str, list[tuple[str, int, object]]] = {}
    with AnyReader([path], default_typestore=TYPESTORE) as reader:
        for conn, t, raw in reader.messages():
            msg = TYPESTORE.deserialize_cdr(raw, conn.msgtype)
            out.setdefault(conn.topic, []).append((conn.msgtype, t, msg))
    return out


def xyphi(pose: object) -> tuple[float, float, float]:
    p, q = pose.position, pose.orientation  # type: ignore[attr-defined]
    assert (p.z, q.x, q.y) == (0.0, 0.0, 0.0)
    assert_allclose(q.z**2 + q.w**2, 1.0, rtol=1e-12)
    return p.x, p.y, 2 * math.atan2(q.z, q.w)


def ns(sec_nsec: object) -> int:
    return sec_nsec.sec * 1_000_000_000 + sec_nsec.nanosec  # type: ignore[attr-defined]


@pytest.mark.parametrize("name", [ros2.PATH, ros2.POSE_STAMPED, ros2.TF_MESSAGE,
                                  ros2.DIAGNOSTIC_ARRAY])
def test_definitions_are_the_ros2_ones(name: str) -> None:
    theirs, _ = TYPESTORE.generate_msgdef(name, ros_version=2)
    assert ros2.msgdef(name).strip() == theirs.strip()


def test_the_bags_are_ros2_profile_cdr(files: dict[str, Path]) -> None:
    for key in ("recording bag", "run log bag"):
        with files[key].open("rb") as stream:
            reader = make_reader(stream)
            assert reader.get_header().profile == "ros2"
            summary = reader.get_summary()
            assert summary is not None
            assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
            assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}


@pytest.mark.slow
def test_a_recording_round_trips(files: dict[str, Path]) -> None:
    rec = read_recording(files["recording"])
    bag = read_bag(files["recording bag"])
    assert set(bag) == {"/sirius/path", "/sirius/odom", "/tf"}
    start = rec.meta["start_time_ns"]
    [(kind, t, path)] = bag["/sirius/path"]
    model = build_path(rec.samples, recording_geometry(rec, RobotGeometry()))
    assert kind == ros2.PATH and t == start and path.header.frame_id == "odom"
    want = np.array(foxglove.path_poses(model))
    got = np.array([xyphi(p.pose) for p in path.poses])
    assert got.shape == want.shape
    assert_allclose(got[:, :2], want[:, :2], atol=1e-12)
    odom = bag["/sirius/odom"]
    assert len(odom) == len(rec.samples) == len(bag["/tf"])
    assert {k for k, _, _ in odom} == {ros2.POSE_STAMPED}
    assert [t for _, t, _ in odom] == [start + round(s.t * 1e9) for s in rec.samples]
    assert [ns(m.header.stamp) for _, _, m in odom] == [t for _, t, _ in odom]
    end = xyphi(odom[-1][2].pose)
    assert_allclose(end[:2], model.end_pose[:2], atol=1e-9)  # odometry ends where the path does
    tf = bag["/tf"][-1][2].transforms[0]
    assert (tf.header.frame_id, tf.child_frame_id) == ("odom", "base_link")
    assert_allclose((tf.transform.translation.x, tf.transform.translation.y), end[:2])


@pytest.mark.slow
def test_a_run_log_round_trips(files: dict[str, Path]) -> None:
    log = read_run_log(files["run log"])
    bag = read_bag(files["run log bag"])
    assert set(bag) == {"/sirius/path", "/sirius/odom", "/sirius/desired", "/sirius/errors",
                        "/sirius/truth", "/tf"}
    start = log.meta["start_time_ns"]
    types = {topic: {k for k, _, _ in items} for topic, items in bag.items()}
    assert types == {"/sirius/path": {ros2.PATH}, "/sirius/odom": {ros2.POSE_STAMPED},
                     "/sirius/desired": {ros2.POSE_STAMPED}, "/sirius/truth": {ros2.POSE_STAMPED},
                     "/sirius/errors": {ros2.DIAGNOSTIC_ARRAY}, "/tf": {ros2.TF_MESSAGE}}
    odom = [xyphi(m.pose) for _, _, m in bag["/sirius/odom"]]
    assert_allclose(odom, [(s.x, s.y, math.remainder(s.phi, math.tau)) for s in log.states],
                    atol=1e-12)
    assert [t for _, t, _ in bag["/sirius/odom"]] == [start + round(s.t * 1e9)
                                                     for s in log.states]
    for (_, _, diag), state in zip(bag["/sirius/errors"], log.states, strict=True):
        [status] = diag.status
        values = {kv.key: float(kv.value) for kv in status.values}
        assert values == {k: getattr(state, k) for k in ros2.ERROR_KEYS}  # exact
    truth = [xyphi(m.pose) for _, _, m in bag["/sirius/truth"]]
    assert len(truth) == len(log.truth) > 0
    assert_allclose(np.array(truth)[:, :2], [(p.x, p.y) for p in log.truth], atol=1e-12)
    children = {m.transforms[0].child_frame_id for _, _, m in bag["/tf"]}
    assert children == {"base_link", "base_link_true"}
    times = [t for _, t, _ in sorted((t, i, k) for i, (k, t, _) in
                                     enumerate(bag["/tf"]))]
    assert times == sorted(times)
    path = bag["/sirius/path"][0][2]
    assert len(path.poses) > 100  # the source recording's path, found beside the run log


def test_an_output_never_overwrites_the_input(files: dict[str, Path],
                                               capsys: pytest.CaptureFixture[str]) -> None:
    source = files["recording"]
    before = source.read_bytes()
    code, _, err = sirius(["export", str(source), "-o", str(source)], capsys)
    assert code == 2 and "is the input" in err and len(err.strip().splitlines()) == 1
    assert source.read_bytes() == before


def test_a_failed_export_leaves_no_output(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file at all")
    out = tmp_path / "out.mcap"
    out.write_bytes(b"an older bag")
    code, _, err = sirius(["export", str(bad), "-o", str(out)], capsys)
    assert code == 2 and "bad.mcap" in err
    assert out.read_bytes() == b"an older bag"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.mcap", "out.mcap"]
    code, _, err = sirius(["export", str(bad), "--to", "ros1", "-o", str(out)], capsys)
    assert code == 2 and "--to 'ros1'" in err


def test_the_output_appears_only_when_complete(files: dict[str, Path], tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    seen: list[list[str]] = []
    real = ros2.write_bag

    def spy(target: Path, messages: object) -> dict[str, int]:
        counts = real(target, messages)  # type: ignore[arg-type]
        seen.append(sorted(p.name for p in tmp_path.iterdir()))
        return counts

    monkeypatch.setattr(ros2, "write_bag", spy)
    out = tmp_path / "bag.mcap"
    code, _, err = sirius(["export", str(files["recording"]), "-o", str(out)], capsys)
    assert code == 0, err
    assert len(seen) == 1 and "bag.mcap" not in seen[0]  # written under another name first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag.mcap"]
