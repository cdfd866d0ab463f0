"""Generated Solo8 clips with a known shape: a trot-like and a biped-like joint trajectory.

For tests, benchmarks and smoke runs when no authored clips exist; they are not expert data
(no physics behind them). Written with ``dataset_tools.save_clip`` like any clip.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

import robots
from dataset_tools import Clip, save_clip
from dataset_tools.rotations import quat_from_rpy


def _quat_about_y(angle: np.ndarray) -> np.ndarray:
    """(T, 4) xyzw rotation about y by angle (rad); negative = nose up."""
    return quat_from_rpy(np.stack([np.zeros_like(angle), angle, np.zeros_like(angle)], axis=-1))


def _clip(q: np.ndarray, quat: np.ndarray, fps: float, skill: str, name: str) -> Clip:
    solo = robots.load("solo8")
    t_ns = np.round(np.arange(len(q)) / fps * 1e9).astype(np.int64)
    meta = {
        "licence": "CC0-1.0",
        "converter": "smsl_train.trainer.synthetic_clips",
        "converter_version": "1",
        # no source file: the hash is that of the generated joint positions
        "source": {"format": "synthetic", "file": f"{name} (generated)", "parameters": {"fps": fps},
                   "sha256": hashlib.sha256(np.ascontiguousarray(q).tobytes()).hexdigest(),
                   "time_range_s": [0.0, (len(q) - 1) / fps]},
        "name": name,
    }
    return Clip("solo8", solo.joint_names, fps, t_ns, q, quat, skill=skill, meta=meta)


def trot_clip(seconds: float = 4.0, fps: float = 50.0, freq: float = 2.0) -> Clip:
    """Diagonal pairs (FL+HR, FR+HL) in antiphase around the default pose, level base."""
    solo = robots.load("solo8")
    t = np.arange(int(seconds * fps)) / fps
    phase = 2 * np.pi * freq * t
    q = np.tile(np.asarray(solo.default_pose, dtype=float), (len(t), 1))
    for leg, offset in enumerate((0.0, np.pi, np.pi, 0.0)):  # FL, FR, HL, HR
        q[:, 2 * leg] += 0.3 * np.sin(phase + offset)
        q[:, 2 * leg + 1] += 0.4 * np.maximum(0.0, np.sin(phase + offset))
    return _clip(q, _quat_about_y(0.03 * np.sin(phase)), fps, "trot", "synthetic_trot")


def biped_clip(seconds: float = 4.0, fps: float = 50.0, freq: float = 1.5) -> Clip:
    """Nose-up body (~80 deg), hind legs stepping alternately under it, front legs tucked."""
    t = np.arange(int(seconds * fps)) / fps
    phase = 2 * np.pi * freq * t
    q = np.tile([0.5, -1.0, 0.5, -1.0, 1.6, -0.6, 1.6, -0.6], (len(t), 1)).astype(float)
    q[:, [0, 2]] += 0.05 * np.sin(phase)[:, None]  # front legs sway a little
    q[:, 4] += 0.2 * np.sin(phase)
    q[:, 5] -= 0.3 * np.maximum(0.0, np.sin(phase))
    q[:, 6] += 0.2 * np.sin(phase + np.pi)
    q[:, 7] -= 0.3 * np.maximum(0.0, np.sin(phase + np.pi))
    return _clip(q, _quat_about_y(-np.deg2rad(80) + 0.02 * np.sin(phase)), fps, "biped_walk", "synthetic_biped")


def write_synthetic_clips(folder: str | Path, fps: float = 50.0) -> list[Path]:
    """Write synthetic_trot.mcap and synthetic_biped.mcap into folder; returns their paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for clip in (trot_clip(fps=fps), biped_clip(fps=fps)):
        path = folder / f"{clip.meta['name']}.mcap"
        save_clip(clip, path)
        paths.append(path)
    return paths
