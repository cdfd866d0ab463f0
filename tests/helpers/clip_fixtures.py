"""Synthetic Solo8 clips with known content, and byte-level editing of MCAP files for bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap.writer import Writer

import robots
from dataset_tools import Clip
from dataset_tools.rotations import quat_from_rpy

PROVENANCE = {
    "licence": "CC0-1.0",
    "converter": "tests.clip_fixtures",
    "converter_version": "1",
    "source": {
        "format": "synthetic",
        "file": "trot.csv",
        "sha256": "0" * 64,
        "parameters": {"gait_hz": 2.0},
        "time_range_s": [0.0, 4.0],
    },
    "quality": {"max_ik_residual_m": 0.0012, "notes": "généré"},
}


def trot_arrays(frames: int = 200, fps: float = 50.0, t0_ns: int = 0):
    """(t_ns, q, quat): a trot-like gait inside the validation limits, small base roll/pitch."""
    spec = robots.load("solo8")
    t = np.arange(frames) / fps
    phase = 2 * np.pi * 2.0 * t  # 2 Hz stride
    legs = np.array([0.0, np.pi, np.pi, 0.0])  # FL, FR, HL, HR: diagonal pairs in phase
    q = np.tile(spec.default_pose, (frames, 1))
    for k, off in enumerate(legs):
        q[:, 2 * k] += 0.3 * np.sin(phase + off)
        q[:, 2 * k + 1] += 0.4 * np.cos(phase + off)
    rpy = np.stack([0.05 * np.sin(phase), 0.03 * np.cos(phase), 0.2 * t], axis=1)
    quat = quat_from_rpy(rpy)
    t_ns = t0_ns + np.round(t * 1e9).astype(np.int64)
    return t_ns, q, quat


def trot_clip(frames: int = 200, fps: float = 50.0, skill: str | None = "trot", meta: dict | None = None) -> Clip:
    t_ns, q, quat = trot_arrays(frames, fps)
    spec = robots.load("solo8")
    return Clip(
        "solo8", spec.joint_names, fps, t_ns, q, quat, skill=skill, meta=dict(PROVENANCE) if meta is None else meta
    )


def rewrite_mcap(src: Path, dst: Path, *, profile: str | None = None, drop_topics: tuple[str, ...] = ()) -> None:
    """Copy an MCAP file record by record with the ``mcap`` library (independent of our writer),
    changing its profile or leaving topics out."""
    with open(src, "rb") as fh:
        reader = make_reader(fh)
        header = reader.get_header()
        summary = reader.get_summary()
        with open(dst, "wb") as out:
            w = Writer(out)
            w.start(profile=header.profile if profile is None else profile, library=header.library)
            schema_ids = {sid: w.register_schema(s.name, s.encoding, s.data) for sid, s in summary.schemas.items()}
            chan_ids = {}
            for cid, ch in summary.channels.items():
                if ch.topic not in drop_topics:
                    chan_ids[cid] = w.register_channel(
                        ch.topic, ch.message_encoding, schema_ids[ch.schema_id], ch.metadata
                    )
            for m in reader.iter_metadata():
                w.add_metadata(m.name, m.metadata)
            for a in reader.iter_attachments():
                w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
            for _, ch, msg in reader.iter_messages(log_time_order=False):
                if ch.id in chan_ids:
                    w.add_message(chan_ids[ch.id], msg.log_time, msg.data, msg.publish_time, msg.sequence)
            w.finish()


def flip_byte(src: Path, dst: Path, offset: int) -> None:
    data = bytearray(src.read_bytes())
    data[offset] ^= 0xFF
    dst.write_bytes(bytes(data))


def chunk_offset(path: Path) -> tuple[int, int]:
    """(start, length) of the first chunk record in a file."""
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    ci = summary.chunk_indexes[0]
    return ci.chunk_start_offset, ci.chunk_length
