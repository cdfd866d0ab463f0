"""``smsl-dataset plot``: joint angles and base roll/pitch of a clip over time, as a PNG."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dataset_tools.clips.clip import Clip
from dataset_tools.files import write_atomic
from dataset_tools.rotations import roll_pitch_yaw


def plot_clip(clip: Clip, out_path: str | Path, title: str | None = None) -> Path:
    """Write the figure to ``out_path`` (format from the suffix, e.g. .png), atomically."""
    import matplotlib

    matplotlib.use("Agg")  # no display: files only
    import matplotlib.pyplot as plt

    out_path = Path(out_path)
    t = clip.t_s
    rpy = np.degrees(roll_pitch_yaw(clip.base_quat_xyzw))
    fig, (ax_q, ax_b) = plt.subplots(2, 1, sharex=True, figsize=(10, 6.5), height_ratios=[2, 1])
    for i, name in enumerate(clip.joint_names):
        ax_q.plot(t, clip.q[:, i], lw=1.0, label=name, linestyle="-" if i % 2 == 0 else "--")
    ax_q.set_ylabel("joint angle (rad)")
    ax_q.legend(ncol=4, fontsize=8, loc="upper right")
    ax_q.grid(alpha=0.3)
    ax_b.plot(t, rpy[:, 0], label="roll")
    ax_b.plot(t, rpy[:, 1], label="pitch")
    ax_b.set_ylabel("base angle (deg)")
    ax_b.set_xlabel("time (s)")
    ax_b.legend(fontsize=8, loc="upper right")
    ax_b.grid(alpha=0.3)
    label = clip.skill or "unlabeled"
    fig.suptitle(title or f"{clip.robot} clip ({label}, {clip.num_frames} frames, {clip.fps:g} fps)")
    fig.tight_layout()
    out_path.parent.mkdir(parents=True, exist_ok=True)
    try:
        return write_atomic(out_path, lambda tmp: fig.savefig(tmp, dpi=100), suffix=out_path.suffix)
    finally:
        plt.close(fig)
