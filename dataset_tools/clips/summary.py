"""A clip's summary for ``smsl-dataset info``: robot, length, rate, label, provenance, quality."""

from __future__ import annotations

import numpy as np

from dataset_tools.clips.clip import Clip
from dataset_tools.rotations import roll_pitch_yaw


def clip_summary(clip: Clip) -> dict:
    rpy = np.degrees(roll_pitch_yaw(clip.base_quat_xyzw))
    steps = np.diff(clip.t_ns)
    return {
        "robot": clip.robot,
        "frames": clip.num_frames,
        "duration_s": clip.duration_s,
        "fps": clip.fps,
        "measured_fps": float(1e9 / np.median(steps)) if steps.size else None,
        "skill": clip.skill,
        "licence": clip.meta.get("licence"),
        "converter": " ".join(v for v in (clip.meta.get("converter"), clip.meta.get("converter_version")) if v) or None,
        "source": clip.meta.get("source"),
        "quality": clip.meta.get("quality"),
        "joints": {
            name: {"min": float(clip.q[:, i].min()), "max": float(clip.q[:, i].max())}
            for i, name in enumerate(clip.joint_names)
        },
        "base_roll_deg": [float(rpy[:, 0].min()), float(rpy[:, 0].max())],
        "base_pitch_deg": [float(rpy[:, 1].min()), float(rpy[:, 1].max())],
    }


def format_summary(summary: dict, path: object = None) -> str:
    s = summary
    src = s["source"] or {}
    lines = []
    if path is not None:
        lines.append(f"clip        {path}")
    measured = f" (measured {s['measured_fps']:.3f})" if s["measured_fps"] else ""
    lines += [
        f"robot       {s['robot']}",
        f"frames      {s['frames']}  ({s['duration_s']:.3f} s at {s['fps']:g} fps{measured})",
        f"skill       {s['skill'] or '(unlabeled)'}",
        f"licence     {s['licence'] or '(not stated)'}",
        f"converter   {s['converter'] or '(not stated)'}",
    ]
    if src:
        sha = str(src.get("sha256") or "")[:12]
        rng = src.get("time_range_s")
        lines.append(
            f"source      {src.get('format', '?')}: {src.get('file', '?')}"
            + (f"  sha256 {sha}..." if sha else "")
            + (f"  time {rng[0]:g}-{rng[1]:g} s" if rng else "")
        )
        if src.get("parameters"):
            lines.append("  parameters " + ", ".join(f"{k}={v}" for k, v in src["parameters"].items()))
    else:
        lines.append("source      (not stated)")
    quality = s["quality"] or {}
    lines.append(
        "quality     " + (", ".join(f"{k}={_brief(v)}" for k, v in quality.items()) if quality else "(none recorded)")
    )
    lines.append(
        f"base        roll {s['base_roll_deg'][0]:+.1f}..{s['base_roll_deg'][1]:+.1f} deg, "
        f"pitch {s['base_pitch_deg'][0]:+.1f}..{s['base_pitch_deg'][1]:+.1f} deg"
    )
    lines.append("joint       min rad   max rad")
    for name, r in s["joints"].items():
        lines.append(f"  {name:9s} {r['min']:+7.3f}   {r['max']:+7.3f}")
    return "\n".join(lines)


def _brief(value, longest: int = 8):
    """A quality value for one line: lists longer than ``longest`` (per-frame figures) as their
    length and range, inside dicts too."""
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {_brief(v, longest)}" for k, v in value.items()) + "}"
    if isinstance(value, list) and len(value) > longest:
        numbers = [v for v in value if isinstance(v, int | float) and not isinstance(v, bool)]
        span = f", {min(numbers):g}..{max(numbers):g}" if numbers else ""
        return f"[{len(value)} values{span}]"
    return value
