"""Triangulation throughput: 4 cameras x 12 keypoints, frames per second.

Synthetic but realistic input: four calibrated cameras with lens distortion around a moving
set of 12 points, projections with 0.3 px noise and 2 % of views replaced by outliers. Measures
``triangulate`` (undistortion, confidence-weighted DLT, RANSAC over camera pairs, reprojection
gate) on all frames. The reference, measured in the same run on a subset, is the textbook
per-point loop: undistort each view with cv2.undistortPoints, then an SVD DLT over the views.
Both must agree on inlier points. Prints ``name: value unit (reference: value unit, ratio R)``.

    python bench/bench_triangulation.py [--frames 10000] [--reference-frames 300]
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from dataset_tools.retarget.keypoints import Keypoints2D
from dataset_tools.vision.cameras import CameraModel, CameraSet
from dataset_tools.vision.render_rig import look_at
from dataset_tools.vision.triangulation import triangulate

N_CAMERAS, N_POINTS = 4, 12


def make_scene(n_frames: int, seed: int = 0, outlier_fraction: float = 0.02):
    rng = np.random.default_rng(seed)
    cams = []
    for i in range(N_CAMERAS):
        a = 2 * np.pi * i / N_CAMERAS + 0.3
        c = look_at(f"cam{i}", [1.3 * np.cos(a), 1.3 * np.sin(a), 0.7], [0, 0, 0.2])
        cams.append(CameraModel(c.name, c.size, c.matrix, [-0.12, 0.03, 0.0005, -0.0004, 0.0], c.rvec, c.tvec))
    cams = CameraSet(tuple(cams), world="bench")
    t = np.arange(n_frames) / 100.0
    base = rng.uniform(-0.2, 0.2, (1, N_POINTS, 3)) + [0, 0, 0.2]
    pts = base + 0.05 * np.stack([np.sin(3 * t), np.cos(2 * t), np.sin(5 * t)], axis=1)[:, None, :]
    names = tuple(f"p{j}" for j in range(N_POINTS))
    views = []
    for c in cams.cameras:
        xy = c.project(pts) + rng.normal(0, 0.3, (n_frames, N_POINTS, 2))
        bad = rng.random((n_frames, N_POINTS)) < outlier_fraction
        xy[bad] += rng.uniform(-60, 60, (bad.sum(), 2))
        views.append(Keypoints2D(names, t, xy, rng.uniform(0.6, 1.0, (n_frames, N_POINTS)), c.name))
    return cams, views, pts


def reference_loop(cams: CameraSet, views: list[Keypoints2D], n_frames: int) -> np.ndarray:
    """Per point: undistort each view, stack 2 DLT rows per view, SVD, dehomogenise."""
    out = np.empty((n_frames, N_POINTS, 3))
    for k in range(n_frames):
        for j in range(N_POINTS):
            rows = []
            for cam, v in zip(cams.cameras, views, strict=True):
                und = cv2.undistortPoints(v.xy[k, j].reshape(1, 1, 2), cam.matrix, cam.distortion).ravel()
                p = np.hstack([cam.rotation, cam.tvec[:, None]])
                w = v.confidence[k, j]
                rows += [w * (und[0] * p[2] - p[0]), w * (und[1] * p[2] - p[1])]
            _, _, vt = np.linalg.svd(np.asarray(rows))
            x = vt[-1]
            out[k, j] = x[:3] / x[3]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=10_000)
    parser.add_argument("--reference-frames", type=int, default=300)
    args = parser.parse_args()
    cams, views, truth = make_scene(args.frames)
    triangulate(cams, [Keypoints2D(v.names, v.t[:10], v.xy[:10], v.confidence[:10], v.camera) for v in views])  # warm-up
    t0 = time.perf_counter()
    result = triangulate(cams, views)
    rate = args.frames / (time.perf_counter() - t0)

    n_ref = min(args.reference_frames, args.frames)
    t0 = time.perf_counter()
    ref = reference_loop(cams, views, n_ref)
    ref_rate = n_ref / (time.perf_counter() - t0)

    # Correctness beside the speed: where all four views are inliers both solve the same weighted
    # DLT (ours with X4 = 1, the loop by SVD): equal within 0.1 mm at 0.3 px noise.
    all_in = result.inliers[:n_ref].all(axis=-1)
    diff = np.abs(result.keypoints.positions[:n_ref][all_in] - ref[all_in]).max()
    assert diff < 1e-4, f"triangulate and the reference loop disagree by {diff} m"
    err = np.linalg.norm(result.keypoints.positions - truth, axis=-1)
    assert np.nanpercentile(err, 99) < 0.005, "outliers leaked into the result"

    print(
        f"triangulation_4cam_12pt: {rate:,.0f} frames/s "
        f"(reference: per-point cv2.undistortPoints + SVD DLT loop: {ref_rate:,.0f} frames/s, ratio {rate / ref_rate:.1f})"
    )
    clean_cams, clean_views, clean_truth = make_scene(args.frames, outlier_fraction=0.0)
    clean = np.linalg.norm(triangulate(clean_cams, clean_views).keypoints.positions - clean_truth, axis=-1)
    p99, p99_clean = (1000 * np.nanpercentile(e, 99) for e in (err, clean))
    print(
        f"triangulation_error_p99_2pct_outlier_views: {p99:.2f} mm "
        f"(reference: same scene without outliers: {p99_clean:.2f} mm, ratio {p99 / p99_clean:.2f})"
    )


if __name__ == "__main__":
    main()
