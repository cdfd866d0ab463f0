"""Clip loading and validation throughput on a long synthetic Solo8 clip.

Prints `name: value unit (reference: value unit, ratio R)`, references measured in the same run:
- clip_load_fast: ``load_clip`` (vectorised fast path) vs decoding the same file message by
  message with ``mcap_ros2``'s decoder into the same arrays (target ratio >= 10).
- clip_load_generic: our generic per-message path (``load_clip(fast=False)``), same reference.
- clip_validate: ``validate_file`` frames/s (target >= 100,000 frames/s) vs the fast load's frames/s.
- clip_link_tf_size, clip_link_tf_load: the per-link transforms on /tf (the default): file size
  and fast load time of the clip against the same clip written with ``link_tf=False`` (the ratios
  are what the link TF costs).

    python bench/bench_clip_load.py [--frames 100000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
from timing import best_of  # bench/timing.py

import robots
from dataset_tools import Clip, load_clip, save_clip
from dataset_tools.clips.validate import validate_file
from dataset_tools.rotations import quat_from_rpy


def synthetic_clip(frames: int, fps: float = 50.0) -> Clip:
    spec = robots.load("solo8")
    t = np.arange(frames) / fps
    phase = 2 * np.pi * 2.0 * t[:, None] + np.array([0, 0, np.pi, np.pi, np.pi, np.pi, 0, 0])
    q = spec.default_pose + np.where(np.arange(8) % 2 == 0, 0.3 * np.sin(phase), 0.4 * np.cos(phase))
    rpy = np.stack([0.05 * np.sin(phase[:, 0]), 0.03 * np.cos(phase[:, 0]), 0.1 * t], axis=1)
    meta = {
        "licence": "CC0-1.0",
        "converter": "bench_clip_load",
        "source": {"format": "synthetic", "file": "-", "sha256": "-"},
    }
    return Clip("solo8", spec.joint_names, fps, np.round(t * 1e9).astype(np.int64), q, quat_from_rpy(rpy), "trot", meta)


def mcap_ros2_decode(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """The reference: every message through mcap_ros2's decoder, gathered into q and quat."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    q, quat = [], []
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages(topics=["/joint_states", "/tf"], log_time_order=False):
            if channel.topic == "/joint_states":
                q.append(msg.position)
            else:
                r = msg.transforms[0].transform.rotation
                quat.append((r.x, r.y, r.z, r.w))
    return np.array(q), np.array(quat)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=100_000)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    clip = synthetic_clip(args.frames)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.mcap"
        save_clip(clip, path)
        t_fast, fast = best_of(lambda: load_clip(path), args.repeat)
        t_ref, (q_ref, quat_ref) = best_of(lambda: mcap_ros2_decode(path), 1)
        t_generic, generic = best_of(lambda: load_clip(path, fast=False), 1)
        t_val, report = best_of(lambda: validate_file(path), args.repeat)
        bare = Path(tmp) / "bare.mcap"
        save_clip(clip, bare, link_tf=False)
        t_bare, _ = best_of(lambda: load_clip(bare), args.repeat)
        size, size_bare = path.stat().st_size, bare.stat().st_size
    for loaded in (fast, generic):
        assert np.array_equal(loaded.q, clip.q) and np.array_equal(loaded.q, q_ref), "readers disagree"
        assert np.array_equal(loaded.base_quat_xyzw, quat_ref)
    assert report.usable and report.frames == args.frames and not report.count("error"), report.findings
    n = args.frames
    print(
        f"clip_load_fast: {t_fast:.4f} s (reference: mcap_ros2 message-by-message decode {t_ref:.3f} s, "
        f"ratio {t_ref / t_fast:.1f})"
    )
    print(
        f"clip_load_generic: {t_generic:.4f} s (reference: mcap_ros2 message-by-message decode {t_ref:.3f} s, "
        f"ratio {t_ref / t_generic:.1f})"
    )
    print(
        f"clip_validate: {n / t_val:,.0f} frames/s (reference: fast load {n / t_fast:,.0f} frames/s, "
        f"ratio {t_fast / t_val:.2f})"
    )
    print(f"clip_link_tf_size: {size / 1e6:.2f} MB (reference: without link TF {size_bare / 1e6:.2f} MB, "
          f"ratio {size / size_bare:.2f})")
    print(f"clip_link_tf_load: {t_fast:.4f} s (reference: fast load without link TF {t_bare:.4f} s, "
          f"ratio {t_fast / t_bare:.2f})")


if __name__ == "__main__":
    main()
