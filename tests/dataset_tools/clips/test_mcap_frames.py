"""The vectorised framed-MCAP writer: every index it writes points where it says, checked record
by record with the mcap package's own record parsers."""

from __future__ import annotations

import io
import zlib

import numpy as np
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Chunk, ChunkIndex, Message, MessageIndex, Statistics, SummaryOffset
from mcap.stream_reader import StreamReader

from dataset_tools import Clip, load_clip, save_clip
from dataset_tools.clips.mcap_io import write_clip
from dataset_tools.rotations import quat_from_rpy


def _clip(spec, frames=700):
    t = np.arange(frames) / 50.0
    q = spec.default_pose + 0.2 * np.sin(t[:, None] + np.arange(8))
    quat = quat_from_rpy(np.stack([0.1 * np.sin(t), 0.05 * np.cos(t), 0.01 * t], axis=1))
    return Clip("solo8", spec.joint_names, 50.0, np.round(t * 1e9).astype(np.int64) + 7, q, quat, "trot")


def _write(path, clip, spec, chunk_size):
    """The clip through write_clip with the given chunk size."""
    write_clip(
        path,
        robot="solo8",
        joint_names=clip.joint_names,
        fps=50.0,
        t_ns=clip.t_ns,
        q=clip.q,
        base_quat_xyzw=clip.base_quat_xyzw,
        urdf_text=spec.urdf_text,
        chunk_size=chunk_size,
    )


def test_indexes_statistics_and_summary_offsets_point_at_the_right_records(tmp_path, solo8):
    clip = _clip(solo8)
    path = tmp_path / "c.mcap"
    _write(path, clip, solo8, chunk_size=20_000)
    data = path.read_bytes()
    records = list(StreamReader(io.BytesIO(data), emit_chunks=True).records)
    chunks = [r for r in records if isinstance(r, Chunk)]
    indexes = [r for r in records if isinstance(r, ChunkIndex)]
    assert len(chunks) == len(indexes) > 5
    total = {}
    for chunk, ci in zip(chunks, indexes, strict=True):
        body = zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=chunk.uncompressed_size)
        assert zlib.crc32(body) == chunk.uncompressed_crc and len(body) == ci.uncompressed_size
        assert data[ci.chunk_start_offset] == Opcode.CHUNK
        assert (
            int.from_bytes(data[ci.chunk_start_offset + 1 : ci.chunk_start_offset + 9], "little") + 9 == ci.chunk_length
        )
        assert data[ci.chunk_start_offset + ci.chunk_length] == Opcode.MESSAGE_INDEX
        for ch, off in ci.message_index_offsets.items():
            assert data[off] == Opcode.MESSAGE_INDEX
            n = int.from_bytes(data[off + 1 : off + 9], "little")
            mi = MessageIndex.read(ReadDataStream(io.BytesIO(data[off + 9 : off + 9 + n])))
            assert mi.channel_id == ch
            for log_time, rec_off in mi.records:  # each entry is a message of that channel at that time
                assert body[rec_off] == Opcode.MESSAGE
                ln = int.from_bytes(body[rec_off + 1 : rec_off + 9], "little")
                msg = Message.read(ReadDataStream(io.BytesIO(body[rec_off + 9 : rec_off + 9 + ln])), ln)
                assert (msg.channel_id, msg.log_time) == (ch, log_time)
            total[ch] = total.get(ch, 0) + len(mi.records)
            assert (
                ci.message_start_time
                <= min(t for t, _ in mi.records)
                <= max(t for t, _ in mi.records)
                <= ci.message_end_time
            )
    stats = next(r for r in records if isinstance(r, Statistics))
    assert stats.channel_message_counts == total == {1: 1, 2: 700, 3: 700}
    assert stats.message_count == 1401 and stats.chunk_count == len(chunks)
    assert (stats.message_start_time, stats.message_end_time) == (int(clip.t_ns[0]), int(clip.t_ns[-1]))
    for so in (r for r in records if isinstance(r, SummaryOffset)):
        assert data[so.group_start] == so.group_opcode
    np.testing.assert_array_equal(load_clip(path).q, clip.q)


def test_same_clip_same_bytes_and_many_chunk_sizes_read_back(tmp_path, solo8):
    clip = _clip(solo8, 333)
    save_clip(clip, tmp_path / "a.mcap")
    save_clip(clip, tmp_path / "b.mcap")
    assert (tmp_path / "a.mcap").read_bytes() == (tmp_path / "b.mcap").read_bytes()
    for size in (1, 500, 4096, 1 << 22):
        p = tmp_path / f"c{size}.mcap"
        _write(p, clip, solo8, chunk_size=size)
        back = load_clip(p)
        assert np.array_equal(back.q, clip.q) and np.array_equal(back.base_quat_xyzw, clip.base_quat_xyzw)
