"""Camera health: does each camera agree with the others about where the points are?

RANSAC over cameras out-votes a wrong camera point by point, so the triangulated points stay
good and the per-keypoint errors (inliers only) hide it. Per camera over all its views:

- inlier share: the share of the views it offered that the triangulation kept;
- median reprojection error of the triangulated points in it, over all its views (outliers
  included), px.

A camera disagrees when its inlier share is below ``min_inlier_share`` or its median error is
above ``error_ratio`` x the median of the other cameras' medians (and above ``floor_px``, so
that sub-pixel differences on clean data are not flagged).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class HealthConfig:
    """When a camera disagrees with the rest of the rig."""

    # Under half of its views among the inliers: the others out-vote it more often than not.
    min_inlier_share: float = 0.5
    # Its median reprojection error over 5x the other cameras' median: a camera given another
    # camera's parameters reads about 10x the others (90 px against 5-10 px in a 4-camera rig).
    error_ratio: float = 5.0
    floor_px: float = 2.0  # a median below this is never a disagreement (noise of good detections)


@dataclass(frozen=True)
class CameraHealth:
    name: str
    views: int  # views offered (a point with a 2D position in this camera)
    inliers: int  # of those, kept by the triangulation
    median_px: float  # median reprojection error over all its views with a triangulated point, px (NaN if none)

    @property
    def inlier_share(self) -> float:
        return self.inliers / self.views if self.views else float("nan")

    def as_dict(self) -> dict:
        return {"views": self.views, "inlier_share": round(self.inlier_share, 4) if self.views else None,
                "median_reprojection_px": round(self.median_px, 3) if np.isfinite(self.median_px) else None}


def camera_health(names: tuple[str, ...] | list[str], offered: np.ndarray, inliers: np.ndarray,
                  error_px: np.ndarray) -> list[CameraHealth]:
    """offered, inliers: (N, C) bool; error_px: (N, C) reprojection error of each point in each
    camera (NaN where the point is missing)."""
    out = []
    for c, name in enumerate(names):
        errs = error_px[offered[:, c], c]
        errs = errs[np.isfinite(errs)]
        out.append(CameraHealth(name, int(offered[:, c].sum()), int((inliers[:, c] & offered[:, c]).sum()),
                                float(np.median(errs)) if errs.size else float("nan")))
    return out


def disagreements(health: list[CameraHealth], cfg: HealthConfig = HealthConfig()) -> list[str]:
    """One line per camera that disagrees with the others, with its figures."""
    lines = []
    for h in health:
        if not h.views:
            continue
        others = [o.median_px for o in health if o.name != h.name and o.views and np.isfinite(o.median_px)]
        ref = float(np.median(others)) if others else float("nan")
        low_share = h.inlier_share < cfg.min_inlier_share
        high_error = (np.isfinite(ref) and np.isfinite(h.median_px) and h.median_px > cfg.floor_px
                      and h.median_px > cfg.error_ratio * ref)
        if low_share or high_error:
            lines.append(
                f"camera '{h.name}' disagrees with the others: {100 * h.inlier_share:.0f}% of its {h.views} views are "
                f"inliers, median reprojection error {h.median_px:.1f} px against {ref:.1f} px for the other cameras "
                "(its calibration is wrong or belongs to another camera, or its keypoints come from another video)"
            )
    return lines


def health_table(health: list[CameraHealth]) -> list[str]:
    lines = ["camera       views  inliers  median reprojection px (all views)"]
    for h in health:
        lines.append(f"{h.name:10s} {h.views:7d}  {100 * h.inlier_share:6.1f}%  {h.median_px:8.2f}")
    return lines
