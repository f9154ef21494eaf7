"""Writing many MCAP messages at once gives the file one add_message per message gives;
checking a chunk without keeping its records finds what reading them finds."""

from __future__ import annotations

import io
import random
from collections.abc import Callable

import pytest
import zstandard
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from sirius_cli.mcapfile import (
    CHECK_BUFFER,
    OP_CHUNK,
    DamageError,
    _writer_parts,
    add_messages,
    check_chunk,
    chunk_records,
    records,
)


def _write(batched: bool, chunk_size: int, seed: int, chunking: bool = True) -> bytes:
    """A file of two channels: batches of messages on one (some out of time order, some
    empty), single messages on the other between them, and flushes now and then."""
    out = io.BytesIO()
    writer = Writer(out, chunk_size=chunk_size, compression=CompressionType.ZSTD,
                    use_chunking=chunking)
    writer.start("test", "test")
    schema = writer.register_schema("s", "jsonschema", b"{}")
    many, one = (writer.register_channel(topic, "json", schema) for topic in ("/many", "/one"))
    rnd, t = random.Random(seed), 0
    for batch in range(25):
        stamps, datas = [], []
        for _ in range(rnd.randint(0, 200)):
            t += rnd.randint(0, 10**7)
            stamps.append(t - 7 if rnd.random() < 0.05 else t)
            datas.append(bytes(rnd.randint(0, 255) for _ in range(rnd.randint(0, 80))))
        if batched:
            add_messages(writer, many, stamps, datas)
        else:
            for stamp, data in zip(stamps, datas, strict=True):
                writer.add_message(many, stamp, data, stamp)
        writer.add_message(one, t, b"between", t)
        if batch % 6 == 0:
            writer.flush()
    writer.finish()
    return out.getvalue()


@pytest.mark.parametrize("chunk_size", [64, 1000, 4096, 1 << 20])
@pytest.mark.parametrize("seed", [1, 2])
def test_batches_write_the_bytes_of_one_message_at_a_time(chunk_size: int, seed: int) -> None:
    batched = _write(True, chunk_size, seed)
    assert batched == _write(False, chunk_size, seed)
    with io.BytesIO(batched) as stream:  # and the file is one the mcap library reads back
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert sum(1 for _ in reader.iter_messages()) == summary.statistics.message_count


def test_the_installed_mcap_takes_the_fast_path() -> None:
    """The batch goes through mcap's chunk builder, not one add_message a message (if mcap
    changes its internals this fails, and the slow path keeps files right meanwhile)."""
    assert _writer_parts(Writer(io.BytesIO())) is not None


def test_a_writer_without_chunks_gets_the_messages_one_by_one() -> None:
    assert _writer_parts(Writer(io.BytesIO(), use_chunking=False)) is None
    assert _write(True, 1000, 3, chunking=False) == _write(False, 1000, 3, chunking=False)


# ------------------------------------------------------------------- checking without keeping


def _chunk(compression: CompressionType, seed: int = 4) -> tuple[bytes, int]:
    """The body and offset of the first chunk of a small file."""
    out = io.BytesIO()
    writer = Writer(out, chunk_size=1 << 20, compression=compression)
    writer.start("test", "test")
    channel = writer.register_channel("/c", "json", writer.register_schema("s", "jsonschema",
                                                                           b"{}"))
    rnd = random.Random(seed)
    for k in range(3000):  # several CHECK_BUFFERs decompressed
        writer.add_message(channel, k, rnd.randbytes(50) * 4, k)
    writer.finish()
    return next((body, at) for op, at, body in records(out.getvalue()) if op == OP_CHUNK)


def _problem(check: Callable[[bytes, int], object], body: bytes, at: int) -> str | None:
    try:
        check(body, at)
    except DamageError as exc:
        assert exc.offset == at
        return exc.problem
    return None


@pytest.mark.parametrize("compression", [CompressionType.ZSTD, CompressionType.NONE])
def test_checking_a_chunk_finds_what_reading_it_finds(compression: CompressionType) -> None:
    body, at = _chunk(compression)
    assert len(chunk_records(body, at)) > 2 * CHECK_BUFFER
    assert _problem(check_chunk, body, at) is None
    head = 16  # start and end time; then the uncompressed size (8 bytes) and its CRC (4)
    size = int.from_bytes(body[head : head + 8], "little")
    damaged = {
        "crc": body[: head + 8] + bytes([body[head + 8] ^ 1]) + body[head + 9 :],
        "size": body[:head] + (size - 1).to_bytes(8, "little") + body[head + 8 :],
        "cut": body[:-100],
        "records": body[:-300] + bytes(b ^ 0x5A for b in body[-300:-200]) + body[-200:],
    }
    for name, broken in damaged.items():
        found = _problem(chunk_records, broken, at)
        assert found is not None, name
        checked = _problem(check_chunk, broken, at)
        assert checked is not None, name  # the same problem (zstd words its reason per call)
        assert checked.split(" (")[0] == found.split(" (")[0], name


def test_a_zstd_chunk_past_its_size_is_refused_before_it_is_all_decompressed() -> None:
    body, at = _chunk(CompressionType.ZSTD)
    records_ = chunk_records(body, at)
    frame = zstandard.ZstdCompressor(write_content_size=False).compress(records_)
    head = body[:16] + (CHECK_BUFFER // 2).to_bytes(8, "little") + body[24:28]
    unsized = head + b"\x04\x00\x00\x00zstd" + len(frame).to_bytes(8, "little") + frame
    assert _problem(check_chunk, unsized, at) == (
        f"a chunk that decompresses to more than {CHECK_BUFFER // 2} bytes")
