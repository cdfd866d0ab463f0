"""Walk an MCAP file's top-level records, check its integrity, and index the records in chunks.

Generic MCAP (no ROS or clip knowledge). The whole file is read into memory: clips are a few MB.
Integrity problems are collected, not raised, so that ``validate`` can report each with its id;
``fatal`` ones mean the messages cannot be read. Record bodies are parsed with the ``mcap``
package's record classes; the checks (CRCs, lengths, summary) and the chunk index are ours, since
``mcap`` only checks CRCs on request and builds a Python object per message.
"""

from __future__ import annotations

import io
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    Schema,
    Statistics,
)

MAGIC = b"\x89MCAP0\r\n"
RECORD_HEADER = 9  # opcode u8 + length u64
MESSAGE_HEADER = 22  # channel_id u16, sequence u32, log_time u64, publish_time u64


@dataclass(frozen=True)
class Problem:
    """An integrity problem: stable id, message, byte offset; fatal = messages cannot be read."""

    id: str
    message: str
    offset: int | None = None
    fatal: bool = False


@dataclass
class MessageTable:
    """Messages of one decompressed chunk, as arrays (N,) in file order."""

    buf: np.ndarray  # (bytes,) uint8 view of the chunk records
    channel_id: np.ndarray  # uint16
    log_time: np.ndarray  # int64 ns
    data_offset: np.ndarray  # int64, into buf
    data_length: np.ndarray  # int64
    other_offsets: np.ndarray  # int64, starts of the chunk's non-message records (schemas, channels)


@dataclass
class ChunkData:
    offset: int  # of the chunk record in the file
    message_start_time: int
    message_end_time: int
    records: bytes  # decompressed chunk records
    table: MessageTable | None = None  # its messages, indexed once by scan()


@dataclass
class McapScan:
    path: Path
    size: int
    header: Header | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    chunks: list[ChunkData] = field(default_factory=list)
    metadata: list[Metadata] = field(default_factory=list)
    attachments: list[Attachment] = field(default_factory=list)
    statistics: Statistics | None = None
    chunk_indexes: list[ChunkIndex] = field(default_factory=list)
    footer: Footer | None = None
    has_summary: bool = False
    unchunked_messages: int = 0
    problems: list[Problem] = field(default_factory=list)

    @property
    def fatal(self) -> Problem | None:
        return next((p for p in self.problems if p.fatal), None)

    def metadata_record(self, name: str) -> dict[str, str] | None:
        """The last metadata record with this name (rosbag2 may write one twice)."""
        found = [m.metadata for m in self.metadata if m.name == name]
        return found[-1] if found else None

    def topic_channels(self, topic: str) -> list[Channel]:
        return [c for c in self.channels.values() if c.topic == topic]

    def schema_of(self, channel: Channel) -> Schema | None:
        return self.schemas.get(channel.schema_id)


def _parse(cls, body: memoryview):
    return cls.read(ReadDataStream(io.BytesIO(body)))


def scan(path: str | Path) -> McapScan:
    """Read and check ``path``: magic, record framing, CRCs (chunk, attachment, data, summary)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        s = McapScan(path, 0)
        s.problems.append(Problem("container.unreadable", f"cannot read the file ({exc.strerror})", fatal=True))
        return s
    s = McapScan(path, len(data))
    view = memoryview(data)
    if len(data) < 2 * len(MAGIC) or data[: len(MAGIC)] != MAGIC:
        s.problems.append(Problem("container.not_mcap", "not an MCAP file (no MCAP magic at the start)", 0, True))
        return s
    pos = len(MAGIC)
    in_summary = False
    while True:
        if pos + RECORD_HEADER > len(data):
            s.problems.append(
                Problem(
                    "container.truncated",
                    f"file ends at byte {len(data)} inside a record header, before the footer: truncated",
                    pos,
                    True,
                )
            )
            return s
        opcode = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        body_start = pos + RECORD_HEADER
        if body_start + length > len(data):
            s.problems.append(
                Problem(
                    "container.truncated",
                    f"record at byte {pos} (opcode {opcode:#04x}) claims {length} bytes but the file ends "
                    f"{len(data) - body_start} bytes later: truncated or corrupt",
                    pos,
                    True,
                )
            )
            return s
        body = view[body_start : body_start + length]
        try:
            if _record(s, opcode, body, pos, data, in_summary):
                break  # footer
        except (McapError, struct.error, UnicodeDecodeError, ValueError, EOFError) as exc:
            if in_summary and opcode != Opcode.FOOTER:  # the data section is intact: report, read on
                s.problems.append(
                    Problem(
                        "container.summary_corrupt",
                        f"summary record at byte {pos} (opcode {opcode:#04x}) does not parse: {exc}",
                        pos,
                    )
                )
                pos = body_start + length
                continue
            s.problems.append(
                Problem(
                    "container.bad_record",
                    f"record at byte {pos} (opcode {opcode:#04x}) does not parse: {exc}",
                    pos,
                    True,
                )
            )
            return s
        if opcode == Opcode.DATA_END:
            in_summary = True
        pos = body_start + length
    end = pos + RECORD_HEADER + 20
    if data[end : end + len(MAGIC)] != MAGIC:
        s.problems.append(Problem("container.truncated", "no MCAP magic after the footer: truncated", end, True))
    elif end + len(MAGIC) != len(data):
        s.problems.append(
            Problem("container.trailing_bytes", f"{len(data) - end - len(MAGIC)} bytes after the end magic", end)
        )
    _check_summary(s, data, pos)
    return s


def _record(s: McapScan, opcode: int, body: memoryview, pos: int, data: bytes, in_summary: bool) -> bool:
    if opcode == Opcode.HEADER:
        s.header = _parse(Header, body)
    elif opcode == Opcode.SCHEMA:
        sch = _parse(Schema, body)
        s.schemas.setdefault(sch.id, sch)
    elif opcode == Opcode.CHANNEL:
        ch = _parse(Channel, body)
        s.channels.setdefault(ch.id, ch)
    elif opcode == Opcode.MESSAGE:
        s.unchunked_messages += 1
    elif opcode == Opcode.CHUNK:
        _chunk(s, _parse(Chunk, body), pos)
    elif opcode == Opcode.METADATA:
        s.metadata.append(_parse(Metadata, body))
    elif opcode == Opcode.ATTACHMENT:
        att = _parse(Attachment, body)
        (crc,) = struct.unpack_from("<I", body, len(body) - 4)
        if crc != 0 and crc != zlib.crc32(body[:-4]):
            s.problems.append(Problem("container.attachment_crc", f"attachment '{att.name}' fails its CRC", pos))
        s.attachments.append(att)
    elif opcode == Opcode.STATISTICS:
        s.statistics = _parse(Statistics, body)
    elif opcode == Opcode.CHUNK_INDEX:
        s.chunk_indexes.append(_parse(ChunkIndex, body))
    elif opcode == Opcode.DATA_END:
        end = _parse(DataEnd, body)
        if end.data_section_crc != 0 and end.data_section_crc != zlib.crc32(data[:pos]):
            s.problems.append(Problem("container.data_crc", "data section fails its CRC (DataEnd record)", pos))
    elif opcode == Opcode.FOOTER:
        s.footer = _parse(Footer, body)
        return True
    return False


def _chunk(s: McapScan, chunk: Chunk, pos: int) -> None:
    try:
        if chunk.compression == "zstd":
            import zstandard

            records = zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=chunk.uncompressed_size)
        elif chunk.compression == "lz4":
            import lz4.frame

            records = lz4.frame.decompress(chunk.data)
        elif chunk.compression == "":
            records = bytes(chunk.data)
        else:
            s.problems.append(
                Problem(
                    "container.compression",
                    f"chunk at byte {pos}: unknown compression '{chunk.compression}'",
                    pos,
                    True,
                )
            )
            return
    except Exception as exc:  # zstandard.ZstdError, RuntimeError from lz4: the library's own types
        s.problems.append(
            Problem("container.chunk_corrupt", f"chunk at byte {pos} does not decompress ({exc})", pos, True)
        )
        return
    if len(records) != chunk.uncompressed_size:
        s.problems.append(
            Problem(
                "container.chunk_corrupt",
                f"chunk at byte {pos} decompresses to {len(records)} bytes, its header says {chunk.uncompressed_size}",
                pos,
                True,
            )
        )
        return
    if chunk.uncompressed_crc != 0 and zlib.crc32(records) != chunk.uncompressed_crc:
        s.problems.append(
            Problem("container.chunk_crc", f"chunk at byte {pos} fails its CRC: the data is corrupt", pos, True)
        )
        return
    data = ChunkData(pos, chunk.message_start_time, chunk.message_end_time, records)
    try:
        data.table = message_table(data)
        _chunk_definitions(s, data)
    except (McapError, struct.error, UnicodeDecodeError, ValueError, EOFError) as exc:
        s.problems.append(Problem("container.chunk_records", f"chunk at byte {pos}: {exc}", pos, True))
        return
    s.chunks.append(data)


def _chunk_definitions(s: McapScan, chunk: ChunkData) -> None:
    """Schema and channel records inside a chunk (the Python writer puts them there)."""
    buf = chunk.records
    view = memoryview(buf)
    for off in chunk.table.other_offsets.tolist():
        opcode = buf[off]
        if opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
            (length,) = struct.unpack_from("<Q", buf, off + 1)
            body = view[off + RECORD_HEADER : off + RECORD_HEADER + length]
            if opcode == Opcode.SCHEMA:
                sch = _parse(Schema, body)
                s.schemas.setdefault(sch.id, sch)
            else:
                ch = _parse(Channel, body)
                s.channels.setdefault(ch.id, ch)


def _check_summary(s: McapScan, data: bytes, footer_pos: int) -> None:
    f = s.footer
    if f is None:
        return
    s.has_summary = f.summary_start != 0
    if f.summary_crc != 0:
        start = f.summary_start if f.summary_start else footer_pos
        if zlib.crc32(data[start : footer_pos + RECORD_HEADER + 16]) != f.summary_crc:
            s.problems.append(Problem("container.summary_crc", "summary section fails its CRC (footer)", start))
    if not s.has_summary:
        s.problems.append(Problem("container.no_summary", "no summary section (no statistics or chunk index)"))
        return
    if s.statistics is not None:
        counted = sum(len(c.table.channel_id) for c in s.chunks) + s.unchunked_messages
        if s.statistics.message_count != counted:
            s.problems.append(
                Problem(
                    "container.statistics",
                    f"statistics say {s.statistics.message_count} messages, the file holds {counted}",
                )
            )
    offsets = {c.offset for c in s.chunks}
    for ci in s.chunk_indexes:
        if ci.chunk_start_offset not in offsets:
            s.problems.append(
                Problem(
                    "container.chunk_index",
                    f"chunk index points to byte {ci.chunk_start_offset}, where no valid chunk starts",
                )
            )
            break


# ---------------------------------------------------------------- chunk records, vectorised


def _header_at(buf: bytes, pos: int) -> tuple[int, int, int]:
    """(opcode, record length, channel id or -1) of the record at pos."""
    opcode = buf[pos]
    (length,) = struct.unpack_from("<Q", buf, pos + 1)
    ch = struct.unpack_from("<H", buf, pos + RECORD_HEADER)[0] if opcode == Opcode.MESSAGE and length >= 2 else -1
    return opcode, length, ch


def _periodic_run(arr: np.ndarray, buf: bytes, pos: int, max_period: int = 4) -> tuple[np.ndarray, int] | None:
    """Offsets of a run of records that repeat with a fixed pattern from ``pos``, and its end.

    Reads a few record headers, finds the shortest repeating pattern (e.g. JointState, TF), then
    checks every repetition's record headers (opcode, length, channel) at once. Exact: a row whose
    headers all match has its records at exactly the pattern's offsets.
    """
    heads, p = [], pos
    while len(heads) < 2 * max_period and p + RECORD_HEADER + 2 <= len(buf):
        h = _header_at(buf, p)
        heads.append((p, h))
        p += RECORD_HEADER + h[1]
        if p > len(buf):
            heads.pop()
            break
    for period in range(1, max_period + 1):
        if len(heads) < 2 * period:
            break
        if any(heads[i][1] != heads[i + period][1] for i in range(len(heads) - period)):
            continue
        if any(heads[i][1][1] < 2 for i in range(period)):
            return None
        rel = np.array([heads[i][0] - pos for i in range(period)], dtype=np.int64)
        span = heads[period][0] - pos
        rows = (len(buf) - pos) // span
        if rows < 2:
            return None
        table = arr[pos : pos + rows * span].reshape(rows, span)
        cols = np.concatenate([r + np.arange(RECORD_HEADER + 2) for r in rel])
        keys = table[:, cols]
        good = np.all(keys == keys[0], axis=1)
        n_good = rows if good.all() else int(np.argmin(good))
        if n_good < 2:
            return None
        offsets = (pos + span * np.arange(n_good, dtype=np.int64)[:, None] + rel[None, :]).ravel()
        return offsets, pos + n_good * span
    return None


def _walk(buf: bytes, pos: int, count: int) -> list[int]:
    """Starts of up to ``count`` complete records from ``pos``."""
    out = []
    while len(out) < count and pos + RECORD_HEADER <= len(buf):
        (length,) = struct.unpack_from("<Q", buf, pos + 1)
        if pos + RECORD_HEADER + length > len(buf):
            break
        out.append(pos)
        pos += RECORD_HEADER + length
    return out


def record_offsets(buf: bytes) -> np.ndarray:
    """Start offsets (int64) of the records in a decompressed chunk, in order."""
    arr = np.frombuffer(buf, dtype=np.uint8)
    parts: list[np.ndarray] = []
    pos = 0
    n = len(buf)
    while pos < n:
        run = _periodic_run(arr, buf, pos)
        if run is not None:
            parts.append(run[0])
            pos = run[1]
            continue
        heads = _walk(buf, pos, 8)  # no pattern here: step over a few records one by one
        if heads:
            parts.append(np.array(heads, dtype=np.int64))
            pos = heads[-1] + RECORD_HEADER + struct.unpack_from("<Q", buf, heads[-1] + 1)[0]
            continue
        if pos + RECORD_HEADER > n:
            raise McapError(f"chunk records end inside a record header at byte {pos}")
        (length,) = struct.unpack_from("<Q", buf, pos + 1)
        if pos + RECORD_HEADER + length > n:
            raise McapError(f"chunk record at byte {pos} runs past the chunk end")
        parts.append(np.array([pos], dtype=np.int64))
        pos += RECORD_HEADER + length
    return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)


def _gather_uint(arr: np.ndarray, offsets: np.ndarray, nbytes: int, dtype: str) -> np.ndarray:
    idx = offsets[:, None] + np.arange(nbytes)
    return np.ascontiguousarray(arr[idx]).view(dtype).ravel()


def message_table(chunk: ChunkData) -> MessageTable:
    """The messages of a chunk as arrays (no Python object per message)."""
    buf = chunk.records
    arr = np.frombuffer(buf, dtype=np.uint8)
    every = record_offsets(buf)
    is_message = arr[every] == Opcode.MESSAGE
    off, other = every[is_message], every[~is_message]
    length = _gather_uint(arr, off + 1, 8, "<u8").astype(np.int64)
    if np.any(length < MESSAGE_HEADER):
        raise McapError("message record shorter than its header")
    body = off + RECORD_HEADER
    return MessageTable(
        buf=arr,
        channel_id=_gather_uint(arr, body, 2, "<u2"),
        log_time=_gather_uint(arr, body + 6, 8, "<u8").astype(np.int64),
        data_offset=body + MESSAGE_HEADER,
        data_length=length - MESSAGE_HEADER,
        other_offsets=other,
    )
