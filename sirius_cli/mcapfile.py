"""An MCAP file as a linear walk over its records, chunks decompressed and checked.

The readers of :mod:`sirius_cli.logs` read files linearly and in file order (DESIGN §10);
this module is that walk, without the per-record objects of the mcap library: it yields
each record's opcode, byte offset and body, decompresses every chunk and checks its CRC
(the MCAP spec, "Chunk": ``uncompressed_crc`` is the CRC-32 of the decompressed records,
0 for none). It knows the byte layout of the few records sirius reads and parses only
those.

Two ways a walk ends early, told apart because they mean different things to a user:

* :class:`CutError` — the file ends inside a record or before its footer: a writer that was
  killed, or is still writing. What came before is sound.
* :class:`DamageError` — a record that cannot be what it claims: a chunk that fails its CRC or
  its decompression, a record that overruns its chunk, a malformed field, or a record
  whose length runs past the end of a file that does end in an intact footer (so it was
  not cut). Nothing in the file can be trusted to be complete.
"""

from __future__ import annotations

import bisect
import functools
import itertools
import mmap
import struct
import zlib
from collections.abc import Callable, Container, Iterator
from typing import Any, Final, NamedTuple, TypeVar

_T = TypeVar("_T")
Buffer = bytes | mmap.mmap
"""A whole file: its bytes, or a read-only map of it (slices of either are bytes)."""

MAGIC: Final = b"\x89MCAP0\r\n"
OP_HEADER: Final = 0x01
OP_FOOTER: Final = 0x02
OP_SCHEMA: Final = 0x03
OP_CHANNEL: Final = 0x04
OP_MESSAGE: Final = 0x05
OP_CHUNK: Final = 0x06
OP_ATTACHMENT: Final = 0x09
OP_METADATA: Final = 0x0C
OP_DATA_END: Final = 0x0F

_OP_LEN: Final = struct.Struct("<BQ")
_U16: Final = struct.Struct("<H")
_U32: Final = struct.Struct("<I")
_U64: Final = struct.Struct("<Q")
_CHUNK_HEAD: Final = struct.Struct("<QQQI")  # start and end time, uncompressed size and CRC
_FOOTER_LENGTH: Final = 20
_TAIL: Final = 9 + _FOOTER_LENGTH + len(MAGIC)
_MESSAGE_HEAD: Final = 2 + 4 + 8 + 8  # channel id, sequence, log time, publish time
_FIELD_ERRORS: Final = (struct.error, UnicodeDecodeError, IndexError, ValueError)


class CutError(Exception):
    """The file ends early at byte ``offset``; ``problem`` says where."""

    def __init__(self, offset: int, problem: str) -> None:
        super().__init__(problem)
        self.offset = offset
        self.problem = problem


class DamageError(Exception):
    """The record at byte ``offset`` is damaged; ``problem`` says how."""

    def __init__(self, offset: int, problem: str) -> None:
        super().__init__(problem)
        self.offset = offset
        self.problem = problem


class Schema(NamedTuple):
    """A Schema record's id, name and encoding (its data is not needed)."""

    id: int
    name: str
    encoding: str


class Channel(NamedTuple):
    """A Channel record's id, schema id, topic and message encoding."""

    id: int
    schema_id: int
    topic: str
    message_encoding: str


class Attachment(NamedTuple):
    """An Attachment record's name, media type and data; ``intact`` if its CRC agrees."""

    name: str
    media_type: str
    data: bytes
    intact: bool


def ends_intact(buf: Buffer) -> bool:
    """Whether the file ends in a footer record and the closing magic (it was not cut)."""
    size = len(buf)
    return (size >= len(MAGIC) + _TAIL and buf[size - len(MAGIC):] == MAGIC
            and _OP_LEN.unpack_from(buf, size - _TAIL) == (OP_FOOTER, _FOOTER_LENGTH))


def records(buf: Buffer, start: int = len(MAGIC)) -> Iterator[tuple[int, int, bytes]]:
    """``(opcode, offset, body)`` of each top-level record from ``start`` to the footer.

    Raises :class:`CutError` where the file ends early — or :class:`DamageError` instead, if
    the file ends intact (a length that runs past the end was then damaged, not cut).
    """
    size = len(buf)
    intact = ends_intact(buf)
    pos = start
    while True:
        if pos + 9 > size:
            problem = (_NO_FOOTER if pos == size else
                       f"the file is cut off at byte {size}, inside the record at byte {pos}")
            raise (DamageError(pos, "a record runs past the end of the file") if intact
                   else CutError(pos, problem))
        op, length = _OP_LEN.unpack_from(buf, pos)
        end = pos + 9 + length
        if end > size:
            if intact:
                raise DamageError(pos, f"a record of {length} bytes runs past the end of the file")
            raise CutError(pos, f"the file is cut off at byte {size}, inside the record at byte "
                           f"{pos}")
        yield op, pos, buf[pos + 9 : end]
        if op == OP_FOOTER:
            if buf[end : end + len(MAGIC)] != MAGIC:
                raise CutError(end, "the file ends after its footer without the closing MCAP magic")
            return
        pos = end


_NO_FOOTER: Final = (
    "the file ends without the MCAP footer (its writer was killed or is still writing?)"
)


def chunk_records(body: bytes, offset: int) -> bytes:
    """The decompressed records of the Chunk record at byte ``offset``, CRC checked.

    Raises
    ------
    DamageError
        A malformed chunk, a compression that fails or gives the wrong size, a CRC that
        disagrees, or a compression other than zstd, lz4 (if installed) or none.
    """
    compression, packed, size, crc = _chunk_parts(body, offset)
    data = _decompress(compression, packed, size, offset)
    _check_size_crc(len(data), size, crc, zlib.crc32(data) if crc else 0, offset)
    return data


CHECK_BUFFER: Final = 1 << 18
"""Bytes :func:`check_chunk` decompresses at a time: a buffer that stays in the cache."""


def check_chunk(body: bytes, offset: int) -> None:
    """Check the Chunk record at byte ``offset`` as :func:`chunk_records` does (the same
    errors), without keeping its records: a zstd chunk is decompressed ``CHECK_BUFFER``
    bytes at a time into one buffer, its CRC computed as it goes.

    For a reader that needs none of a chunk's records (a recording read from its block):
    the whole of an hour's chunks, 21.5 MB decompressed, is 5,000 pages of fresh memory
    that the kernel must map (half the read's CPU), where one buffer stays in the cache.
    A frame that declares a size other than the chunk's is refused unread; one that does not
    declare its size, as soon as it decompresses past the chunk's.
    """
    compression, packed, size, crc = _chunk_parts(body, offset)
    if compression != "zstd":
        chunk_records(body, offset)
        return
    import zstandard  # noqa: PLC0415  (only files with zstd chunks need it)

    buffer = bytearray(CHECK_BUFFER)
    view = memoryview(buffer)
    total = running = 0
    try:
        declared = zstandard.frame_content_size(packed)  # −1: the frame does not say
        if declared >= 0 and declared != size:
            _check_size_crc(declared, size, crc, running, offset)
        with zstandard.ZstdDecompressor().stream_reader(packed) as reader:
            while got := reader.readinto(buffer):
                total += got
                if total > size:  # never decompress a damaged chunk's runaway frame whole
                    raise DamageError(offset, f"a chunk that decompresses to more than {size}"
                                      " bytes")
                if crc:
                    running = zlib.crc32(view[:got], running)
    except (zstandard.ZstdError, MemoryError) as exc:
        raise DamageError(offset, f"a zstd chunk that does not decompress ({exc})") from None
    _check_size_crc(total, size, crc, running, offset)


def data_crc_agrees(buf: Buffer, offset: int, body: bytes) -> bool:
    """Whether the Data End record at byte ``offset`` carries a data-section CRC that the
    file's bytes before it agree with (the MCAP spec, "Data End": the CRC-32 of every byte
    from the magic to the record, 0 for none). False for none, or a malformed record.

    The bytes of every chunk as written, compressed: where it agrees, the chunks'
    own CRCs over their decompressed records can only agree too (a chance of 2⁻³² that a
    damaged file passes), at a tenth of the work of decompressing them to see.
    """
    if len(body) < 4:
        return False
    crc: int = _U32.unpack_from(body)[0]
    if not crc:
        return False
    with memoryview(buf) as whole, whole[:offset] as data:
        found: int = zlib.crc32(data)
    return found == crc


def _chunk_parts(body: bytes, offset: int) -> tuple[str, memoryview, int, int]:
    """A Chunk record's compression, compressed records (a view of ``body``: no copy),
    uncompressed size and CRC."""
    try:
        _, _, size, crc = _CHUNK_HEAD.unpack_from(body)
        compression, pos = _string(body, _CHUNK_HEAD.size)
        (length,) = _U64.unpack_from(body, pos)
    except _FIELD_ERRORS:
        raise DamageError(offset, "a malformed chunk record") from None
    pos += 8
    if pos + length != len(body):
        raise DamageError(offset, "a chunk whose records' length disagrees with the record's")
    return compression, memoryview(body)[pos:], size, crc


def _check_size_crc(got: int, size: int, crc: int, found: int, offset: int) -> None:
    """A decompressed chunk of ``got`` bytes and CRC ``found`` against its record's."""
    if got != size:
        raise DamageError(offset, f"a chunk that decompresses to {got} bytes, not {size}")
    if crc and found != crc:
        raise DamageError(offset, "a chunk that fails its CRC check")


def _decompress(compression: str, data: memoryview, size: int, offset: int) -> bytes:
    if compression == "":
        return bytes(data)
    if compression == "zstd":
        import zstandard  # noqa: PLC0415  (only files with zstd chunks need it)

        failures: tuple[type[Exception], ...] = (zstandard.ZstdError, MemoryError)
        decompress = zstandard.ZstdDecompressor().decompress
    elif compression == "lz4":
        try:
            import lz4.frame  # type: ignore[import-untyped,unused-ignore]  # noqa: PLC0415
        except ImportError:
            raise DamageError(offset, "an lz4 chunk (install lz4 to read it)") from None
        failures, decompress = (RuntimeError, ValueError, MemoryError), lz4.frame.decompress
    else:
        raise DamageError(offset, f"a chunk compressed with {compression!r}, not a known "
                          "compression")
    try:
        out: bytes = decompress(data, max_output_size=size) if compression == "zstd" else (
            decompress(data))
    except failures as exc:
        raise DamageError(offset, f"a {compression} chunk that does not decompress ({exc})"
                          ) from None
    return out


def inner_records(data: bytes, offset: int) -> Iterator[tuple[int, bytes]]:
    """``(opcode, body)`` of each record inside a chunk (``offset``: the chunk's, for errors)."""
    pos, size = 0, len(data)
    while pos < size:
        if pos + 9 > size:
            raise DamageError(offset, "a chunk whose last record is cut short")
        op, length = _OP_LEN.unpack_from(data, pos)
        end = pos + 9 + length
        if end > size:
            raise DamageError(offset, "a chunk with a record that runs past its end")
        yield op, data[pos + 9 : end]
        pos = end


def chunk_messages(data: bytes, offset: int, wanted: Container[int], declared: Container[int],
                   out: list[bytes], other: Callable[[int, bytes], object]) -> None:
    """Walk a chunk's records: payloads of messages on ``wanted`` channel ids go onto
    ``out``, every record that is not a message to ``other(opcode, body)`` as met (so a
    Channel record can add to ``wanted`` before its messages); other messages are dropped.

    The inner loop of reading a recording without its block, a few operations a record.

    Raises
    ------
    DamageError
        A record that overruns the chunk, or a message on a channel not ``declared``.
    """
    unpack, head = _OP_LEN.unpack_from, _U16.unpack_from
    pos, size = 0, len(data)
    append = out.append
    while pos < size:
        if pos + 9 > size:
            raise DamageError(offset, "a chunk whose last record is cut short")
        op, length = unpack(data, pos)
        end = pos + 9 + length
        if end > size:
            raise DamageError(offset, "a chunk with a record that runs past its end")
        if op != OP_MESSAGE:
            other(op, data[pos + 9 : end])
        elif length < _MESSAGE_HEAD:
            raise DamageError(offset, "a chunk with a malformed message record")
        else:
            cid = head(data, pos + 9)[0]
            if cid in wanted:
                append(data[pos + 9 + _MESSAGE_HEAD : end])
            elif cid not in declared:
                raise DamageError(offset, f"a message on undeclared channel id {cid}")
        pos = end


def message_channel(body: bytes, offset: int) -> tuple[int, bytes]:
    """A Message record's channel id and payload."""
    if len(body) < _MESSAGE_HEAD:
        raise DamageError(offset, "a malformed message record")
    return _U16.unpack_from(body)[0], body[_MESSAGE_HEAD:]


def header_profile(body: bytes, offset: int) -> str:
    """The profile of a Header record."""
    return _parse(offset, "header", lambda: _string(body, 0)[0])


def schema(body: bytes, offset: int) -> Schema:
    """A Schema record's id, name and encoding."""
    def parse() -> Schema:
        (sid,) = _U16.unpack_from(body)
        name, pos = _string(body, 2)
        encoding, _ = _string(body, pos)
        return Schema(sid, name, encoding)

    return _parse(offset, "schema", parse)


def channel(body: bytes, offset: int) -> Channel:
    """A Channel record's id, schema id, topic and message encoding."""
    def parse() -> Channel:
        cid, sid = struct.unpack_from("<HH", body)
        topic, pos = _string(body, 4)
        encoding, _ = _string(body, pos)
        return Channel(cid, sid, topic, encoding)

    return _parse(offset, "channel", parse)


def metadata(body: bytes, offset: int) -> tuple[str, dict[str, str]]:
    """A Metadata record's name and key-value pairs."""
    def parse() -> tuple[str, dict[str, str]]:
        name, pos = _string(body, 0)
        (length,) = _U32.unpack_from(body, pos)
        pos += 4
        end = pos + length
        if end > len(body):
            raise ValueError("map overruns the record")
        pairs = {}
        while pos < end:
            key, pos = _string(body, pos)
            pairs[key], pos = _string(body, pos)
        return name, pairs

    return _parse(offset, "metadata", parse)


def attachment(body: bytes, offset: int) -> Attachment:
    """An Attachment record; ``intact`` if its CRC (over the record before it) agrees or is 0."""
    def parse() -> Attachment:
        name, pos = _string(body, 16)  # after log time and create time
        media_type, pos = _string(body, pos)
        (length,) = _U64.unpack_from(body, pos)
        pos += 8
        if pos + length + 4 != len(body):
            raise ValueError("data length disagrees with the record's")
        (crc,) = _U32.unpack_from(body, pos + length)
        intact = crc == 0 or zlib.crc32(memoryview(body)[: pos + length]) == crc
        return Attachment(name, media_type, body[pos : pos + length], intact)

    return _parse(offset, "attachment", parse)


def _parse(offset: int, what: str, parse: Callable[[], _T]) -> _T:
    try:
        return parse()
    except _FIELD_ERRORS:
        raise DamageError(offset, f"a malformed {what} record") from None


def _string(body: bytes, pos: int) -> tuple[str, int]:
    """A length-prefixed UTF-8 string at ``pos`` and the position after it."""
    (length,) = _U32.unpack_from(body, pos)
    pos += 4
    if pos + length > len(body):
        raise ValueError("string overruns the record")
    return bytes(body[pos : pos + length]).decode(), pos + length


# -- writing many messages at once --------------------------------------------------------------

_MESSAGE_RECORD: Final = struct.Struct("<BQHIQQ")  # opcode, length, then the message head


class _WriterParts(NamedTuple):
    """What :func:`add_messages` touches inside an ``mcap.writer.Writer`` (mcap 1.x)."""

    builder: Any  # mcap._chunk_builder.ChunkBuilder
    statistics: Any  # mcap.records.Statistics
    chunk_size: int
    finalize: Callable[[], None]


def _writer_parts(writer: Any) -> _WriterParts | None:
    """The chunking internals of an mcap 1.x ``Writer``, or None if they are not those."""
    try:
        builder = writer._Writer__chunk_builder
        parts = _WriterParts(builder, writer._Writer__statistics,
                             int(writer._Writer__chunk_size),
                             writer._Writer__finalize_chunk)
        builder.record_writer.write, builder.message_indices.get  # noqa: B018
        builder.num_messages, builder.message_start_time, builder.message_end_time  # noqa: B018
        parts.statistics.channel_message_counts, parts.statistics.message_count  # noqa: B018
    except AttributeError:
        return None
    return parts


@functools.cache
def _packed_index() -> type[Any]:
    """mcap's ``MessageIndex`` whose ``write`` packs its entries in one call instead of two
    ``write8`` a message (the same bytes: little-endian uint64 log time, offset)."""
    from mcap.opcode import Opcode  # noqa: PLC0415  (writers only)
    from mcap.records import MessageIndex  # noqa: PLC0415

    class PackedMessageIndex(MessageIndex):
        def write(self, stream: Any) -> None:
            stream.start_record(Opcode.MESSAGE_INDEX)
            stream.write2(self.channel_id)
            stream.write4(len(self.records) * 16)
            stream.write(struct.pack(f"<{2 * len(self.records)}Q",
                                     *itertools.chain.from_iterable(self.records)))
            stream.finish_record()

    return PackedMessageIndex


def add_messages(writer: Any, channel_id: int, log_times: list[int], datas: list[bytes]) -> None:
    """``writer.add_message(channel_id, t, data, t)`` for each (t, data), the same bytes.

    The mcap library's ``add_message`` costs about 4 µs a message in Python; a recording of
    an hour has 100,000 of them. This appends the message records of a whole batch to the
    open chunk in one write and updates the chunk's message index, the chunk's and the
    file's times and counts as ``add_message`` does, finishing a chunk where it would (once
    the chunk passes the writer's chunk size). A writer whose internals are not mcap 1.x's
    gets the messages one by one (the tests check the fast path is the one taken).
    """
    parts = _writer_parts(writer)
    if parts is None:
        for t, data in zip(log_times, datas, strict=True):
            writer.add_message(channel_id, t, data, t)
        return
    k, n = 0, len(datas)
    while k < n:
        k = _add_to_chunk(parts, channel_id, log_times, datas, k)
        if parts.builder.count > parts.chunk_size:
            parts.finalize()


def _add_to_chunk(parts: _WriterParts, channel_id: int, log_times: list[int],
                  datas: list[bytes], first: int) -> int:
    """Append messages from ``first`` on to the open chunk, up to the one that takes it past
    the chunk size (as ``add_message`` would, which then finishes the chunk); the index
    after the last one appended."""
    builder, stats = parts.builder, parts.statistics
    index = builder.message_indices.get(channel_id)
    if not index:
        index = builder.message_indices[channel_id] = _packed_index()(channel_id=channel_id,
                                                                      records=[])
    sizes = [9 + _MESSAGE_HEAD + len(data) for data in datas[first:]]
    ends = list(itertools.accumulate(sizes, initial=builder.count))  # each record's start
    past = bisect.bisect_right(ends, parts.chunk_size, 1)  # the first record ending past it
    end = first + min(past, len(sizes))
    times = log_times[first:end]
    index.records.extend(zip(times, ends, strict=False))
    pack = _MESSAGE_RECORD.pack
    chunks: list[bytes] = [b""] * (2 * len(times))
    chunks[0::2] = [pack(OP_MESSAGE, size - 9, channel_id, 0, t, t)
                    for size, t in zip(sizes, times, strict=False)]
    chunks[1::2] = datas[first:end]
    builder.record_writer.write(b"".join(chunks))
    low, high = min(times), max(times)
    builder.message_start_time = low if builder.num_messages == 0 else min(
        builder.message_start_time, low)
    builder.message_end_time = max(builder.message_end_time, high)
    builder.num_messages += end - first
    stats.message_start_time = low if stats.message_count == 0 else min(
        stats.message_start_time, low)
    stats.message_end_time = max(stats.message_end_time, high)
    stats.channel_message_counts[channel_id] += end - first
    stats.message_count += end - first
    return end
