"""A recording's kept encoder samples as columns, and their compact binary block.

:class:`SampleColumns` is what reading a recording gives and what
:func:`sirius_cli.path.build_path` takes: four numpy arrays of one length, in time order.

The block (README "File formats"; the ``sirius.samples`` attachment of a finished
recording) stores the same columns once, little-endian::

    magic    8 bytes   b"SIRSMP01"
    count    uint64    n, the number of samples
    columns  a zstd frame of 25 n bytes:
               t        n float64  s since the start (log_time = start_time_ns + t·1e9 ns)
               n_right  n int64    right-wheel count differences: the first count, then
                                   each count minus the one before (wrapping in 64 bits)
               n_left   n int64    the same for the left wheel
               stop     n uint8    1 on a labelled stop, else 0
    crc      uint32    CRC-32 (zlib) of every byte before it

Differences, because kept counts change by about √Δ_max from one sample to the next: the
frame is a sixth of the columns' size (400 kB for an hour's 98,552 samples).
:func:`decode_block` returns None for any block that does not check out (wrong magic,
length or CRC, a frame that does not decompress to 25 n bytes, a stop byte other than 0
or 1, a time that is not finite), so a reader falls back to the per-sample messages.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import NDArray

from sirius_cli.records import EncoderSample

BLOCK_NAME: Final = "sirius.samples"
"""Name of the MCAP attachment that holds a finished recording's block."""
BLOCK_MEDIA_TYPE: Final = "application/vnd.sirius.samples"
"""Its media type."""
BLOCK_MAGIC: Final = b"SIRSMP01"
_HEAD: Final = struct.Struct("<8sQ")
_CRC: Final = struct.Struct("<I")
_INT64: Final = (-(2**63), 2**63 - 1)
_SAMPLE_BYTES: Final = 8 + 8 + 8 + 1


@dataclass(frozen=True, eq=False)
class SampleColumns:
    """Kept encoder samples as columns of equal length (one entry per sample).

    Attributes
    ----------
    t
        Time since the start of the recording, s (float64).
    n_right, n_left
        Unwrapped encoder counts (int64).
    stop
        True on a sample that labels a stop (bool).
    """

    t: NDArray[np.float64]
    n_right: NDArray[np.int64]
    n_left: NDArray[np.int64]
    stop: NDArray[np.bool_]

    def __post_init__(self) -> None:
        n = len(self.t)
        if not len(self.n_right) == len(self.n_left) == len(self.stop) == n:
            raise ValueError("sample columns of different lengths")

    def __len__(self) -> int:
        return len(self.t)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, SampleColumns):
            return NotImplemented
        return all(np.array_equal(a, b) for a, b in zip(self.arrays, other.arrays, strict=True))

    __hash__ = None  # type: ignore[assignment]

    @property
    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(t, n_right, n_left, stop)."""
        return self.t, self.n_right, self.n_left, self.stop

    def sample(self, k: int) -> EncoderSample:
        """Sample ``k`` as a record (for messages and tests, not for bulk work)."""
        return EncoderSample(float(self.t[k]), int(self.n_right[k]), int(self.n_left[k]),
                             bool(self.stop[k]))

    def records(self) -> tuple[EncoderSample, ...]:
        """Every sample as a record (to compare with what was written; not for bulk work)."""
        return tuple(self.sample(k) for k in range(len(self)))

    @classmethod
    def empty(cls) -> SampleColumns:
        """No samples."""
        return cls.of([], [], [], [])

    @classmethod
    def of(cls, t: Sequence[float], n_right: Sequence[int], n_left: Sequence[int],
           stop: Sequence[bool]) -> SampleColumns:
        """Columns of four sequences; ValueError for counts outside int64."""
        for counts in (n_right, n_left):
            if counts and not _INT64[0] <= min(counts) <= max(counts) <= _INT64[1]:
                raise ValueError("an encoder count does not fit in 64 bits")
        return cls(np.asarray(t, dtype=np.float64), np.asarray(n_right, dtype=np.int64),
                   np.asarray(n_left, dtype=np.int64), np.asarray(stop, dtype=np.bool_))

    @classmethod
    def from_samples(cls, samples: Sequence[EncoderSample]) -> SampleColumns:
        """Columns of a sequence of records."""
        return cls.of([s.t for s in samples], [s.n_right for s in samples],
                      [s.n_left for s in samples], [s.stop for s in samples])


def encode_block(columns: SampleColumns) -> bytes:
    """The binary block of some samples (layout in the module docstring)."""
    import zstandard  # noqa: PLC0415  (writers only)

    right, left = (np.diff(c, prepend=np.int64(0)) for c in (columns.n_right, columns.n_left))
    raw = b"".join((columns.t.astype("<f8").tobytes(), right.astype("<i8").tobytes(),
                    left.astype("<i8").tobytes(), columns.stop.astype(np.uint8).tobytes()))
    body = _HEAD.pack(BLOCK_MAGIC, len(columns)) + zstandard.ZstdCompressor(level=1).compress(raw)
    return body + _CRC.pack(zlib.crc32(body))


def decode_block(block: bytes) -> SampleColumns | None:
    """The samples of a binary block, or None if it is not an intact block."""
    if len(block) < _HEAD.size + _CRC.size:
        return None
    magic, n = _HEAD.unpack_from(block)
    (crc,) = _CRC.unpack_from(block, len(block) - _CRC.size)
    if magic != BLOCK_MAGIC or zlib.crc32(memoryview(block)[: -_CRC.size]) != crc:
        return None
    import zstandard  # noqa: PLC0415

    try:
        raw = zstandard.ZstdDecompressor().decompress(
            block[_HEAD.size : -_CRC.size], max_output_size=_SAMPLE_BYTES * n)
    except (zstandard.ZstdError, MemoryError):
        return None
    if len(raw) != _SAMPLE_BYTES * n:
        return None
    t = np.frombuffer(raw, "<f8", n, 0).astype(np.float64)
    right = np.cumsum(np.frombuffer(raw, "<i8", n, 8 * n), dtype=np.int64)
    left = np.cumsum(np.frombuffer(raw, "<i8", n, 16 * n), dtype=np.int64)
    stop = np.frombuffer(raw, np.uint8, n, 24 * n)
    if np.any(stop > 1) or not np.all(np.isfinite(t)):
        return None
    return SampleColumns(t, right, left, stop.astype(np.bool_))
