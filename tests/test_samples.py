"""Sample columns and their binary block: round trips, and every broken block refused."""

from __future__ import annotations

import struct
import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sirius_cli.records import EncoderSample
from sirius_cli.samples import BLOCK_MAGIC, SampleColumns, decode_block, encode_block

counts = st.integers(-(2**63), 2**63 - 1)
samples_st = st.lists(st.builds(EncoderSample, st.floats(allow_nan=False, allow_infinity=False),
                                counts, counts, st.booleans()), max_size=200)


@settings(max_examples=150, deadline=None)
@given(samples=samples_st)
def test_block_round_trips_exactly(samples: list[EncoderSample]) -> None:
    columns = SampleColumns.from_samples(samples)
    back = decode_block(encode_block(columns))
    assert back is not None and back == columns and back.records() == tuple(samples)


def _reblocked(raw: bytes, n: int) -> bytes:
    """A block with valid framing and CRC around arbitrary column bytes."""
    import zstandard  # noqa: PLC0415

    body = struct.pack("<8sQ", BLOCK_MAGIC, n) + zstandard.ZstdCompressor().compress(raw)
    return body + struct.pack("<I", zlib.crc32(body))


def test_broken_blocks_read_as_none() -> None:
    block = encode_block(SampleColumns.from_samples([EncoderSample(0.5, 1, 2, True)] * 3))
    assert decode_block(block) is not None
    for k in range(len(block)):
        flipped = bytearray(block)
        flipped[k] ^= 0x10
        assert decode_block(bytes(flipped)) is None, k
    assert decode_block(block[:-1]) is None
    assert decode_block(b"") is None
    good = np.zeros(3).tobytes() + bytes(48)
    assert decode_block(_reblocked(good + bytes([0, 1, 0]), 3)) is not None
    assert decode_block(_reblocked(good + bytes([0, 2, 0]), 3)) is None  # stop must be 0 or 1
    nan = np.array([0.0, np.nan, 1.0]).tobytes() + bytes(48) + bytes(3)
    assert decode_block(_reblocked(nan, 3)) is None
    assert decode_block(_reblocked(good, 3)) is None  # too short for its count


def test_columns_refuse_counts_beyond_64_bits_and_unequal_lengths() -> None:
    with pytest.raises(ValueError, match="64 bits"):
        SampleColumns.of([0.0], [2**63], [0], [False])
    with pytest.raises(ValueError, match="lengths"):
        SampleColumns(np.zeros(2), np.zeros(1, np.int64), np.zeros(2, np.int64),
                      np.zeros(2, bool))
    assert len(SampleColumns.empty()) == 0
    assert SampleColumns.empty() != SampleColumns.of([0.0], [0], [0], [False])
