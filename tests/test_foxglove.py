"""Foxglove-native channels: every message valid under Foxglove's published JSON Schemas."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import jsonschema
import msgspec
import numpy as np
import pytest
from mcap.reader import make_reader

from sirius_cli import foxglove
from sirius_cli.config import RobotGeometry
from sirius_cli.logs import read_recording, read_run_log, recording_geometry
from sirius_cli.path import build_path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "node_modules" / "@foxglove" / "schemas"


@pytest.fixture(scope="module")
def run_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("fox")
    for args in (["record", "-o", "drive.mcap", "--script", "corridor", "--duration", "4"],
                 ["replay", "drive.mcap"]):
        subprocess.run([sys.executable, "-m", "sirius_cli", *args], check=True,
                       capture_output=True, cwd=folder)
    return folder / "drive.run.mcap"


def _foxglove_messages(path: Path) -> dict[str, list[tuple[str, bytes, int, dict[str, Any]]]]:
    out: dict[str, list[tuple[str, bytes, int, dict[str, Any]]]] = defaultdict(list)
    with path.open("rb") as stream:
        for schema, channel, message in make_reader(stream).iter_messages():
            if schema is not None and schema.name.startswith("foxglove."):
                assert (schema.encoding, channel.message_encoding) == ("jsonschema", "json")
                out[channel.topic].append((schema.name, schema.data, message.log_time,
                                           json.loads(message.data)))
    return out


def test_the_shipped_schemas_are_the_published_ones() -> None:
    if not PACKAGE.is_dir():
        pytest.skip("npm test dependency @foxglove/schemas not installed (run `npm ci`)")
    dump = ("const s = require(process.argv[1]); const o = {};"
            "for (const k of Object.keys(s)) o[s[k].title] = s[k];"
            "process.stdout.write(JSON.stringify(o));")
    done = subprocess.run(["node", "-e", dump, str(PACKAGE / "dist" / "jsonschema")],
                          capture_output=True, text=True, check=True)
    published = json.loads(done.stdout)
    for name, schema in foxglove.schemas().items():
        assert published[name] == schema, name


@pytest.mark.slow
def test_every_message_is_valid_and_timed_by_its_timestamp(run_log: Path) -> None:
    messages = _foxglove_messages(run_log)
    assert set(messages) == {"/foxglove/path", "/foxglove/path/stops", "/foxglove/odom",
                             "/foxglove/desired", "/foxglove/truth", "/tf", "/foxglove/events"}
    for topic, items in messages.items():
        for name, data, log_time, message in items:
            schema = json.loads(data)
            assert schema == foxglove.schemas()[name]
            jsonschema.validate(message, schema, cls=jsonschema.Draft7Validator)
            stamp = message["timestamp"]
            assert log_time == stamp["sec"] * 10**9 + stamp["nsec"], topic


def test_the_poses_are_the_run_logs(run_log: Path) -> None:
    log = read_run_log(run_log)
    messages = _foxglove_messages(run_log)
    odom = [m for _, _, _, m in messages["/foxglove/odom"]]
    assert len(odom) == len(log.states)
    for state, message in zip(log.states, odom, strict=True):
        position, q = message["pose"]["position"], message["pose"]["orientation"]
        assert (position["x"], position["y"]) == pytest.approx((state.x, state.y))
        assert 2 * math.atan2(q["z"], q["w"]) == pytest.approx(
            math.remainder(state.phi, 2 * math.pi), abs=1e-9)
    frames = {(m["parent_frame_id"], m["child_frame_id"]) for _, _, _, m in messages["/tf"]}
    assert frames == {("odom", "base_link"), ("odom", "base_link_true")}
    levels = [m["level"] for _, _, _, m in messages["/foxglove/events"]]
    assert len(levels) == len(log.events)


def test_the_path_and_its_stops(run_log: Path) -> None:
    recording = read_recording(run_log.with_name("drive.mcap"))
    model = build_path(recording.samples, recording_geometry(recording, RobotGeometry()))
    messages = _foxglove_messages(run_log)
    ((_, _, _, path),) = messages["/foxglove/path"]
    ((_, _, _, stops),) = messages["/foxglove/path/stops"]
    first, last = path["poses"][0]["position"], path["poses"][-1]["position"]
    assert (first["x"], first["y"]) == pytest.approx(model.start_pose[:2])
    assert (last["x"], last["y"]) == pytest.approx(model.end_pose[:2])
    assert len(stops["poses"]) == len(model.pieces) + 1
    steps = [math.dist((a["position"]["x"], a["position"]["y"]),
                       (b["position"]["x"], b["position"]["y"]))
             for a, b in zip(path["poses"], path["poses"][1:], strict=False)]
    assert max(steps) <= 1.5 * foxglove.PATH_STEP_M


def test_an_invalid_message_is_caught() -> None:
    bad = foxglove.log(1, "abort", "x")
    bad["level"] = 9  # not a foxglove.LogLevel
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, foxglove.schemas()[foxglove.LOG])


def test_the_shipped_layout_names_what_a_run_log_has(run_log: Path) -> None:
    layout = json.loads((ROOT / "docs" / "foxglove" / "sirius-run.json").read_text())
    with run_log.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    topics = {c.topic for c in summary.channels.values()}
    panels = layout["configById"]
    three_d = panels["3D!sirius"]
    assert set(three_d["topics"]) <= topics
    assert three_d["followTf"] == foxglove.BASE_LINK
    state_fields = set(read_run_log(run_log).states[0].__slots__)  # type: ignore[attr-defined]
    for panel in (panels["Plot!errors"], panels["Plot!kmov"]):
        for item in panel["paths"]:
            topic, _, name = item["value"].rpartition(".")
            assert topic in topics and name in state_fields, item["value"]
    assert panels["RosOut!events"]["topicToRender"] in topics
    panel_ids = json.dumps(layout["layout"])
    assert all(pid in panel_ids for pid in panels)


def test_a_long_path_encodes_as_its_poses_one_by_one() -> None:
    """poses_in_frame's structs and one-pass quaternions give the JSON of pose()'s dicts."""
    rng = np.random.default_rng(11)
    for n in (0, 1, 3, 20_000):
        poses = [tuple(p) for p in (rng.uniform(-400.0, 400.0, (n, 3))).tolist()]
        fast = foxglove.poses_in_frame(123_456_789_012, poses)
        slow = {"timestamp": foxglove.timestamp(123_456_789_012), "frame_id": foxglove.ODOM,
                "poses": [foxglove.pose(*p) for p in poses]}
        assert msgspec.json.encode(fast) == msgspec.json.encode(slow)
