"""MCAP recordings, run logs and truth files (docs/design.md §10, issue 2): round trips, the
official reader, every bad-file case and recovery of a writer killed with SIGKILL."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import threading
import time
import zlib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import can
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.decoder import DecoderFactory
from mcap.reader import make_reader
from mcap.records import Schema
from mcap.writer import CompressionType, Writer

from sirius_cli import __version__, mcapfile
from sirius_cli.config import RobotGeometry
from sirius_cli.errors import BadInputError, FileFormatError
from sirius_cli.logs import (
    CAN_RAW,
    ENCODERS,
    EVENTS,
    STATES,
    TRUTH,
    RawFrameReader,
    RecordingWriter,
    RunLogWriter,
    TruthWriter,
    frame_from_json,
    frame_to_json,
    read_recording,
    read_run_log,
    read_truth,
)
from sirius_cli.records import EVENT_KINDS, EncoderSample, Event, ReplayState, TruthPose
from sirius_cli.samples import (
    BLOCK_MEDIA_TYPE,
    BLOCK_NAME,
    SampleColumns,
    decode_block,
    encode_block,
)

FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
START_NS = 1_700_000_000_000_000_000
META = {"geometry": {"wheel_radius": 0.165, "half_track": 0.28}, "bus": "virtual"}

finite = st.floats(allow_nan=False, allow_infinity=False)
big_counts = st.integers(-(2**63), 2**63 - 1)  # unwrapped: far beyond int32, all of int64
samples_st = st.lists(st.builds(EncoderSample, finite, big_counts, big_counts, st.booleans()))
states_st = st.builds(
    ReplayState,
    **{
        f.name: st.integers(0, 2**40) if f.name == "piece" else finite
        for f in dataclasses.fields(ReplayState)
    },
)
events_st = st.builds(Event, finite, st.sampled_from(EVENT_KINDS), st.text())
truth_st = st.builds(TruthPose, finite, finite, finite, finite)
json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | finite | st.text(),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(), inner, max_size=4),
    max_leaves=12,
)


@pytest.fixture(scope="module")
def scratch(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A directory Hypothesis examples may overwrite files in (function fixtures can't)."""
    return tmp_path_factory.mktemp("logs")


def record(path: Path, samples: Sequence[EncoderSample], **kw: Any) -> Path:
    with RecordingWriter(path, kw.pop("meta", META), start_time_ns=START_NS, **kw) as writer:
        for sample in samples:
            writer.add(sample)
    return path


def ramp(n: int) -> list[EncoderSample]:
    """n distinct samples: sample k at t = k ms with counts k, −3k, a stop every 100."""
    return [EncoderSample(k * 1e-3, k, -3 * k, k % 100 == 99) for k in range(n)]


def problem(path: Path, read: Callable[[Path], object] = read_recording) -> str:
    """The one-line problem a reader reports for a bad file."""
    with pytest.raises(FileFormatError) as info:
        read(path)
    message = str(info.value)
    assert message.startswith(f"{path}: ")
    assert "\n" not in message
    return info.value.problem


class JsonDecoders(DecoderFactory):
    """What any mcap user writes to decode JSON channels (mcap 1.6 ships no JSON decoder)."""

    def decoder_for(
        self, message_encoding: str, schema: Schema | None
    ) -> Callable[[bytes], Any] | None:
        return json.loads if message_encoding == "json" else None


# ----------------------------------------------------------------------------- round trips


@pytest.mark.slow
@FAST
@given(samples=samples_st, meta=st.dictionaries(st.text(), json_values, max_size=5))
def test_recording_round_trips(scratch: Path, samples: list[EncoderSample], meta: dict[str, Any]):
    meta = {
        k: v for k, v in meta.items() if k not in {"sirius_version", "start_time_ns", "start_time"}
    }
    back = read_recording(record(scratch / "rec.mcap", samples, meta=meta))
    assert back.samples.records() == tuple(samples)
    assert back.samples.t.dtype == np.float64 and back.samples.n_right.dtype == np.int64
    assert not back.recovered and back.recovery_note == ""
    assert back.meta == {
        **meta,
        "sirius_version": __version__,
        "start_time_ns": START_NS,
        "start_time": "2023-11-14T22:13:20+00:00",
    }


@FAST
@given(
    states=st.lists(states_st, max_size=20),
    events=st.lists(events_st, max_size=5),
    truth=st.lists(truth_st, max_size=10),
    outcome=st.text(),
    reason=st.text(),
)
def test_run_log_round_trips(
    scratch: Path,
    states: list[ReplayState],
    events: list[Event],
    truth: list[TruthPose],
    outcome: str,
    reason: str,
):
    path = scratch / "run.mcap"
    with RunLogWriter(path, {"gains": {"k_mov": 0.4}, "source_sha256": "ab" * 32}) as writer:
        for state in states:
            writer.add_state(state)
        for event in events:
            writer.add_event(event)
        for pose in truth:
            writer.add_truth(pose)
        writer.set_outcome(outcome, reason)
    back = read_run_log(path)
    assert (back.states, back.events, back.truth) == (tuple(states), tuple(events), tuple(truth))
    assert back.meta["outcome"] == outcome and back.meta["reason"] == reason
    assert back.meta["gains"] == {"k_mov": 0.4} and back.meta["source_sha256"] == "ab" * 32
    assert not back.recovered


def test_truth_file_round_trips(tmp_path: Path):
    poses = [TruthPose(k * 0.02, math.cos(k), math.sin(k), -k * 0.1) for k in range(50)]
    with TruthWriter(tmp_path / "truth.mcap", {"slip": 0.02}) as writer:
        for pose in poses:
            writer.add(pose)
    back = read_truth(tmp_path / "truth.mcap")
    assert back.truth == tuple(poses) and back.meta["slip"] == 0.02 and not back.recovered


def test_settings_dataclasses_paths_and_numpy_scalars_store_as_json(tmp_path: Path):
    meta = {"geometry": RobotGeometry(), "dbc": Path("/x/chair.dbc"), "delta_max": np.float64(5e4)}
    back = read_recording(record(tmp_path / "r.mcap", ramp(2), meta=meta)).meta
    assert back["geometry"] == dataclasses.asdict(RobotGeometry())
    assert back["dbc"] == "/x/chair.dbc" and back["delta_max"] == 5e4


def test_writers_coerce_numpy_values_and_check_each_field(tmp_path: Path):
    with RecordingWriter(tmp_path / "r.mcap", META) as writer:
        writer.add(EncoderSample(np.float64(0.5), np.int64(2**40), np.int32(-7), np.bool_(True)))  # type: ignore[arg-type]
        for bad, field in [
            (EncoderSample(math.nan, 1, 1), "'t' is nan, not finite"),
            (EncoderSample(math.inf, 1, 1), "'t' is inf, not finite"),
            (EncoderSample(0.0, 1.5, 1), "'n_right'"),  # type: ignore[arg-type]
            (EncoderSample(0.0, 1, 1, "yes"), "'stop'"),  # type: ignore[arg-type]
        ]:
            with pytest.raises(BadInputError, match=re.escape(field)):
                writer.add(bad)
    assert read_recording(tmp_path / "r.mcap").samples.records() == (
        EncoderSample(0.5, 2**40, -7, True),)


# ----------------------------------------------------------------------------- CAN frames

frames_st = st.builds(
    can.Message,
    timestamp=finite,
    arbitration_id=st.integers(0, 2**29 - 1),
    is_extended_id=st.booleans(),
    is_remote_frame=st.booleans(),
    is_error_frame=st.booleans(),
    channel=st.none() | st.text(max_size=8) | st.integers(0, 16),
    dlc=st.integers(0, 64),
    data=st.binary(max_size=64),
    is_fd=st.booleans(),
    is_rx=st.booleans(),
    bitrate_switch=st.booleans(),
    error_state_indicator=st.booleans(),
)


def same_frame(a: can.Message, b: can.Message) -> bool:
    return a.timestamp == b.timestamp and a.equals(b, timestamp_delta=None)


@settings(max_examples=150, deadline=None)
@given(frame=frames_st)
def test_frame_json_round_trips(frame: can.Message):
    wire = json.dumps(frame_to_json(frame), allow_nan=False)
    assert same_frame(frame_from_json(json.loads(wire)), frame)


@FAST
@given(frames=st.lists(frames_st, max_size=30))
def test_raw_channel_round_trips_python_can_frames(scratch: Path, frames: list[can.Message]):
    path = scratch / "raw.mcap"
    with RecordingWriter(path, META) as writer:
        writer.add(EncoderSample(0.0, 0, 0))
        for frame in frames:
            writer.add_raw(frame)
    reader = RawFrameReader(path)
    back = list(reader)
    assert len(back) == len(frames)
    assert all(same_frame(a, b) for a, b in zip(back, frames, strict=True))
    assert not reader.recovered
    assert read_recording(path).samples.records() == (EncoderSample(0.0, 0, 0),)  # no frames


def test_frame_from_json_names_the_bad_field():
    good = frame_to_json(can.Message(arbitration_id=5, data=b"\x01"))
    with pytest.raises(ValueError, match="field 'data' is not a hex string"):
        frame_from_json({**good, "data": "0g"})
    with pytest.raises(ValueError, match="field 'dlc' is missing"):
        frame_from_json({k: v for k, v in good.items() if k != "dlc"})


# ----------------------------------------------------------------------------- other readers


def write_all_kinds(directory: Path) -> dict[str, Path]:
    frames = [
        can.Message(timestamp=1.7e9 + k / 100, arbitration_id=0x101, data=bytes([k]))
        for k in range(5)
    ]
    with RecordingWriter(directory / "rec.mcap", META, start_time_ns=START_NS) as writer:
        for k, sample in enumerate(ramp(5)):
            writer.add(sample)
            writer.add_raw(frames[k])
    with RunLogWriter(directory / "run.mcap", {"gains": {}}, start_time_ns=START_NS) as run:
        for k in range(5):
            run.add_state(ReplayState(k * 0.01, 0, *[float(k)] * 16))
            run.add_truth(TruthPose(k * 0.01, 0.1 * k, 0.0, 0.0))
        run.add_event(Event(0.0, "start", "piece 0"))
        run.add_event(Event(0.05, "end"))
        run.set_outcome("completed", "end of path reached")
    with TruthWriter(directory / "truth.mcap", {}, start_time_ns=START_NS) as truth:
        truth.add(TruthPose(0.0, 1.0, 2.0, 3.0))
    return {
        "recording": directory / "rec.mcap",
        "run log": directory / "run.mcap",
        "truth": directory / "truth.mcap",
    }


EXPECTED_TOPICS = {
    "recording": {"/sirius/encoders": "sirius.EncoderSample", "/can/raw": "sirius.CanFrame"},
    "run log": {
        "/sirius/replay/state": "sirius.ReplayState",
        "/sirius/replay/events": "sirius.Event",
        "/sim/truth": "sirius.TruthPose",
        # Foxglove-native channels beside them (sirius_cli.foxglove, tests/test_foxglove.py)
        "/foxglove/odom": "foxglove.PoseInFrame",
        "/foxglove/desired": "foxglove.PoseInFrame",
        "/foxglove/truth": "foxglove.PoseInFrame",
        "/tf": "foxglove.FrameTransform",
        "/foxglove/events": "foxglove.Log",
    },
    "truth": {"/sim/truth": "sirius.TruthPose"},
}
METADATA_NAME = {"recording": "sirius.recording", "run log": "sirius.replay", "truth": "sirius.sim"}


@pytest.mark.parametrize("kind", ["recording", "run log", "truth"])
def test_official_mcap_reader_reads_every_file_kind(tmp_path: Path, kind: str):
    path = write_all_kinds(tmp_path)[kind]
    with path.open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[JsonDecoders()])
        assert reader.get_header().profile == "sirius"
        decoded = list(reader.iter_decoded_messages())  # default: log-time order
        metadata = [(m.name, m.metadata) for m in reader.iter_metadata()]
        summary = reader.get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == len(decoded) > 0
    topics = {d.channel.topic: d.schema.name for d in decoded if d.schema}
    assert topics == EXPECTED_TOPICS[kind]
    for item in decoded:
        assert item.schema is not None and item.schema.encoding == "jsonschema"
        assert item.channel.message_encoding == "json"
        assert item.message.log_time == item.message.publish_time
        if item.schema.name.startswith("foxglove."):
            continue  # timed by their own timestamp: tests/test_foxglove.py
        t = item.decoded_message["timestamp" if item.channel.topic == "/can/raw" else "t"]
        base = 0 if item.channel.topic == "/can/raw" else START_NS
        assert abs(item.message.log_time - (base + t * 1e9)) < 1e3  # ns (float rounding)
    names = [name for name, _ in metadata]
    assert set(names) == {METADATA_NAME[kind]}
    last = {key: json.loads(value) for key, value in metadata[-1][1].items()}
    assert last["sirius_version"] == __version__
    if kind == "run log":  # written at open and again, complete, at close
        assert len(metadata) == 2 and last["outcome"] == "completed"


@pytest.mark.parametrize("kind", ["recording", "run log", "truth"])
def test_official_order_is_file_order_per_channel(tmp_path: Path, kind: str):
    path = write_all_kinds(tmp_path)[kind]
    with path.open("rb") as stream:
        reader = make_reader(stream)
        sorted_order = [(c.topic, m.data) for _, c, m in reader.iter_messages()]
        file_order = [(c.topic, m.data) for _, c, m in reader.iter_messages(log_time_order=False)]
    for topic in EXPECTED_TOPICS[kind]:
        assert [d for t, d in sorted_order if t == topic] == [
            d for t, d in file_order if t == topic
        ]


def satisfies(schema: dict[str, Any], message: dict[str, Any]) -> bool:
    """A message against the subset of JSON Schema the sirius schemas use."""
    json_types = {
        "number": (int, float),
        "integer": (int,),
        "boolean": (bool,),
        "string": (str,),
        "null": (type(None),),
    }
    for name in schema["required"]:
        if name not in message:
            return False
    for name, prop in schema["properties"].items():
        if name not in message:  # not required (checked above): absent is allowed
            continue
        value, kinds = (
            message[name],
            prop["type"] if isinstance(prop["type"], list) else [prop["type"]],
        )
        ok_type = any(
            isinstance(value, json_types[k]) and not (k != "boolean" and isinstance(value, bool))
            for k in kinds
        )
        if not ok_type or ("enum" in prop and value not in prop["enum"]):
            return False
        if "pattern" in prop and not re.fullmatch(prop["pattern"], value):
            return False
    return True


@pytest.mark.parametrize(
    ("channel", "record_type"),
    [(ENCODERS, EncoderSample), (STATES, ReplayState), (EVENTS, Event), (TRUTH, TruthPose)],
)
def test_schemas_document_exactly_the_record_fields(channel: Any, record_type: type):
    schema = json.loads(channel.schema_data)
    assert schema["title"] == channel.schema_name and schema["type"] == "object"
    names = [f.name for f in dataclasses.fields(record_type)]
    # fields added after files existed are optional (old files lack them), the rest required
    required = [f.name for f in channel.fields if not f.optional]
    assert list(schema["properties"]) == names and schema["required"] == required
    assert set(names) - set(required) <= {"command_right", "command_left"}
    assert all(prop["description"] for prop in schema["properties"].values())


def test_every_written_message_satisfies_its_schema(tmp_path: Path):
    for path in write_all_kinds(tmp_path).values():
        with path.open("rb") as stream:
            for schema, _, message in make_reader(stream).iter_messages():
                assert schema is not None
                if schema.name.startswith("foxglove."):
                    continue  # Foxglove's schemas: validated in tests/test_foxglove.py
                assert satisfies(json.loads(schema.data), json.loads(message.data))
    assert not satisfies(
        json.loads(CAN_RAW.schema_data), {**frame_to_json(can.Message()), "data": "0A"}
    )


# ----------------------------------------------------------------------------- bad files


def hand_written(
    path: Path,
    payloads: Sequence[bytes | str] = (b'{"t":0.0,"n_right":1,"n_left":2,"stop":false}',),
    *,
    profile: str = "sirius",
    metadata: dict[str, str] | None = None,
    topic: str = "/sirius/encoders",
    schema_name: str = "sirius.EncoderSample",
    schema_encoding: str = "jsonschema",
    message_encoding: str = "json",
    metadata_name: str = "sirius.recording",
) -> Path:
    """A file written with mcap's own Writer, to forge what the sirius writers never make."""
    with path.open("wb") as stream:
        writer = Writer(stream)
        writer.start(profile=profile)
        meta = {"sirius_version": '"0.1.0"'} if metadata is None else metadata
        if meta:
            writer.add_metadata(metadata_name, meta)
        schema = writer.register_schema(schema_name, schema_encoding, b"{}")
        channel = writer.register_channel(topic, message_encoding, schema)
        for k, payload in enumerate(payloads):
            data = payload.encode() if isinstance(payload, str) else payload
            writer.add_message(channel, k, data, k)
        writer.finish()
    return path


def test_missing_directory_and_special_files(tmp_path: Path):
    assert problem(tmp_path / "nope.mcap") == "no such file"
    assert problem(tmp_path) == "is a directory, not an MCAP file"
    assert problem(Path("/dev/null")) == "is not a regular file"


def test_empty_file(tmp_path: Path):
    (tmp_path / "e.mcap").write_bytes(b"")
    assert problem(tmp_path / "e.mcap") == "empty file (0 bytes), not an MCAP file"


@pytest.mark.parametrize(
    "content", [os.urandom(4096), b"t,n_right,n_left\n0,1,2\n", b"\x89MCAX0\r\n" + bytes(100)]
)
def test_not_an_mcap_file(tmp_path: Path, content: bytes):
    (tmp_path / "x.mcap").write_bytes(content)
    assert "not an MCAP file" in problem(tmp_path / "x.mcap")


@pytest.mark.slow
def test_truncated_at_every_offset_recovers_a_prefix_or_says_why(tmp_path: Path):
    """Every cut of a many-chunk file reads as a prefix of its samples, or fails clearly."""
    samples = ramp(12)
    whole = record(
        tmp_path / "whole.mcap", samples, flush_interval=1e-9
    ).read_bytes()  # a chunk each
    cut_path = tmp_path / "cut.mcap"
    recovered_counts = set()
    for offset in range(1, len(whole), 3):
        cut_path.write_bytes(whole[:offset])
        try:
            back = read_recording(cut_path)
        except FileFormatError as err:
            assert err.problem.startswith(("truncated", "no 'sirius.recording' metadata record"))
            continue
        assert back.recovered and back.samples.records() == tuple(samples[: len(back.samples)])
        assert back.recovery_note.startswith("the file ")
        recovered_counts.add(len(back.samples))
    assert recovered_counts == set(range(13))  # every chunk boundary reached, all 12 at the end


def test_truncation_messages(tmp_path: Path):
    whole = record(tmp_path / "whole.mcap", ramp(30), flush_interval=1e-9).read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(whole[:5])
    assert problem(cut) == "truncated: 5 bytes, inside the MCAP magic"
    cut.write_bytes(whole[:40])  # inside the header record
    assert problem(cut).startswith("no 'sirius.recording' metadata record: the file is cut")
    cut.write_bytes(whole[: len(whole) // 2])
    back = read_recording(cut)
    assert back.recovered and 0 < len(back.samples) < 30
    cut.write_bytes(whole[: len(whole) - 8])  # only the closing magic missing
    assert read_recording(cut).samples.records() == tuple(ramp(30))


@pytest.mark.parametrize(
    ("kwargs", "expected"),
    [
        ({"profile": "ros1"}, "MCAP profile is 'ros1', not 'sirius': not a sirius file"),
        (
            {"schema_name": "sirius.Sample"},
            "channel /sirius/encoders has schema 'sirius.Sample' (jsonschema encoding),"
            " expected 'sirius.EncoderSample' (jsonschema)",
        ),
        ({"schema_encoding": "protobuf"}, "has schema 'sirius.EncoderSample' (protobuf encoding)"),
        (
            {"message_encoding": "cbor"},
            "channel /sirius/encoders has message encoding 'cbor', expected 'json'",
        ),
        ({"metadata": {}}, "no 'sirius.recording' metadata record"),
        ({"metadata": {"bus": '"x"'}}, "metadata 'sirius.recording' lacks 'sirius_version'"),
        (
            {"metadata": {"sirius_version": "0.1.0"}},
            "metadata 'sirius.recording' key 'sirius_version' is not a JSON value: '0.1.0'",
        ),
    ],
)
def test_wrong_profile_schema_or_metadata(tmp_path: Path, kwargs: dict[str, Any], expected: str):
    assert expected in problem(hand_written(tmp_path / "h.mcap", **kwargs))


GOOD = '{"t":0.0,"n_right":1,"n_left":2,"stop":false}'


@pytest.mark.parametrize(
    ("payload", "expected"),
    [
        ('{"t":NaN,"n_right":1,"n_left":2,"stop":false}', "message 1: field 't' is not finite"),
        ('{"t":1e999,"n_right":1,"n_left":2,"stop":false}', "message 1: field 't' is not finite"),
        (
            '{"t":-Infinity,"n_right":1,"n_left":2,"stop":false}',
            "message 1: field 't' is not finite",
        ),
        ('{"t":0.0,"n_right":1,"stop":false}', "message 1: field 'n_left' is missing"),
        (
            '{"t":0.0,"n_right":"1","n_left":2,"stop":false}',
            "field 'n_right' is a string, expected an integer",
        ),
        (
            '{"t":0.0,"n_right":1.0,"n_left":2,"stop":false}',
            "field 'n_right' is a number, expected an integer",
        ),
        (
            '{"t":true,"n_right":1,"n_left":2,"stop":false}',
            "field 't' is a boolean, expected a number",
        ),
        (
            '{"t":0.0,"n_right":1,"n_left":2,"stop":0}',
            "field 'stop' is an integer, expected a boolean",
        ),
        ('{"t":null,"n_right":1,"n_left":2,"stop":false}', "field 't' is null, expected a number"),
        ("{not json", "/sirius/encoders message 1: not valid JSON"),
        (b'{"t":0.0,"n_right":1,"n_left":2,"stop":false,"x":"\xff"}', "message 1: not valid JSON"),
        ("[0.0, 1, 2, false]", "message 1: an array, not a JSON object"),
    ],
)
def test_bad_messages_name_the_message_and_field(
    tmp_path: Path, payload: str | bytes, expected: str
):
    assert expected in problem(hand_written(tmp_path / "h.mcap", [GOOD, payload]))


def test_unknown_fields_and_channels_are_ignored(tmp_path: Path):
    path = hand_written(
        tmp_path / "h.mcap", ['{"t":0.5,"n_right":1,"n_left":2,"stop":true,"temp":3}']
    )
    assert read_recording(path).samples.records() == (EncoderSample(0.5, 1, 2, True),)
    other = hand_written(
        tmp_path / "o.mcap", ['{"anything": 1}'], topic="/diagnostics", schema_name="x"
    )
    assert len(read_recording(other).samples) == 0


def test_an_unknown_event_kind_is_refused_by_writer_and_reader(tmp_path: Path):
    with (
        RunLogWriter(tmp_path / "run.mcap", {}) as writer,
        pytest.raises(ValueError, match="'teleport' is not one of start"),
    ):
        writer.add_event(Event(0.1, "teleport"))
    forged = hand_written(
        tmp_path / "forged.mcap",
        ['{"t":0.0,"kind":"start","detail":""}', '{"t":0.1,"kind":"spark","detail":""}'],
        topic="/sirius/replay/events",
        schema_name="sirius.Event",
        metadata_name="sirius.replay",
    )
    expected = "/sirius/replay/events message 1: field 'kind' is 'spark', not one of start, ramp"
    assert expected in problem(forged, read_run_log)


def test_a_file_of_another_kind_says_what_it_is(tmp_path: Path):
    paths = write_all_kinds(tmp_path)
    assert problem(paths["run log"]) == "is a sirius run log, not a recording"
    assert problem(paths["recording"], read_run_log) == "is a sirius recording, not a run log"
    assert (
        problem(paths["run log"], read_truth) == "is a sirius run log, not a simulated-truth file"
    )


# ----------------------------------------------------------------------------- writers


def test_writer_path_errors_are_one_line_bad_input(tmp_path: Path):
    (tmp_path / "file").write_text("x")
    cases = {
        tmp_path: "is a directory",
        tmp_path / "missing" / "r.mcap": "No such file or directory",
        tmp_path / "file" / "r.mcap": "Not a directory",
    }
    if Path("/sys/kernel").is_dir():
        cases[Path("/sys/kernel/sirius.mcap")] = "cannot create the file"
    for path, expected in cases.items():
        with pytest.raises(BadInputError, match=re.escape(expected)) as info:
            RecordingWriter(path, META)
        assert str(info.value).startswith(f"{path}: cannot create the file") and "\n" not in str(
            info.value
        )


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_writer_in_unwritable_directory(tmp_path: Path):
    tmp_path.chmod(0o500)
    try:
        with pytest.raises(BadInputError, match="Permission denied"):
            RecordingWriter(tmp_path / "r.mcap", META)
    finally:
        tmp_path.chmod(0o700)


def test_close_is_idempotent_and_the_context_closes_on_error(tmp_path: Path):
    writer = RecordingWriter(tmp_path / "a.mcap", META)
    writer.add(EncoderSample(0.0, 1, 2))
    writer.close()
    writer.close()
    with pytest.raises(ValueError, match="closed"):
        writer.add(EncoderSample(0.1, 1, 2))
    with pytest.raises(ValueError, match="closed"):
        writer.update_meta({"late": True})
    with pytest.raises(KeyboardInterrupt), RecordingWriter(tmp_path / "b.mcap", META) as second:
        second.add(EncoderSample(0.0, 5, 6))
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == [tmp_path / "a.mcap"]  # atomic: given up, no leftover
    live = tmp_path / "c.mcap"
    with pytest.raises(KeyboardInterrupt), RecordingWriter(live, META, live=True) as third:
        third.add(EncoderSample(0.0, 5, 6))
        raise KeyboardInterrupt
    back = read_recording(live)  # a live file is finished however it ends
    assert back.samples.records() == (EncoderSample(0.0, 5, 6),) and not back.recovered


def test_bad_metadata_is_refused_when_the_writer_opens(tmp_path: Path):
    with pytest.raises(ValueError, match="are the writer's"):
        RecordingWriter(tmp_path / "r.mcap", {"sirius_version": "9"})
    with pytest.raises(BadInputError, match=r"metadata 'x' cannot be stored: .*not JSON"):
        RecordingWriter(tmp_path / "r.mcap", {"x": object()})
    with pytest.raises(BadInputError, match="metadata 'gain' cannot be stored"):
        RecordingWriter(tmp_path / "r.mcap", {"gain": math.nan})


def test_log_times_are_monotonic_per_channel_even_when_t_is_not(tmp_path: Path):
    ts = [0.5, 0.1, -3.0, 1e300, 2.0]
    record(tmp_path / "r.mcap", [EncoderSample(t, 0, 0) for t in ts])
    with (tmp_path / "r.mcap").open("rb") as stream:
        times = [m.log_time for _, _, m in make_reader(stream).iter_messages(log_time_order=False)]
    assert times == sorted(times) and times[0] == START_NS + 500_000_000 and times[3] == 2**64 - 1
    assert read_recording(tmp_path / "r.mcap").samples.t.tolist() == ts


# ----------------------------------------------------------------------------- durability


def snapshot(path: Path, into: Path) -> Path:
    """What a reader finds on disk if the writer died now (the writer is still open)."""
    shutil.copyfile(path, into)
    return into


def test_timed_flush_puts_samples_on_disk_while_writing(tmp_path: Path):
    writer = RecordingWriter(tmp_path / "r.mcap", META, flush_interval=0.1, live=True)
    samples = ramp(50)
    for sample in samples[:49]:
        writer.add(sample)
    assert len(read_recording(snapshot(writer.path, tmp_path / "s0.mcap")).samples) == 0
    time.sleep(0.12)
    writer.add(samples[49])  # the add that finds the second over flushes
    back = read_recording(snapshot(writer.path, tmp_path / "s1.mcap"))
    assert back.recovered and back.samples.records() == tuple(samples)
    assert "ends without the MCAP footer" in back.recovery_note
    writer.close()


def test_a_run_log_never_closed_reads_with_unknown_outcome(tmp_path: Path):
    writer = RunLogWriter(tmp_path / "run.mcap", {"gains": {"k_mov": 0.3}}, live=True)
    writer.add_state(ReplayState(0.0, 0, *[0.0] * 16))
    writer.set_outcome("completed", "never stored: the log is not closed")
    writer.flush()
    back = read_run_log(snapshot(writer.path, tmp_path / "killed.mcap"))
    assert back.recovered and len(back.states) == 1 and back.meta["gains"] == {"k_mov": 0.3}
    assert back.meta["outcome"] == "unknown" and "not closed" in back.meta["reason"]
    writer.close()
    assert read_run_log(writer.path).meta["outcome"] == "completed"


KILLED_WRITER = textwrap.dedent(
    """
    import sys, time
    from sirius_cli.logs import RecordingWriter, RunLogWriter
    from sirius_cli.records import EncoderSample, Event
    rec = RecordingWriter(sys.argv[1], {"bus": "test"}, live=True)
    run = RunLogWriter(sys.argv[2], {"gains": {}}, live=True)
    run.add_event(Event(0.0, "start"))
    run.flush()  # nothing more goes to this writer, so no timed flush would come
    k, told = 0, time.monotonic()
    while True:
        rec.add(EncoderSample(k * 1e-3, k, -3 * k, k % 100 == 99))
        k += 1
        if time.monotonic() - told > 0.02:
            print(k, flush=True)
            told = time.monotonic()
        time.sleep(0.0002)
    """
)


def read_counts(stream: Any, into: list[tuple[float, int]]) -> None:
    for line in stream:
        into.append((time.monotonic(), int(line)))


@pytest.mark.slow
def test_sigkilled_writer_loses_at_most_about_a_second(tmp_path: Path):
    rec, run = tmp_path / "rec.mcap", tmp_path / "run.mcap"
    child = subprocess.Popen(
        [sys.executable, "-c", KILLED_WRITER, str(rec), str(run)], stdout=subprocess.PIPE, text=True
    )
    told: list[tuple[float, int]] = []
    reader = threading.Thread(target=read_counts, args=(child.stdout, told), daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + 30
        while (not told or told[-1][0] - told[0][0] < 3.0) and time.monotonic() < deadline:
            time.sleep(0.05)
        killed_at = time.monotonic()
        child.send_signal(signal.SIGKILL)
    finally:
        child.kill()
        child.wait()
    reader.join(5)
    assert child.returncode == -signal.SIGKILL and told, "the writer never reported progress"
    added_by = max([n for t, n in told if t <= killed_at - 1.5], default=0)
    back = read_recording(rec)
    assert back.recovered and back.meta["bus"] == "test"
    assert added_by > 0 and len(back.samples) >= added_by  # at most ~1 s (+ slack) lost
    assert back.samples.records() == tuple(ramp(len(back.samples)))
    log = read_run_log(run)
    assert (
        log.recovered and log.meta["outcome"] == "unknown" and log.events == (Event(0.0, "start"),)
    )


# ----------------------------------------------------------------------------- damage, block


def _forged(path: Path, samples: Sequence[EncoderSample], block: bytes | None,
            compression: CompressionType = CompressionType.ZSTD) -> Path:
    """A recording by mcap's own Writer: per-sample messages, and any block attachment."""
    with path.open("wb") as stream:
        writer = Writer(stream, compression=compression)
        writer.start(profile="sirius", library="test")
        writer.add_metadata("sirius.recording", {"sirius_version": '"0.1.0"'})
        schema = writer.register_schema(ENCODERS.schema_name, "jsonschema", b"{}")
        channel = writer.register_channel(ENCODERS.topic, "json", schema)
        for k, s in enumerate(samples):
            body = json.dumps({"t": s.t, "n_right": s.n_right, "n_left": s.n_left,
                               "stop": s.stop})
            writer.add_message(channel, k, body.encode(), k)
        if block is not None:
            writer.add_attachment(0, 0, BLOCK_NAME, BLOCK_MEDIA_TYPE, block)
        writer.finish()
    return path


def test_a_finished_recording_carries_its_block_for_any_mcap_reader(tmp_path: Path):
    samples = ramp(50)
    path = record(tmp_path / "r.mcap", samples)
    with path.open("rb") as stream:
        reader = make_reader(stream)
        (attachment,) = list(reader.iter_attachments())
        messages = list(reader.iter_messages(topics=[ENCODERS.topic]))
    assert (attachment.name, attachment.media_type) == (BLOCK_NAME, BLOCK_MEDIA_TYPE)
    assert decode_block(attachment.data) == SampleColumns.from_samples(samples)
    assert len(messages) == 50  # the per-sample messages stay, for Foxglove and any reader


def test_the_reader_uses_an_intact_block_and_falls_back_otherwise(tmp_path: Path):
    messages, other = ramp(20), ramp(7)  # a block that disagrees shows which was read
    block = encode_block(SampleColumns.from_samples(other))
    used = read_recording(_forged(tmp_path / "b.mcap", messages, block))
    assert used.samples.records() == tuple(other)
    broken = bytearray(block)
    broken[20] ^= 1  # the attachment's CRC is mcap's, over the broken block: only ours fails
    fallback = read_recording(_forged(tmp_path / "f.mcap", messages, bytes(broken)))
    assert fallback.samples.records() == tuple(messages)
    wrong_crc = block[:-4] + bytes(4)  # an intact frame under a checksum that disagrees
    assert read_recording(_forged(tmp_path / "w.mcap", messages, wrong_crc)).samples.records(
        ) == tuple(messages)
    old = read_recording(_forged(tmp_path / "o.mcap", messages, None))  # files before blocks
    assert old.samples == fallback.samples and not old.recovered


def test_a_chunk_failing_its_crc_is_an_error_naming_its_offset(tmp_path: Path):
    path = _forged(tmp_path / "c.mcap", ramp(20), None, CompressionType.NONE)
    data = bytearray(path.read_bytes())
    at = data.index(b'"n_right": 7,')  # inside a message, inside the (uncompressed) chunk
    data[at + 11] = ord("8")
    path.write_bytes(bytes(data))
    with path.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    (chunk,) = summary.chunk_indexes
    assert problem(path) == (f"damaged at byte {chunk.chunk_start_offset}: a chunk that fails "
                             "its CRC check; not read")


def test_a_damaged_chunk_beside_an_intact_block_is_still_an_error(tmp_path: Path):
    """The block spares the walk through the chunks' messages, not their check."""
    path = record(tmp_path / "r.mcap", ramp(20))
    data = bytearray(path.read_bytes())
    chunk = next(at for op, at, _ in mcapfile.records(bytes(data)) if op == mcapfile.OP_CHUNK)
    data[chunk + 9 + 24] ^= 1  # the CRC field: after the op, length, times and size
    path.write_bytes(bytes(data))
    assert problem(path) == f"damaged at byte {chunk}: a chunk that fails its CRC check; not read"


def _data_end(data: bytes) -> tuple[int, int]:
    """Offset and data-section CRC of a file's Data End record."""
    at = next(at for op, at, _ in mcapfile.records(data) if op == mcapfile.OP_DATA_END)
    return at, int.from_bytes(data[at + 9 : at + 13], "little")


def test_a_recording_carries_a_data_section_crc_that_agrees(tmp_path: Path):
    data = record(tmp_path / "r.mcap", ramp(20)).read_bytes()
    at, crc = _data_end(data)
    assert crc != 0 and crc == zlib.crc32(data[:at])
    assert mcapfile.data_crc_agrees(data, at, data[at + 9 : at + 13])
    assert not mcapfile.data_crc_agrees(data, at, bytes(4))  # 0: the writer gave none
    assert not mcapfile.data_crc_agrees(data, at, b"\x01")  # malformed: none either


def test_an_agreeing_data_section_crc_stands_for_the_chunks_crcs(tmp_path: Path):
    """With the block and a data-section CRC that agrees, the chunks are not decompressed
    to be checked: a chunk CRC wrong since it was written (here forged, the data CRC made
    to agree) goes unseen, where a file without the data CRC is refused for it."""
    samples = ramp(20)
    path = record(tmp_path / "r.mcap", samples)
    data = bytearray(path.read_bytes())
    chunk = next(at for op, at, _ in mcapfile.records(bytes(data)) if op == mcapfile.OP_CHUNK)
    data[chunk + 9 + 24] ^= 1  # the chunk's CRC field
    at, _ = _data_end(bytes(data))
    data[at + 9 : at + 13] = zlib.crc32(data[:at]).to_bytes(4, "little")
    path.write_bytes(bytes(data))
    assert read_recording(path).samples.records() == tuple(samples)
    data[at + 9 : at + 13] = bytes(4)  # no data CRC: each chunk is checked
    path.write_bytes(bytes(data))
    assert problem(path) == f"damaged at byte {chunk}: a chunk that fails its CRC check; not read"


def test_a_length_running_past_the_end_of_an_intact_file_is_damage(tmp_path: Path):
    path = record(tmp_path / "r.mcap", ramp(20))
    data = bytearray(path.read_bytes())
    chunk = next(at for op, at, _ in mcapfile.records(bytes(data)) if op == mcapfile.OP_CHUNK)
    data[chunk + 1 : chunk + 9] = (len(data)).to_bytes(8, "little")
    path.write_bytes(bytes(data))
    assert problem(path).startswith(f"damaged at byte {chunk}: a record of {len(data)} bytes")


def test_a_run_log_with_a_damaged_chunk_is_refused_too(tmp_path: Path):
    path = tmp_path / "run.mcap"
    with RunLogWriter(path, {}, flush_interval=1e-9) as log:
        for k in range(30):
            log.add_event(Event(k * 0.1, "start", "x" * 200))
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    assert "damaged at byte" in problem(path, read_run_log)


def test_a_count_beyond_64_bits_is_refused_by_writer_and_reader(tmp_path: Path):
    with RecordingWriter(tmp_path / "w.mcap", {}) as writer, pytest.raises(
            BadInputError, match="does not fit in 64 bits"):
        writer.add(EncoderSample(0.0, 2**63, 0))
    forged = hand_written(tmp_path / "h.mcap", [f'{{"t":0.0,"n_right":{2**64},"n_left":2,'
                                                '"stop":false}'])
    assert problem(forged) == "/sirius/encoders: an encoder count does not fit in 64 bits"


# ------------------------------------------------- samples written in batches (issue 18)


def test_batched_samples_keep_the_order_they_were_added_in(tmp_path: Path):
    """Encoder messages wait for a batch; a raw frame (any other message) writes them first,
    so the file holds the messages in the order they were added."""
    path = tmp_path / "order.mcap"
    with RecordingWriter(path, META, start_time_ns=START_NS) as writer:
        for k, sample in enumerate(ramp(50)):
            writer.add(sample)
            if k % 7 == 3:
                writer.add_raw(can.Message(timestamp=k * 1e-3, arbitration_id=0x101))
    with path.open("rb") as stream:
        topics = [channel.topic for _, channel, _ in
                  make_reader(stream).iter_messages(log_time_order=False)]
    want = []
    for k in range(50):
        want.append("/sirius/encoders")
        if k % 7 == 3:
            want.append("/can/raw")
    assert topics == want


def test_a_flush_writes_the_waiting_samples(tmp_path: Path):
    """What a killed recorder leaves after a flush holds every sample added before it."""
    path = tmp_path / "live.mcap"
    writer = RecordingWriter(path, META, start_time_ns=START_NS, live=True)
    for sample in ramp(300):
        writer.add(sample)
    writer.flush()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes())  # the file as it is on disk now: no summary, no block
    writer.close()
    recording = read_recording(cut)
    assert recording.recovered and recording.samples.records() == tuple(ramp(300))


def test_a_sample_is_refused_when_added_not_when_its_batch_is_written(tmp_path: Path):
    with RecordingWriter(tmp_path / "bad.mcap", META) as writer:
        writer.add(EncoderSample(0.0, 1, 2))
        with pytest.raises(BadInputError, match="field 't'"):
            writer.add(EncoderSample(math.nan, 1, 2))
        with pytest.raises(BadInputError, match="does not fit in 64 bits"):
            writer.add(EncoderSample(1.0, 2**63, 2))
    assert read_recording(tmp_path / "bad.mcap").samples.records() == (EncoderSample(0.0, 1, 2),)


@pytest.mark.parametrize("times", [
    [0.0, 1e-3, 0.5e-3, 2.0, 2.0, 1.0, 3600.0],  # back in time: held at the one before
    [-5.0, 0.0, 1e-9, 7.5e-10],  # before the start: clamped to it
    [1.0, 1e12, 2.0],  # centuries: the one-by-one path
])
def test_batch_log_times_are_those_of_one_message_at_a_time(tmp_path: Path,
                                                            times: list[float]):
    with RecordingWriter(tmp_path / "t.mcap", META, start_time_ns=START_NS) as writer:
        cid = writer._register(ENCODERS)
        last, want = writer._last_ns[cid], []
        for t in times:
            last = min(max(writer._ns(t), last), 2**64 - 1)
            want.append(last)
        assert writer._stamps(cid, times) == want
