"""The expert clip: joint positions and base orientation of one robot over time.

A Clip is what every source converter produces and what the trainer consumes. Its invariants are
structural (shapes, dtypes, strictly increasing time, finite values); physical plausibility (joint
limits, speeds, quaternion norm) is the job of ``dataset_tools.clips.validate``.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dataset_tools.files import InputError

# Keys of Clip.meta with a fixed meaning (all optional; validate warns when provenance is missing):
#   "licence": str            licence of the data (e.g. "CC-BY-4.0", "MIT")
#   "converter": str          the tool that made the clip (e.g. "smsl-dataset keyframes")
#   "converter_version": str
#   "source": dict            provenance, see source_provenance()
#   "quality": dict           the converter's quality figures (e.g. IK residuals)
# Any other key is kept as well. Values must be JSON-compatible (tuples come back as lists).
PROVENANCE_KEYS = ("licence", "converter", "converter_version", "source", "quality")


@dataclass
class Clip:
    robot: str  # robots.load() name, e.g. "solo8"
    joint_names: tuple[str, ...]  # robot order
    fps: float  # nominal frame rate, Hz
    t_ns: np.ndarray  # (T,) int64 ns, strictly increasing, >= 0
    q: np.ndarray  # (T, n) float64 rad, joint positions in joint_names order
    base_quat_xyzw: np.ndarray  # (T, 4) float64, base orientation in the odom frame, x y z w
    skill: str | None = None  # optional label; the paper's data is unlabeled
    meta: dict = field(default_factory=dict)  # provenance and quality dicts (PROVENANCE_KEYS)

    def __post_init__(self) -> None:
        self.joint_names = tuple(str(n) for n in self.joint_names)
        self.t_ns = np.asarray(self.t_ns)
        if self.t_ns.dtype.kind not in "iu":
            raise InputError(f"clip t_ns must be integer nanoseconds, got dtype {self.t_ns.dtype}")
        self.t_ns = self.t_ns.astype(np.int64)
        self.q = np.asarray(self.q, dtype=np.float64)
        self.base_quat_xyzw = np.asarray(self.base_quat_xyzw, dtype=np.float64)
        self.fps = float(self.fps)
        n, T = len(self.joint_names), self.t_ns.shape[0] if self.t_ns.ndim == 1 else -1
        problems = []
        if not self.robot:
            problems.append("robot name is empty")
        if len(set(self.joint_names)) != n:
            problems.append(f"joint names repeat: {list(self.joint_names)}")
        if self.t_ns.ndim != 1 or T < 1:
            problems.append(f"t_ns must have shape (T,) with T >= 1, got {self.t_ns.shape}")
        if self.q.shape != (T, n):
            problems.append(f"q has shape {self.q.shape}, expected (T, n) = ({T}, {n})")
        if self.base_quat_xyzw.shape != (T, 4):
            problems.append(f"base_quat_xyzw has shape {self.base_quat_xyzw.shape}, expected ({T}, 4)")
        if not (np.isfinite(self.fps) and self.fps > 0):
            problems.append(f"fps must be positive, got {self.fps}")
        if not problems:
            if T and self.t_ns[0] < 0:
                problems.append("t_ns starts below 0")
            bad = np.flatnonzero(np.diff(self.t_ns) <= 0)
            if bad.size:
                problems.append(f"t_ns is not strictly increasing at frame {bad[0] + 1}")
            for name, arr in (("q", self.q), ("base_quat_xyzw", self.base_quat_xyzw)):
                rows = np.flatnonzero(~np.isfinite(arr).all(axis=1))
                if rows.size:
                    problems.append(f"{name} is not finite at frame {rows[0]} ({rows.size} frames)")
        if self.skill is not None and not isinstance(self.skill, str):
            problems.append(f"skill must be a string or None, got {type(self.skill).__name__}")
        if not isinstance(self.meta, dict):
            problems.append("meta must be a dict")
        if problems:
            raise InputError("invalid clip: " + "; ".join(problems))

    @property
    def num_frames(self) -> int:
        return int(self.t_ns.shape[0])

    @property
    def duration_s(self) -> float:
        return float(self.t_ns[-1] - self.t_ns[0]) * 1e-9

    @property
    def t_s(self) -> np.ndarray:
        """(T,) seconds from the first frame."""
        return (self.t_ns - self.t_ns[0]) * 1e-9


def sha256_file(path: str | Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def source_provenance(
    path: str | Path,
    format: str,
    parameters: dict | None = None,
    time_range_s: tuple[float, float] | None = None,
) -> dict:
    """``meta["source"]`` for a clip made from ``path``: format, file name (no directories), sha256,
    conversion parameters and the time range used from the source (s, or None for all of it)."""
    path = Path(path)
    return {
        "format": format,
        "file": path.name,
        "sha256": sha256_file(path),
        "parameters": dict(parameters or {}),
        "time_range_s": list(time_range_s) if time_range_s is not None else None,
    }
