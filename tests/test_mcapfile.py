"""Writing many MCAP messages at once gives the file one add_message per message gives."""

from __future__ import annotations

import io
import random

import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from sirius_cli.mcapfile import _writer_parts, add_messages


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
