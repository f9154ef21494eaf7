"""The bad-input corpus (issue 16): every case is one line, the right exit code, and no harm.

Each case runs the real entry point (:func:`sirius_cli.cli.run`) in a folder holding a good
recording, a good run log, a config, a drive script and whatever the case adds; and asserts

* the exit code (2 for bad input and OS errors);
* stderr is exactly one line, ``sirius: error: …`` (usage errors: click's block, exit 2);
* that line matches the case's pattern and names what is at fault (file, option, variable);
* **no file was harmed**: every file in the folder has the same bytes (sha256) afterwards,
  and no file appeared (no output, no half-written ``.part`` leftover).

Categories: outputs naming inputs (links included), live outputs over existing files, bad
captures of every format python-can reads, bad recordings, bad sirius and python-can
configuration, bad options, OS errors (no such folder, a directory, name too long, not a
directory, no space left, exists), bounds of drive scripts and scenario files, and bad
drive scripts.
"""

from __future__ import annotations

import gzip
import hashlib
import math
import os
import random
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import can
import pytest
from conftest import segment_samples

from sirius_cli.cli import run
from sirius_cli.config import RobotGeometry
from sirius_cli.logs import RecordingWriter, RunLogWriter
from sirius_cli.records import Event, ReplayState
from sirius_drivers.codec import ChairCodec

CODEC = ChairCodec()
LONG = "n" * 300  # longer than NAME_MAX (255)
_RANDOM = random.Random(16)
RANDOM_BYTES = bytes(_RANDOM.getrandbits(8) for _ in range(4096))
TEXT = b"this is not a capture\nnor anything else sirius reads\n" * 4
NOT_UTF8 = b"\xff\xfe\xfa\x80 bad bytes\n" * 8
SCRIPT = b"[[segment]]\nlinear = 0.4\ndistance = 1.0\n\n[[segment]]\nstop = 1.0\n"
CONFIG = b"[gains]\nk_mov = 0.3\n"

Setup = dict[str, bytes | Callable[[Path], None]]


@dataclass(frozen=True)
class Case:
    """One bad input: the command line, the files it needs, what must come out."""

    id: str
    argv: list[str]
    pattern: str  # regex the one error line matches (after "sirius: error: ")
    names: tuple[str, ...] = ()  # what the line must name (file, option, variable)
    files: Setup = field(default_factory=dict)
    env: dict[str, str] = field(default_factory=dict)
    code: int = 2
    usage: bool = False  # a usage error: click's block instead of one line


# --------------------------------------------------------------------------- the good files


def _write_recording(path: Path) -> None:
    legs = [("line", 0.6, 40), ("spin", math.pi / 4, 20), ("line", 0.3, 20)]
    with RecordingWriter(path, {"bus": "test"}) as writer:
        for sample in segment_samples(RobotGeometry(), legs, dt=0.1):
            writer.add(sample)


def _write_run_log(path: Path) -> None:
    with RunLogWriter(path, {"source_recording": "rec.mcap"}) as writer:
        for k in range(20):
            writer.add_state(ReplayState(k * 0.01, 0, *[0.0] * 16))
        writer.add_event(Event(0.2, "end"))
        writer.set_outcome("completed", "reached the start of the recording")


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    folder = tmp_path_factory.mktemp("good")
    _write_recording(folder / "rec.mcap")
    _write_run_log(folder / "run.mcap")
    return {"rec.mcap": (folder / "rec.mcap").read_bytes(),
            "run.mcap": (folder / "run.mcap").read_bytes(),
            "cfg.toml": CONFIG, "script.toml": SCRIPT}


# --------------------------------------------------------------------------- capture makers


def _frames(ids: list[int]) -> list[can.Message]:
    return [can.Message(arbitration_id=i, data=bytes(8), is_extended_id=False,
                        timestamp=1.7e9 + k * 0.01) for k, i in enumerate(ids)]


def _capture(name: str, frames: list[can.Message]) -> Callable[[Path], None]:
    def make(folder: Path) -> None:
        with can.Logger(folder / name) as logger:
            for msg in frames:
                logger(msg)
    return make


def _truncated_gzip(name: str) -> Callable[[Path], None]:
    def make(folder: Path) -> None:
        text = "".join(f"({1.7e9 + k * 0.01:.6f}) can0 181#0000000000000000\n"
                       for k in range(2000)).encode()
        packed = gzip.compress(text)
        (folder / name).write_bytes(packed[: len(packed) // 2])
    return make


def _symlink(name: str, target: str) -> Callable[[Path], None]:
    def make(folder: Path) -> None:
        (folder / name).symlink_to(target)
    return make


def _hardlink(name: str, target: str) -> Callable[[Path], None]:
    def make(folder: Path) -> None:
        os.link(folder / target, folder / name)
    return make


def _folder(name: str) -> Callable[[Path], None]:
    def make(folder: Path) -> None:
        (folder / name).mkdir()
    return make


# --------------------------------------------------------------------------- the corpus

NEVER = "sirius never writes over an input"

OUTPUT_IS_INPUT = [
    Case("replay-o-recording", ["replay", "{t}/rec.mcap", "-o", "{t}/rec.mcap"], NEVER,
         ("-o", "rec.mcap", "recording")),
    Case("replay-o-symlink", ["replay", "{t}/rec.mcap", "-o", "{t}/link.mcap"], NEVER,
         ("link.mcap", "rec.mcap"), {"link.mcap": _symlink("link.mcap", "rec.mcap")}),
    Case("replay-o-hardlink", ["replay", "{t}/rec.mcap", "-o", "{t}/hard.mcap"], NEVER,
         ("hard.mcap",), {"hard.mcap": _hardlink("hard.mcap", "rec.mcap")}),
    Case("replay-o-dotdot", ["replay", "{t}/rec.mcap", "-o", "{t}/sub/../rec.mcap"], NEVER,
         ("rec.mcap",), {"sub": _folder("sub")}),
    Case("replay-o-config", ["replay", "{t}/rec.mcap", "--config", "{t}/cfg.toml", "-o",
                             "{t}/cfg.toml"], NEVER, ("cfg.toml", "config file")),
    Case("replay-o-sirius-config", ["replay", "{t}/rec.mcap", "-o", "{t}/cfg.toml"], NEVER,
         ("cfg.toml", "config file"), env={"SIRIUS_CONFIG": "{t}/cfg.toml"}),
    Case("check-json-recording", ["check", "{t}/rec.mcap", "--json", "{t}/rec.mcap"], NEVER,
         ("--json", "rec.mcap")),
    Case("check-json-symlink", ["check", "{t}/rec.mcap", "--json", "{t}/l.json"], NEVER,
         ("l.json",), {"l.json": _symlink("l.json", "rec.mcap")}),
    Case("check-json-config", ["check", "{t}/rec.mcap", "--config", "{t}/cfg.toml", "--json",
                               "{t}/cfg.toml"], NEVER, ("cfg.toml",)),
    Case("plot-o-symlink", ["plot", "{t}/rec.mcap", "-o", "{t}/l.png"], NEVER, ("l.png",),
         {"l.png": _symlink("l.png", "rec.mcap")}),
    Case("plot-o-config", ["plot", "{t}/run.mcap", "--format", "csv", "--config",
                           "{t}/c.csv", "-o", "{t}/c.csv"], NEVER, ("c.csv",),
         {"c.csv": CONFIG}),
    Case("plot-default-name-is-input", ["plot", "{t}/run.mcap", "--format", "csv", "-o",
                                        "{t}/run.csv"], NEVER, ("run.csv",),
         {"run.csv": _hardlink("run.csv", "run.mcap")}),
    Case("record-script-o-script", ["record", "--script", "{t}/script.toml", "-o",
                                    "{t}/script.toml"], NEVER, ("script.toml", "drive script")),
    Case("record-config-o-config", ["record", "--script", "corridor", "--config",
                                    "{t}/cfg.toml", "-o", "{t}/cfg.toml"], NEVER, ("cfg.toml",)),
    Case("record-dbc-o-dbc", ["record", "--script", "corridor", "--dbc", "{t}/d.dbc", "-o",
                              "{t}/d.dbc"], NEVER, ("d.dbc", "DBC"), {"d.dbc": b"VERSION \"\"\n"}),
    Case("batch-o-recording", ["batch", "{t}/rec.mcap", "-o", "{t}/rec.mcap"], NEVER,
         ("rec.mcap",)),
    Case("batch-o-scenario", ["batch", "{t}/rec.mcap", "-s", "{t}/s.toml", "-o", "{t}/s.toml"],
         NEVER, ("s.toml", "scenario file"), {"s.toml": b"[scenario]\ntrials = 1\n"}),
    Case("batch-o-config", ["batch", "{t}/rec.mcap", "--config", "{t}/cfg.toml", "-o",
                            "{t}/cfg.toml"], NEVER, ("cfg.toml",)),
    Case("sim-truth-config", ["sim", "-i", "virtual", "-c", "x", "--config", "{t}/cfg.toml",
                              "--truth", "{t}/cfg.toml"], NEVER, ("--truth", "cfg.toml")),
    Case("sim-truth-dbc", ["sim", "-i", "virtual", "-c", "x", "--dbc", "{t}/d.dbc",
                           "--truth", "{t}/d.dbc"], NEVER, ("d.dbc",), {"d.dbc": b"x"}),
]
for _suffix in (".log", ".asc", ".csv", ".blf", ".mcap", ".trc"):
    OUTPUT_IS_INPUT.append(Case(
        f"record-from-log-o-capture{_suffix}",
        ["record", "--from-log", f"{{t}}/cap{_suffix}", "-o", f"{{t}}/cap{_suffix}"], NEVER,
        (f"cap{_suffix}", "capture"),
        {f"cap{_suffix}": _capture(f"cap{_suffix}", _frames([CODEC.encoder_id] * 50))}))

LIVE_OVER_EXISTING = [
    Case("record-bus-over-recording", ["record", "-i", "virtual", "-c", "bad16", "-o",
                                       "{t}/rec.mcap", "--duration", "0.2"],
         r"rec\.mcap: exists; give --overwrite", ("rec.mcap", "--overwrite")),
    Case("record-bus-over-text", ["record", "-i", "virtual", "-c", "bad16", "-o",
                                  "{t}/notes.txt", "--duration", "0.2"],
         r"notes\.txt: exists; give --overwrite", ("notes.txt",), {"notes.txt": TEXT}),
    Case("record-realtime-sim-over-file", ["record", "--script", "corridor", "-o",
                                           "{t}/run.mcap"],
         r"run\.mcap: exists; give --overwrite", ("run.mcap",),
         env={"CAN_CONFIG": '{"clock": "real"}'}),
]

CAPTURE_SUFFIXES = (".asc", ".asc.gz", ".blf", ".blf.gz", ".db", ".log", ".log.gz", ".csv",
                    ".csv.gz", ".trc", ".trc.gz", ".mcap", ".mf4")
CAPTURE_KINDS = {"empty": b"", "random": RANDOM_BYTES, "text": TEXT, "notutf8": NOT_UTF8}
BAD_CAPTURES = [
    Case(f"capture-{kind}{suffix}", ["record", "--from-log", f"{{t}}/c{suffix}", "-o",
                                     "{t}/out.mcap"],
         rf"c{re.escape(suffix)}: ", (f"c{suffix}",),
         {f"c{suffix}": data, "out.mcap": b"an older recording, to be kept"})
    for suffix in CAPTURE_SUFFIXES for kind, data in CAPTURE_KINDS.items()
]
BAD_CAPTURES += [
    Case("capture-other-ids-only", ["record", "--from-log", "{t}/o.log", "-o", "{t}/out.mcap"],
         r"no encoder frame of the chair .* \(30 frame\(s\) of other ids\); nothing recorded",
         ("o.log", "0x181"), {"o.log": _capture("o.log", _frames([0x123] * 30))}),
    Case("capture-recording-without-raw", ["record", "--from-log", "{t}/rec.mcap", "-o",
                                           "{t}/out.mcap"],
         r"rec\.mcap: no encoder frame of the chair .*no CAN frame at all", ("rec.mcap",)),
    Case("capture-run-log", ["record", "--from-log", "{t}/run.mcap", "-o", "{t}/out.mcap"],
         r"run\.mcap: ", ("run.mcap",)),
    Case("capture-truncated-log-gz", ["record", "--from-log", "{t}/t.log.gz", "-o",
                                      "{t}/out.mcap"],
         r"t\.log\.gz: cannot read frame \d+ of the capture: not a complete gzip file",
         ("t.log.gz",), {"t.log.gz": _truncated_gzip("t.log.gz"), "out.mcap": b"older"}),
    Case("capture-missing", ["record", "--from-log", "{t}/none.asc", "-o", "{t}/out.mcap"],
         r"none\.asc: no such capture file", ("none.asc",)),
    Case("capture-is-folder", ["record", "--from-log", "{t}/d.asc", "-o", "{t}/out.mcap"],
         r"d\.asc: not a regular file", ("d.asc",), {"d.asc": _folder("d.asc")}),
    Case("capture-unknown-suffix", ["record", "--from-log", "{t}/c.xyz", "-o", "{t}/o.mcap"],
         r"c\.xyz: .*unknown log format", ("c.xyz",), {"c.xyz": TEXT}),
]

BAD_RECORDINGS = [
    Case(f"{cmd}-{kind}", [cmd, "{t}/bad.mcap", *extra], r"bad\.mcap: ", ("bad.mcap",),
         {"bad.mcap": data})
    for cmd, extra in (("check", []), ("replay", ["-o", "{t}/r.mcap"]), ("plot", []))
    for kind, data in (("empty", b""), ("random", RANDOM_BYTES), ("text", TEXT))
] + [
    Case("check-missing", ["check", "{t}/none.mcap"], r"none\.mcap: ", ("none.mcap",)),
    Case("replay-run-log", ["replay", "{t}/run.mcap", "-o", "{t}/r2.mcap"], r"run\.mcap: ",
         ("run.mcap",)),
]

CONFIGS = [
    Case(f"{cmd}-config-not-utf8", [*argv, "--config", "{t}/bad.toml"],
         r"bad\.toml: not UTF-8 text", ("bad.toml",), {"bad.toml": b"\xff\xfe[gains]\n"})
    for cmd, argv in (("check", ["check", "{t}/rec.mcap"]),
                      ("replay", ["replay", "{t}/rec.mcap", "-o", "{t}/r.mcap"]),
                      ("record", ["record", "--script", "corridor", "-o", "{t}/o.mcap"]),
                      ("plot", ["plot", "{t}/run.mcap"]))
] + [
    Case(f"{cmd}-sirius-config-missing", argv, r"\$SIRIUS_CONFIG=.*none\.toml: no such file",
         ("$SIRIUS_CONFIG", "none.toml"), env={"SIRIUS_CONFIG": "{t}/none.toml"})
    for cmd, argv in (("check", ["check", "{t}/rec.mcap"]),
                      ("replay", ["replay", "{t}/rec.mcap", "-o", "{t}/r.mcap"]),
                      ("record", ["record", "--script", "corridor", "-o", "{t}/o.mcap"]),
                      ("plot", ["plot", "{t}/run.mcap"]),
                      ("batch", ["batch", "{t}/rec.mcap"]))
] + [
    Case("sirius-config-folder", ["check", "{t}/rec.mcap"], r"\$SIRIUS_CONFIG=.*is not a file",
         ("$SIRIUS_CONFIG",), {"cfgdir": _folder("cfgdir")}, env={"SIRIUS_CONFIG": "{t}/cfgdir"}),
    Case("config-not-toml", ["check", "{t}/rec.mcap", "--config", "{t}/bad.toml"],
         r"bad\.toml: not valid TOML", ("bad.toml",), {"bad.toml": b"[gains\nk_mov = \n"}),
    Case("config-binary", ["check", "{t}/rec.mcap", "--config", "{t}/bad.toml"],
         r"bad\.toml: ", ("bad.toml",), {"bad.toml": RANDOM_BYTES}),
    Case("config-missing", ["check", "{t}/rec.mcap", "--config", "{t}/none.toml"],
         r"none\.toml: cannot read config", ("none.toml",)),
    Case("config-folder", ["check", "{t}/rec.mcap", "--config", "{t}/cd"], r"cd: ",
         ("cd",), {"cd": _folder("cd")}),
    Case("config-unknown-key", ["check", "{t}/rec.mcap", "--config", "{t}/bad.toml"],
         r"bad\.toml: ", ("bad.toml", "nonsense"), {"bad.toml": b"[gains]\nnonsense = 1\n"}),
]

CANRC_BAD = b"interface = socketcan\nno section header here\n"
PYTHON_CAN = [
    Case("canrc-no-section-replay", ["replay", "{t}/rec.mcap", "-o", "{t}/r.mcap"],
         r"\.canrc: not a valid python-can config file", (".canrc",),
         {"home": _folder("home"), "home/.canrc": CANRC_BAD}, env={"HOME": "{t}/home"}),
    Case("canrc-no-section-record", ["record", "-o", "{t}/o.mcap", "--duration", "1"],
         r"\.canrc: not a valid python-can config file", (".canrc",),
         {"home": _folder("home"), "home/.canrc": CANRC_BAD}, env={"HOME": "{t}/home"}),
    Case("canrc-not-text", ["replay", "{t}/rec.mcap", "-o", "{t}/r.mcap"],
         r"\.canrc: a python-can config file is not text", (".canrc",),
         {"home": _folder("home"), "home/.canrc": b"[default]\ninterface = \xff\xfe\n"},
         env={"HOME": "{t}/home"}),
    Case("can-config-not-json-replay", ["replay", "{t}/rec.mcap", "-o", "{t}/r.mcap"],
         r"\$CAN_CONFIG is not JSON", ("$CAN_CONFIG",), env={"CAN_CONFIG": "{not json"}),
    Case("can-config-not-json-record", ["record", "--script", "corridor", "-o", "{t}/o.mcap"],
         r"\$CAN_CONFIG is not JSON", ("$CAN_CONFIG",), env={"CAN_CONFIG": "{not json"}),
    Case("can-config-not-json-sim", ["sim", "-c", "x", "--duration", "0.1"],
         r"\$CAN_CONFIG is not JSON", ("$CAN_CONFIG",), env={"CAN_CONFIG": "nope"}),
    Case("can-config-list", ["replay", "{t}/rec.mcap", "-o", "{t}/r.mcap"],
         r"\$CAN_CONFIG must be a JSON object", ("$CAN_CONFIG",), env={"CAN_CONFIG": "[1, 2]"}),
    Case("can-config-number", ["replay", "{t}/rec.mcap", "-o", "{t}/r.mcap"],
         r"\$CAN_CONFIG must be a JSON object", ("$CAN_CONFIG",), env={"CAN_CONFIG": "5"}),
    Case("can-config-unknown-interface", ["replay", "{t}/rec.mcap", "-o", "{t}/r.mcap"],
         r"python-can configuration .*Unknown interface type", ("nosuch",),
         env={"CAN_CONFIG": '{"interface": "nosuch"}'}),
]

USAGE = "Invalid value"
OPTIONS = [
    Case("replay-seed-negative", ["replay", "{t}/rec.mcap", "--seed", "-1"], USAGE,
         ("--seed",), usage=True),
    Case("sim-seed-negative", ["sim", "-i", "virtual", "--seed", "-1"], USAGE, ("--seed",),
         usage=True),
    Case("batch-seed-negative", ["batch", "{t}/rec.mcap", "--seed", "-1"], USAGE, ("--seed",),
         usage=True),
    Case("replay-rt-priority-0", ["replay", "{t}/rec.mcap", "--rt-priority", "0"], USAGE,
         ("--rt-priority",), usage=True),
    Case("replay-rt-priority-100", ["replay", "{t}/rec.mcap", "--rt-priority", "100"], USAGE,
         ("--rt-priority",), usage=True),
    Case("record-duration-zero", ["record", "--script", "corridor", "-o", "{t}/o.mcap",
                                  "--duration", "0"], "must be positive", ("--duration",)),
    Case("record-duration-negative", ["record", "--script", "corridor", "-o", "{t}/o.mcap",
                                      "--duration", "-1"], "must be positive", ("--duration",)),
    Case("record-duration-nan", ["record", "--script", "corridor", "-o", "{t}/o.mcap",
                                 "--duration", "nan"], "must be positive", ("--duration",)),
    Case("record-duration-huge", ["record", "--script", "corridor", "-o", "{t}/o.mcap",
                                  "--duration", "1e9"], "more than a week", ("--duration",)),
    Case("replay-initial-error-bad", ["replay", "{t}/rec.mcap", "-o", "{t}/r.mcap",
                                      "--initial-error", "1,2"], "three numbers",
         ("--initial-error",)),
    Case("replay-initial-error-inf", ["replay", "{t}/rec.mcap", "-o", "{t}/r.mcap",
                                      "--initial-error", "inf,0,0"], "three numbers",
         ("--initial-error",)),
    Case("batch-workers-zero", ["batch", "{t}/rec.mcap", "--workers", "0"], "at least 1",
         ("--workers",)),
    Case("record-script-and-log", ["record", "--script", "corridor", "--from-log",
                                   "{t}/rec.mcap", "-o", "{t}/o.mcap"], "--from-log",
         ("--from-log",)),
    Case("plot-what-unknown", ["plot", "{t}/run.mcap", "--what", "nothing"], "--what",
         ("--what",)),
    Case("plot-format-unknown", ["plot", "{t}/run.mcap", "--format", "jpg"], "--format",
         ("--format",)),
]

NOSPACE = "/dev/full"
OS_ERRORS = [
    Case(f"{cmd}-name-too-long", argv, "File name too long", (LONG[:40],))
    for cmd, argv in (("replay", ["replay", "{t}/rec.mcap", "-o", f"{{t}}/{LONG}.mcap"]),
                      ("check", ["check", "{t}/rec.mcap", "--json", f"{{t}}/{LONG}.json"]),
                      ("record", ["record", "--script", "corridor", "-o", f"{{t}}/{LONG}.mcap"]),
                      ("plot", ["plot", "{t}/run.mcap", "-o", f"{{t}}/{LONG}.png"]),
                      ("batch", ["batch", "{t}/rec.mcap", "-o", f"{{t}}/{LONG}.csv"]),
                      ("from-log", ["record", "--from-log", "{t}/rec.mcap", "-o",
                                    f"{{t}}/{LONG}.mcap"]))
] + [
    Case(f"{cmd}-no-such-folder", argv, "No such file or directory", ("nodir",))
    for cmd, argv in (("replay", ["replay", "{t}/rec.mcap", "-o", "{t}/nodir/r.mcap"]),
                      ("check", ["check", "{t}/rec.mcap", "--json", "{t}/nodir/r.json"]),
                      ("record", ["record", "--script", "corridor", "-o", "{t}/nodir/o.mcap"]),
                      ("plot", ["plot", "{t}/run.mcap", "-o", "{t}/nodir/x.png"]),
                      ("batch", ["batch", "{t}/rec.mcap", "-o", "{t}/nodir/x.csv"]),
                      ("bus", ["record", "-i", "virtual", "-c", "b16", "-o",
                               "{t}/nodir/o.mcap"]))
] + [
    Case(f"{cmd}-a-directory", argv, "it is a directory", ("adir",), {"adir": _folder("adir")})
    for cmd, argv in (("replay", ["replay", "{t}/rec.mcap", "-o", "{t}/adir"]),
                      ("check", ["check", "{t}/rec.mcap", "--json", "{t}/adir"]),
                      ("record", ["record", "--script", "corridor", "-o", "{t}/adir"]))
] + [
    Case(f"{cmd}-not-a-directory", argv, "Not a directory", ("script.toml",))
    for cmd, argv in (("replay", ["replay", "{t}/rec.mcap", "-o", "{t}/script.toml/r.mcap"]),
                      ("check", ["check", "{t}/rec.mcap", "--json", "{t}/script.toml/r.json"]),
                      ("record", ["record", "--script", "corridor", "-o",
                                  "{t}/script.toml/o.mcap"]))
] + [
    Case("check-json-no-space", ["check", "{t}/rec.mcap", "--json", NOSPACE],
         "/dev/full: cannot write: No space left on device", (NOSPACE,)),
    Case("batch-no-space", ["batch", "{t}/rec.mcap", "-o", f"{NOSPACE}"],
         "/dev/full: cannot write: No space left on device", (NOSPACE,)),
    Case("record-no-space", ["record", "--script", "corridor", "-o", NOSPACE],
         "/dev/full: cannot write: No space left on device", (NOSPACE,)),
    Case("replay-no-space", ["replay", "{t}/rec.mcap", "-o", NOSPACE],
         "/dev/full: cannot write: No space left on device", (NOSPACE,)),
    Case("demo-o-existing-file", ["demo", "-o", "{t}/script.toml"], "File exists",
         ("script.toml",)),
]


def _script_case(name: str, text: bytes, pattern: str, argv: tuple[str, ...] = ("record",)
                 ) -> Case:
    tail = ["-o", "{t}/o.mcap"] if argv[0] == "record" else []
    return Case(name, [*argv, "--script" if argv[0] == "record" else "{t}/s.toml",
                       *(["{t}/s.toml"] if argv[0] == "record" else []), *tail],
                pattern, ("s.toml",), {"s.toml": text})


BOUNDS = [
    _script_case("script-stop-1e9", b"[[segment]]\nstop = 1e9\n", "at most 3600 s"),
    _script_case("script-distance-1e5", b"[[segment]]\nlinear = 0.4\ndistance = 1e5\n",
                 "at most 3600 s"),
    _script_case("script-duration-1e6", b"[[segment]]\nlinear = 0.4\nduration = 1e6\n",
                 "at most 3600 s"),
    _script_case("script-turn-1e9", b"[[segment]]\nturn = 1e9\n", "at most 3600 s"),
    _script_case("script-angle-1e7", b"[[segment]]\nangular = 0.5\nangle = 1e7\n",
                 "at most 3600 s"),
    _script_case("script-total-too-long", b"[[segment]]\nstop = 3000\n" * 6,
                 "a script lasts at most"),
    _script_case("script-too-many-segments", b"[[segment]]\nstop = 0.1\n" * 10_001,
                 "at most 10000"),
    _script_case("script-too-many-commands", b"[joystick]\nrate = 1000\n[[segment]]\n"
                 b"stop = 3000\n", "commands; at most"),
    _script_case("drive-stop-1e9", b"[[segment]]\nstop = 1e9\n", "at most 3600 s",
                 ("drive",)),
    _script_case("drive-distance-1e5", b"[[segment]]\nlinear = 1\ndistance = 1e5\n",
                 "at most 3600 s", ("drive",)),
    Case("scenario-trials-huge", ["batch", "{t}/rec.mcap", "-s", "{t}/s.toml"],
         r"s\.toml:\d+: scenario\.trials = 1000000 is more than", ("s.toml",),
         {"s.toml": b"[scenario]\ntrials = 1000000\n"}),
    Case("scenario-offset-huge", ["batch", "{t}/rec.mcap", "-s", "{t}/s.toml"],
         r"s\.toml:\d+: scenario\.initial_error", ("s.toml", "initial_error"),
         {"s.toml": b"[scenario]\ninitial_error = [1e9, 0, 0]\n"}),
    Case("scenario-heading-huge", ["batch", "{t}/rec.mcap", "-s", "{t}/s.toml"],
         r"s\.toml:\d+: scenario\.initial_error", ("s.toml",),
         {"s.toml": b"[scenario]\ninitial_error = [0, 0, 100]\n"}),
    Case("scenario-too-many-values", ["batch", "{t}/rec.mcap", "-s", "{t}/s.toml"],
         r"s\.toml:\d+: gains\.k_mov lists 10001 values", ("s.toml", "gains.k_mov"),
         {"s.toml": b"[gains]\nk_mov = [" + b", ".join([b"0.3"] * 10_001) + b"]\n"}),
    Case("scenario-too-many-points", ["batch", "{t}/rec.mcap", "-s", "{t}/s.toml"],
         r"s\.toml.*the sweep has \d+ points", ("s.toml",),
         {"s.toml": b"[scenario]\ntrials = 100\n[gains]\nk_mov = ["
          + b", ".join([b"0.3"] * 2000) + b"]\n"}),
    Case("batch-trials-huge", ["batch", "{t}/rec.mcap", "--trials", "1000000"],
         "--trials = 1000000 is more than", ("--trials",)),
]

SCRIPTS = [
    _script_case("script-not-toml", b"[[segment]\nstop = \n", r"s\.toml"),
    _script_case("script-not-utf8", NOT_UTF8, "not a text"),
    _script_case("script-binary", RANDOM_BYTES, r"s\.toml"),
    _script_case("script-empty", b"", "no \\[\\[segment\\]\\] tables"),
    _script_case("script-unknown-key", b"[[segment]]\nstop = 1\nspeed = 3\n", "'speed'"),
    _script_case("script-negative-stop", b"[[segment]]\nstop = -1\n", "positive"),
    _script_case("script-nan-distance", b"[[segment]]\nlinear = 0.4\ndistance = nan\n",
                 "distance"),
    _script_case("script-too-fast", b"[[segment]]\nlinear = 9\nduration = 1\n", "max_linear"),
    _script_case("drive-not-utf8", NOT_UTF8, "not a text", ("drive",)),
    Case("record-script-missing", ["record", "--script", "{t}/none.toml", "-o", "{t}/o.mcap"],
         r"none\.toml: no such drive script", ("none.toml",)),
]

CORPUS = [*OUTPUT_IS_INPUT, *LIVE_OVER_EXISTING, *BAD_CAPTURES, *BAD_RECORDINGS, *CONFIGS,
          *PYTHON_CAN, *OPTIONS, *OS_ERRORS, *BOUNDS, *SCRIPTS]


def test_the_corpus_is_large_and_its_names_unique() -> None:
    assert len(CORPUS) >= 150
    assert len({c.id for c in CORPUS}) == len(CORPUS)


# --------------------------------------------------------------------------- the test


def _digest(folder: Path) -> dict[str, str]:
    """sha256 of every file under ``folder`` (links by their own target text)."""
    out = {}
    for path in sorted(folder.rglob("*")):
        rel = str(path.relative_to(folder))
        if path.is_symlink():
            out[rel] = "->" + os.readlink(path)
        elif path.is_file():
            out[rel] = hashlib.sha256(path.read_bytes()).hexdigest()
        else:
            out[rel] = "dir"
    return out


def _fill(folder: Path, good: dict[str, bytes], files: Setup) -> None:
    for name, data in good.items():
        (folder / name).write_bytes(data)
    for name, made in files.items():
        if callable(made):
            made(folder)
        else:
            (folder / name).write_bytes(made)


@pytest.mark.parametrize("case", CORPUS, ids=[c.id for c in CORPUS])
def test_bad_input(case: Case, good: dict[str, bytes], tmp_path: Path,
                   monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    if NOSPACE in case.argv and not Path(NOSPACE).is_char_device():
        pytest.skip("no /dev/full character device here")
    _fill(tmp_path, good, case.files)
    for key in ("SIRIUS_CONFIG", "CAN_CONFIG", "CAN_INTERFACE", "CAN_CHANNEL"):
        monkeypatch.delenv(key, raising=False)
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path.parent / f"{tmp_path.name}-xdg"))
    for key, value in case.env.items():
        monkeypatch.setenv(key, value.replace("{t}", str(tmp_path)))
    before = _digest(tmp_path)
    argv = [a.replace("{t}", str(tmp_path)) for a in case.argv]
    code = run(argv)
    out, err = capsys.readouterr()
    assert code == case.code, err
    assert "Traceback" not in out + err
    if case.usage:
        assert "Usage:" in err and re.search(case.pattern, err), err
        lines = [err]
    else:
        lines = err.strip().splitlines()
        assert len(lines) == 1, err
        assert lines[0].startswith("sirius: error: ") and "internal error" not in lines[0], err
        assert re.search(case.pattern, lines[0]), lines[0]
    for name in case.names:
        assert name in lines[0], (name, lines[0])
    assert _digest(tmp_path) == before  # no file harmed, none made, no .part left
    assert Path(NOSPACE).is_char_device() or not Path(NOSPACE).exists()
