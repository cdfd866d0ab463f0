"""A vectorised MCAP writer for framed data: every frame has one message on each of a few channels,
each channel's payloads of one fixed length (a clip: JointState + TFMessage per frame).

``mcap.writer.Writer`` builds every message record in Python (about 10 us each); here all message
records of a chunk are one (frames, record bytes) numpy array filled column by column, and the
message indexes likewise. The other records (header, schemas, channels, metadata, attachments,
chunk records, summary) are ``mcap.records`` objects, written in the order and with the CRCs and
indexes that ``Writer`` gives them: the output reads the same with every MCAP reader.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

from dataset_tools.clips.mcap_scan import MAGIC, MESSAGE_HEADER, RECORD_HEADER


@dataclass
class LeadMessage:
    """A message before the frames (e.g. /robot_description once at the first frame)."""

    channel_id: int
    log_time: int
    data: bytes
    sequence: int = 0


def _record(rec) -> bytes:
    b = RecordBuilder()
    rec.write(b)
    return bytes(b.end())


def _message_bytes(m: LeadMessage) -> bytes:
    head = np.zeros(
        1, dtype=[("op", "u1"), ("len", "<u8"), ("ch", "<u2"), ("seq", "<u4"), ("lt", "<u8"), ("pt", "<u8")]
    )
    head[0] = (Opcode.MESSAGE, MESSAGE_HEADER + len(m.data), m.channel_id, m.sequence, m.log_time, m.log_time)
    return head.tobytes() + m.data


def frame_records(channel_ids: list[int], rows: list[np.ndarray], t_ns: np.ndarray) -> tuple[np.ndarray, list[int]]:
    """(T, R) uint8: for every frame, one message record per channel (sequence = frame index,
    log and publish time = t_ns), and the byte offset of each channel's record within a row."""
    T = t_ns.shape[0]
    widths = [RECORD_HEADER + MESSAGE_HEADER + r.shape[1] for r in rows]
    out = np.empty((T, sum(widths)), dtype=np.uint8)
    t = np.ascontiguousarray(t_ns, dtype="<u8").view(np.uint8).reshape(T, 8)
    seq = np.arange(T, dtype="<u4").view(np.uint8).reshape(T, 4)
    offsets, c = [], 0
    for ch, r, w in zip(channel_ids, rows, widths, strict=True):
        offsets.append(c)
        out[:, c] = Opcode.MESSAGE
        out[:, c + 1 : c + 9] = np.frombuffer(np.array([w - RECORD_HEADER], "<u8").tobytes(), np.uint8)
        out[:, c + 9 : c + 11] = np.frombuffer(np.array([ch], "<u2").tobytes(), np.uint8)
        out[:, c + 11 : c + 15] = seq
        out[:, c + 15 : c + 23] = t
        out[:, c + 23 : c + 31] = t
        out[:, c + 31 : c + w] = r
        c += w
    return out, offsets


def _message_index(channel_id: int, log_time: np.ndarray, offset: np.ndarray) -> bytes:
    pairs = np.empty((log_time.size, 2), dtype="<u8")
    pairs[:, 0], pairs[:, 1] = log_time, offset
    body = np.array([channel_id], "<u2").tobytes() + np.array([pairs.nbytes], "<u4").tobytes() + pairs.tobytes()
    return bytes([Opcode.MESSAGE_INDEX]) + np.array([len(body)], "<u8").tobytes() + body


class _DataSection:
    """The output stream while the data section is written: its position and the running CRC of
    everything written so far (the DataEnd record's data_section_crc)."""

    def __init__(self, fh) -> None:
        self.fh = fh
        self.pos = 0
        self.crc = 0

    def emit(self, data: bytes) -> int:
        """Write ``data``; returns its offset in the file."""
        start = self.pos
        self.fh.write(data)
        self.crc = zlib.crc32(data, self.crc)
        self.pos += len(data)
        return start


def write_framed_mcap(
    fh,
    *,
    profile: str,
    library: str,
    schemas: list[Schema],
    channels: list[Channel],
    metadata: list[Metadata],
    attachments: list[Attachment],
    lead: list[LeadMessage],
    frame_channels: list[int],
    frame_rows: list[np.ndarray],
    t_ns: np.ndarray,
    chunk_size: int = 1 << 20,
) -> None:
    """Write a whole MCAP file to the binary stream ``fh``: the data section (header, schemas,
    channels, metadata, attachments, zstd chunks each followed by its message indexes), then the
    summary (schemas, channels, statistics, chunk/attachment/metadata indexes, summary offsets),
    the footer with its CRC, and the closing magic. ``frame_rows[k]`` is (T, L_k) uint8: the
    payload of channel ``frame_channels[k]`` at each frame."""
    t_ns = np.asarray(t_ns, dtype=np.int64)
    out = _DataSection(fh)
    out.emit(MAGIC)
    out.emit(_record(Header(profile=profile, library=library)))
    for s in schemas:
        out.emit(_record(s))
    for c in channels:
        out.emit(_record(c))
    metadata_indexes = _write_metadata(out, metadata)
    attachment_indexes = _write_attachments(out, attachments)
    chunk_indexes, counts = _write_chunks(out, channels, lead, frame_channels, frame_rows, t_ns, chunk_size)
    out.emit(_record(DataEnd(data_section_crc=out.crc)))

    all_times = [m.log_time for m in lead] + ([int(t_ns.min()), int(t_ns.max())] if t_ns.shape[0] else [])
    stats = Statistics(
        message_count=sum(counts.values()),
        schema_count=len(schemas),
        channel_count=len(channels),
        attachment_count=len(attachments),
        metadata_count=len(metadata),
        chunk_count=len(chunk_indexes),
        message_start_time=min(all_times) if all_times else 0,
        message_end_time=max(all_times) if all_times else 0,
        channel_message_counts={ch: n for ch, n in counts.items() if n},
    )
    groups = [
        (Opcode.SCHEMA, schemas),
        (Opcode.CHANNEL, channels),
        (Opcode.STATISTICS, [stats]),
        (Opcode.CHUNK_INDEX, chunk_indexes),
        (Opcode.ATTACHMENT_INDEX, attachment_indexes),
        (Opcode.METADATA_INDEX, metadata_indexes),
    ]
    _write_summary(fh, out.pos, groups)


def _write_metadata(out: _DataSection, metadata: list[Metadata]) -> list[MetadataIndex]:
    """The metadata records; returns their indexes."""
    indexes = []
    for m in metadata:
        data = _record(m)
        indexes.append(MetadataIndex(offset=out.emit(data), length=len(data), name=m.name))
    return indexes


def _write_attachments(out: _DataSection, attachments: list[Attachment]) -> list[AttachmentIndex]:
    """The attachment records; returns their indexes."""
    indexes = []
    for a in attachments:
        data = _record(a)
        indexes.append(
            AttachmentIndex(
                offset=out.emit(data),
                length=len(data),
                log_time=a.log_time,
                create_time=a.create_time,
                data_size=len(a.data),
                name=a.name,
                media_type=a.media_type,
            )
        )
    return indexes


def _write_chunks(
    out: _DataSection,
    channels: list[Channel],
    lead: list[LeadMessage],
    frame_channels: list[int],
    frame_rows: list[np.ndarray],
    t_ns: np.ndarray,
    chunk_size: int,
) -> tuple[list[ChunkIndex], dict[int, int]]:
    """The zstd chunks, each followed by its message indexes: the lead messages open the first
    chunk, and every chunk holds as many whole frames as fit in ``chunk_size`` bytes (at least one).
    Returns the chunk indexes and the message count of every channel."""
    import zstandard

    T = t_ns.shape[0]
    rows, offsets = frame_records(frame_channels, frame_rows, t_ns)
    row_bytes = rows.shape[1] if T else 1
    per_chunk = max(1, chunk_size // row_bytes)
    counts = {c.id: 0 for c in channels}
    chunk_indexes = []
    lead_bytes = b"".join(_message_bytes(m) for m in lead)
    starts = list(range(0, T, per_chunk)) or [0]
    cctx = zstandard.ZstdCompressor()
    for k, a in enumerate(starts):
        b = min(a + per_chunk, T)
        lead_here = lead if k == 0 else []
        head = lead_bytes if k == 0 else b""
        body = head + rows[a:b].tobytes()
        if not body:
            continue
        times = t_ns[a:b]
        chunk_times = [m.log_time for m in lead_here] + ([int(times.min()), int(times.max())] if b > a else [])
        compressed = cctx.compress(body)
        chunk = _record(
            Chunk(
                compression="zstd",
                data=compressed,
                message_start_time=min(chunk_times),
                message_end_time=max(chunk_times),
                uncompressed_crc=zlib.crc32(body),
                uncompressed_size=len(body),
            )
        )
        chunk_start = out.emit(chunk)
        index_start = out.pos
        row_starts = len(head) + np.arange(b - a, dtype=np.int64) * row_bytes
        index_offsets = _write_message_indexes(out, lead_here, frame_channels, times, row_starts, offsets, counts)
        chunk_indexes.append(
            ChunkIndex(
                message_start_time=min(chunk_times),
                message_end_time=max(chunk_times),
                chunk_start_offset=chunk_start,
                chunk_length=len(chunk),
                message_index_offsets=index_offsets,
                message_index_length=out.pos - index_start,
                compression="zstd",
                compressed_size=len(compressed),
                uncompressed_size=len(body),
            )
        )
    return chunk_indexes, counts


def _write_message_indexes(
    out: _DataSection,
    lead: list[LeadMessage],
    frame_channels: list[int],
    times: np.ndarray,
    row_starts: np.ndarray,
    record_offsets: list[int],
    counts: dict[int, int],
) -> dict[int, int]:
    """One chunk's message indexes, one per channel with messages in the chunk (the lead
    messages' channels first, then the frame channels): each message's log time and offset in the
    chunk, for the ``lead`` messages that open the chunk and the frames at ``times`` whose rows
    start at ``row_starts``. Adds the messages to ``counts``; returns each index's file offset."""
    lead_pos, p = {}, 0
    for m in lead:
        lead_pos.setdefault(m.channel_id, []).append((m.log_time, p))
        p += RECORD_HEADER + MESSAGE_HEADER + len(m.data)
    index_offsets = {}
    for ch in dict.fromkeys([m.channel_id for m in lead] + list(frame_channels)):
        lt, off = [], []
        if ch in lead_pos:
            lt += [x[0] for x in lead_pos[ch]]
            off += [x[1] for x in lead_pos[ch]]
        lt_arr, off_arr = np.array(lt, dtype=np.int64), np.array(off, dtype=np.int64)
        if ch in frame_channels and len(times):
            j = frame_channels.index(ch)
            lt_arr = np.r_[lt_arr, times]
            off_arr = np.r_[off_arr, row_starts + record_offsets[j]]
        if lt_arr.size == 0:
            continue
        counts[ch] += int(lt_arr.size)
        index_offsets[ch] = out.emit(_message_index(ch, lt_arr, off_arr))
    return index_offsets


def _write_summary(fh, summary_start: int, groups: list[tuple[int, list]]) -> None:
    """The summary section at file offset ``summary_start`` (each group's records, then one
    summary offset record per group), the footer with the summary CRC, and the closing magic."""
    summary = bytearray()
    group_offsets = []
    for opcode, records in groups:
        start = len(summary)
        for r in records:
            summary.extend(_record(r))
        group_offsets.append(
            SummaryOffset(group_opcode=opcode, group_start=summary_start + start, group_length=len(summary) - start)
        )
    summary_offset_start = summary_start + len(summary)
    for g in group_offsets:
        summary.extend(_record(g))
    footer_head = bytes([Opcode.FOOTER]) + np.array([20, summary_start, summary_offset_start], "<u8").tobytes()
    summary_crc = zlib.crc32(footer_head, zlib.crc32(bytes(summary)))
    fh.write(bytes(summary))
    fh.write(
        _record(Footer(summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=summary_crc))
    )
    fh.write(MAGIC)
