"""Dynamic time warping of joint trajectories (dtaidistance's C implementation) and the
command-to-skill correspondence (paper section 5.1, Figure 6, Tables 3-4).

DTW distance of a: (T, J) and b: (U, J): sqrt of the smallest sum of squared Euclidean distances
||a_i - b_j||^2 over warping paths from (0, 0) to (T-1, U-1) with steps (1,0), (0,1), (1,1), no
window (dtaidistance ``dtw_ndim.distance_fast``: the same value as its pure-Python
``dtw_ndim.distance``). Units: rad, when a and b are joint positions.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


def dtw_distance(a: np.ndarray, b: np.ndarray) -> float:
    """DTW distance of two trajectories (T, J) and (U, J) (1-D arrays count as J = 1)."""
    from dtaidistance import dtw_ndim

    a = np.ascontiguousarray(np.asarray(a, dtype=np.float64).reshape(len(a), -1))
    b = np.ascontiguousarray(np.asarray(b, dtype=np.float64).reshape(len(b), -1))
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"DTW of trajectories with {a.shape[1]} and {b.shape[1]} columns")
    if len(a) == 0 or len(b) == 0:
        raise ValueError("DTW of an empty trajectory")
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        raise ValueError("DTW of a trajectory with NaN or Inf")
    return float(dtw_ndim.distance_fast(a, b))


def resample(q: np.ndarray, fps: float, dt: float) -> np.ndarray:
    """A clip's frames (T, J) at ``fps`` linearly interpolated at the policy period ``dt`` s."""
    q = np.asarray(q, dtype=np.float64)
    if abs(fps * dt - 1.0) < 1e-9:
        return q
    t_clip = np.arange(len(q)) / fps
    t = np.arange(0.0, t_clip[-1] + 1e-12, dt)
    return np.stack([np.interp(t, t_clip, q[:, j]) for j in range(q.shape[1])], axis=1)


@dataclass
class Correspondence:
    """DTW of every command's trajectories against every expert clip (Figure 6)."""

    commands: list[str]  # rows
    clips: list[str]  # columns
    mean: np.ndarray  # (C, K) mean DTW over the command's agents
    std: np.ndarray  # (C, K)
    agents: list[int]  # trajectories per command
    expected: list[int] | None  # clip index each command is meant to reproduce, or None

    @property
    def best_clip(self) -> list[int]:
        """For each command, the clip with the smallest mean DTW (-1 where no trajectory)."""
        return [int(np.nanargmin(r)) if np.isfinite(r).any() else -1 for r in self.mean]

    @property
    def best_command(self) -> list[int]:
        """For each clip, the command with the smallest mean DTW (-1 where no trajectory)."""
        return [int(np.nanargmin(c)) if np.isfinite(c).any() else -1 for c in self.mean.T]

    @property
    def one_to_one(self) -> bool:
        """Every command's closest clip is a different clip, and each of those clips' closest
        command is that command (the paper's ideal: one light block per row and per column)."""
        rows, cols = self.best_clip, self.best_command
        if -1 in rows or len(set(rows)) != len(rows):
            return False
        return all(cols[k] == c for c, k in enumerate(rows))

    @property
    def correct(self) -> list[bool] | None:
        """Whether each command's closest clip is its expected clip."""
        if self.expected is None:
            return None
        return [b == e for b, e in zip(self.best_clip, self.expected, strict=True)]

    def to_json(self) -> dict:
        def clean(m):
            return [[None if not np.isfinite(v) else round(float(v), 4) for v in row] for row in m]

        return {
            "rows_commands": self.commands,
            "columns_clips": self.clips,
            "mean_dtw": clean(self.mean),
            "std_dtw": clean(self.std),
            "agents": self.agents,
            "best_clip": [self.clips[k] if k >= 0 else None for k in self.best_clip],
            "best_command": [self.commands[k] if k >= 0 else None for k in self.best_command],
            "one_to_one": self.one_to_one,
            "expected_clip": None if self.expected is None else [self.clips[k] for k in self.expected],
            "correct": self.correct,
        }


def correspondence(trajectories: Sequence[Sequence[np.ndarray]], references: Sequence[np.ndarray],
                   commands: Sequence[str], clips: Sequence[str], expected: Sequence[int] | None = None,
                   ) -> Correspondence:
    """trajectories[c]: the trajectories (T, J) of command c's agents; references[k]: clip k's
    trajectory (U, J) at the policy rate."""
    c_n, k_n = len(trajectories), len(references)
    mean = np.full((c_n, k_n), np.nan)
    std = np.full((c_n, k_n), np.nan)
    for c, trajs in enumerate(trajectories):
        for k, ref in enumerate(references):
            d = [dtw_distance(t, ref) for t in trajs]
            if d:
                mean[c, k], std[c, k] = float(np.mean(d)), float(np.std(d))
    return Correspondence(list(commands), list(clips), mean, std, [len(t) for t in trajectories],
                          None if expected is None else [int(e) for e in expected])
