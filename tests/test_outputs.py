"""Output files: inputs refused, atomic replace, live files, devices in place, one-line errors."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sirius_cli.errors import BadInputError
from sirius_cli.outputs import (
    PART_SUFFIX,
    Output,
    os_error_line,
    probe,
    refuse_inputs,
    same_file,
    write_bytes,
)


def test_same_file_sees_through_links_and_dots(tmp_path: Path) -> None:
    a = tmp_path / "a.mcap"
    a.write_bytes(b"x")
    (tmp_path / "sym").symlink_to(a)
    os.link(a, tmp_path / "hard")
    (tmp_path / "sub").mkdir()
    for other in (tmp_path / "sym", tmp_path / "hard", tmp_path / "sub" / ".." / "a.mcap"):
        assert same_file(other, a)
    assert not same_file(tmp_path / "b.mcap", a)  # not there yet: a different file
    dangling = tmp_path / "to-a"
    dangling.symlink_to(tmp_path / "later.mcap")
    assert same_file(dangling, tmp_path / "later.mcap")  # same real path, neither exists


def test_refuse_inputs_names_option_output_and_input(tmp_path: Path) -> None:
    rec = tmp_path / "rec.mcap"
    rec.write_bytes(b"x")
    refuse_inputs([("-o", tmp_path / "run.mcap"), ("--json", None)], [("recording", rec)])
    with pytest.raises(BadInputError, match=r"^-o .*rec\.mcap is the recording .*rec\.mcap: "):
        refuse_inputs([("-o", rec)], [("config file", None), ("recording", rec)])


def test_an_atomic_output_appears_only_at_commit(tmp_path: Path) -> None:
    target = tmp_path / "r.mcap"
    target.write_bytes(b"old")
    out = Output(target)
    out.stream.write(b"new")
    assert target.read_bytes() == b"old" and out.path.name.endswith(PART_SUFFIX)
    out.commit()
    assert target.read_bytes() == b"new" and sorted(tmp_path.iterdir()) == [target]


def test_a_discarded_output_leaves_the_old_file_and_nothing_else(tmp_path: Path) -> None:
    target = tmp_path / "r.mcap"
    target.write_bytes(b"old")
    out = Output(target)
    out.stream.write(b"half")
    out.discard()
    assert target.read_bytes() == b"old" and sorted(tmp_path.iterdir()) == [target]


def test_a_live_output_is_in_place_and_never_over_a_file_unless_asked(tmp_path: Path) -> None:
    target = tmp_path / "live.mcap"
    out = Output(target, atomic=False, overwrite=False)
    out.stream.write(b"a")
    out.stream.flush()
    assert target.read_bytes() == b"a"
    out.discard()  # a live file keeps what it flushed
    assert target.read_bytes() == b"a"
    with pytest.raises(BadInputError, match="exists; give --overwrite"):
        Output(target, atomic=False, overwrite=False)
    with pytest.raises(BadInputError, match="exists; give --overwrite"):
        probe(target, live=True, overwrite=False)
    probe(target, live=True, overwrite=True)
    assert target.read_bytes() == b"a"  # probing touches nothing


@pytest.mark.skipif(not Path("/dev/full").is_char_device(), reason="no /dev/full")
def test_a_device_is_written_in_place_never_renamed_over() -> None:
    with pytest.raises(BadInputError, match=r"^/dev/full: cannot write: No space left"):
        write_bytes("/dev/full", b"x" * 10)
    assert Path("/dev/full").is_char_device()
    assert not [p for p in Path("/dev").iterdir() if p.name.endswith(PART_SUFFIX)]


@pytest.mark.parametrize(("path", "problem"), [
    ("missing/x", "cannot create the file: No such file or directory"),
    ("", "cannot create the file: it is a directory"),
    ("n" * 300, "cannot create the file: File name too long"),
])
def test_creation_errors_are_one_line(tmp_path: Path, path: str, problem: str) -> None:
    with pytest.raises(BadInputError, match=problem) as info:
        Output(tmp_path / path)
    assert "\n" not in str(info.value)
    assert sorted(tmp_path.iterdir()) == []


@settings(max_examples=25, deadline=None)
@given(st.binary(max_size=4096))
def test_write_bytes_round_trips(data: bytes) -> None:
    import tempfile  # noqa: PLC0415

    with tempfile.TemporaryDirectory() as folder:
        target = Path(folder) / "f.bin"
        write_bytes(target, data)
        assert target.read_bytes() == data and os.listdir(folder) == ["f.bin"]


def test_os_error_line_names_the_file() -> None:
    exc = OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), "/x/y")
    assert os_error_line(exc) == "/x/y: No space left on device"
    assert os_error_line(exc, "other") == "other: No space left on device"
    assert os_error_line(OSError("odd")) == "odd"
