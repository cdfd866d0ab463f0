"""Multi-view triangulation: 2D keypoints from calibrated cameras -> a 3D ``KeypointSeq``.

Per point and frame (all vectorised over frames x keypoints):

1. Undistort each view's pixel and turn it into a normalised image ray.
2. Confidence-weighted DLT: each view adds two rows w_c (x P3 - P1), w_c (y P3 - P2) with its
   [R | t]; the point solves the 3 x 3 normal equations (the DLT with X_4 = 1).
3. Outlier rejection with 3 or more views: RANSAC over cameras (every pair of views proposes the
   point, the proposal with most views under ``gate_px`` wins), then a refit on its inliers, and
   views still above the gate are dropped. A point needs 2 inlier views, else it is missing.

Camera health (``camera_health``): per camera, the share of its views kept and the median
reprojection error over all its views, outliers included; a camera that disagrees with the
others is named in ``Triangulation.warnings``.

Filters over time: ``median_filter`` (NaN-aware running median) and ``jump_filter`` (drops
positions that move faster than a speed limit from the last kept one).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from itertools import combinations

import numpy as np

from dataset_tools.files import InputError
from dataset_tools.retarget.keypoints import Keypoints2D, KeypointSeq
from dataset_tools.vision.camera_health import CameraHealth, HealthConfig, camera_health, disagreements
from dataset_tools.vision.cameras import CameraSet


@dataclass(frozen=True)
class TriangulationConfig:
    gate_px: float = 8.0  # a view whose reprojection error exceeds this is an outlier
    min_confidence: float = 0.05  # 2D detections below this are ignored
    ransac: bool = True  # RANSAC over camera pairs when a point has 3 or more views
    health: HealthConfig = field(default_factory=HealthConfig)


@dataclass(frozen=True)
class Triangulation:
    """keypoints: the 3D result; error_px: (T, J) RMS reprojection error over the inlier views
    (NaN when missing); inliers: (T, J, C) which views were used; num_views: (T, J) views offered;
    view_error_px: (T, J, C) reprojection error of the point in every view offered, outliers
    included (NaN where no view or no point); health: per camera; warnings: cameras that
    disagree with the others, one line each."""

    keypoints: KeypointSeq
    error_px: np.ndarray
    inliers: np.ndarray
    num_views: np.ndarray
    view_error_px: np.ndarray | None = None
    health: list[CameraHealth] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)


# The 3 x 3 normal-equation block (6 unique entries) and right-hand side (3), as (row, col) of
# the 4 x 4 matrix sum_c w_c^2 (r1 r1^T + r2 r2^T).
_ENTRIES = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2), (0, 3), (1, 3), (2, 3))


def _normal_terms(u: np.ndarray, v: np.ndarray, rt: np.ndarray) -> np.ndarray:
    """Each view's unweighted DLT normal-equation entries. u, v: (C, N) normalised coords;
    rt: (C, 3, 4) [R | t]. Returns (C, 9, N): the ``_ENTRIES`` of r1 r1^T + r2 r2^T with
    r1 = u P3 - P1 and r2 = v P3 - P2."""
    r1 = u[:, None, :] * rt[:, 2, :, None] - rt[:, 0, :, None]  # (C, 4, N)
    r2 = v[:, None, :] * rt[:, 2, :, None] - rt[:, 1, :, None]
    return np.stack([r1[:, i] * r1[:, j] + r2[:, i] * r2[:, j] for i, j in _ENTRIES], axis=1)


def _solve(terms: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Weighted DLT with X_4 = 1 from the per-view terms (C, 9, N) and weights w (C, N)
    (0 = unused): the 3 x 3 normal equations solved in closed form. Returns (3, N), NaN where
    fewer than 2 views carry weight or the system is singular."""
    w2 = np.square(w)
    m = w2[0] * terms[0]
    for c in range(1, terms.shape[0]):
        m += w2[c] * terms[c]
    a00, a01, a02, a11, a12, a22, b0, b1, b2 = m
    c00 = a11 * a22 - a12 * a12  # cofactors of the symmetric 3 x 3 block
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    det = a00 * c00 + a01 * c01 + a02 * c02
    scale = np.maximum(np.maximum(a00, a11), a22)  # the largest entry of a PSD matrix is diagonal
    ok = (np.count_nonzero(w > 0, axis=0) >= 2) & (np.abs(det) > 1e-12 * scale**3)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = -np.where(ok, 1.0 / det, np.nan)  # right-hand side is -b
        return np.stack([(c00 * b0 + c01 * b1 + c02 * b2) * inv, (c01 * b0 + c11 * b1 + c12 * b2) * inv,
                         (c02 * b0 + c12 * b1 + c22 * b2) * inv])


def _reprojection_px(x: np.ndarray, u: np.ndarray, v: np.ndarray, rt: np.ndarray, f: np.ndarray) -> np.ndarray:
    """(3, N) points and (C, N) observations -> (C, N) pixel distance (normalised error x focal)."""
    out = np.empty(u.shape)
    with np.errstate(invalid="ignore", divide="ignore"):
        for c in range(rt.shape[0]):
            pc = rt[c, :, :3] @ x + rt[c, :, 3:4]
            du = (pc[0] / pc[2] - u[c]) * f[c, 0]
            dv = (pc[1] / pc[2] - v[c]) * f[c, 1]
            e = np.sqrt(du * du + dv * dv)
            e[~(pc[2] > 0)] = np.inf  # behind the camera (or NaN)
            out[c] = e
    return out


def triangulate_rays(rays: np.ndarray, conf: np.ndarray, rt: np.ndarray, focal: np.ndarray,
                     cfg: TriangulationConfig = TriangulationConfig()) -> tuple[np.ndarray, ...]:
    """Core on flat arrays. rays: (N, C, 2) normalised image coords (NaN = missing); conf: (N, C);
    rt: (C, 3, 4); focal: (C, 2) px. Returns points (N, 3), error_px (N,), inliers (N, C) bool."""
    return _triangulate(rays, conf, rt, focal, cfg)[:3]


def _triangulate(rays, conf, rt, focal, cfg) -> tuple[np.ndarray, ...]:
    """``triangulate_rays`` and also each view's reprojection error (N, C) px of the final point
    (NaN where the view or the point is missing)."""
    valid = (np.isfinite(rays).all(axis=-1) & (conf >= cfg.min_confidence)).T  # (C, N)
    u = np.where(valid, rays[..., 0].T, 0.0)
    v = np.where(valid, rays[..., 1].T, 0.0)
    w = np.where(valid, conf.T, 0.0)
    n_views = valid.sum(axis=0)
    terms = _normal_terms(u, v, rt)
    n_cam = rt.shape[0]
    if cfg.ransac and n_cam >= 3 and np.any(n_views >= 3):
        best_count = np.zeros(u.shape[1], dtype=int)
        best_err = np.full(u.shape[1], np.inf)
        best_inl = np.zeros_like(valid)
        for a, b in combinations(range(n_cam), 2):
            pair_w = np.zeros_like(w)
            pair_w[[a, b]] = w[[a, b]]
            err = _reprojection_px(_solve(terms, pair_w), u, v, rt, focal)
            inl = valid & (err < cfg.gate_px)
            count = inl.sum(axis=0)
            total = np.where(inl, err, 0.0).sum(axis=0)
            better = (count > best_count) | ((count == best_count) & (count > 0) & (total < best_err))
            best_count = np.where(better, count, best_count)
            best_err = np.where(better, total, best_err)
            best_inl[:, better] = inl[:, better]
        w = np.where((n_views >= 3)[None, :] & ~best_inl, 0.0, w)
    x = _solve(terms, w)
    err = _reprojection_px(np.nan_to_num(x), u, v, rt, focal)
    inliers = (w > 0) & (err < cfg.gate_px)
    x = _solve(terms, np.where(inliers, w, 0.0))  # refit without the views above the gate
    err = _reprojection_px(np.nan_to_num(x), u, v, rt, focal)
    inliers &= np.isfinite(x).all(axis=0)[None, :]
    ok = inliers.sum(axis=0) >= 2
    with np.errstate(invalid="ignore"):
        rms = np.sqrt(np.where(inliers, np.square(err), 0.0).sum(axis=0) / np.maximum(inliers.sum(axis=0), 1))
    x[:, ~ok] = np.nan
    rms[~ok] = np.nan
    inliers[:, ~ok] = False
    view_err = np.where(np.isfinite(rays).all(axis=-1).T & ok[None, :], err, np.nan)
    return x.T, rms, inliers.T, view_err.T


def reprojection_errors(points: np.ndarray, rays: np.ndarray, rt: np.ndarray, focal: np.ndarray) -> np.ndarray:
    """(N, 3) points, (N, C, 2) normalised rays -> (N, C) px error of each point in each view
    (NaN where the ray or the point is missing)."""
    have = np.isfinite(points).all(axis=1)
    valid = np.isfinite(rays).all(axis=-1) & have[:, None]
    err = _reprojection_px(np.nan_to_num(points).T, np.nan_to_num(rays[..., 0]).T, np.nan_to_num(rays[..., 1]).T, rt, focal).T
    return np.where(valid, err, np.nan)


def _normalised_rays(cams: CameraSet, views: Sequence[Keypoints2D]) -> np.ndarray:
    """(T, J, C, 2) undistorted normalised image coordinates."""
    out = []
    for cam, kp in zip(cams.cameras, views, strict=True):
        und = cam.undistort_points(kp.xy)  # (T, J, 2) ideal pixels
        k = cam.matrix
        out.append(np.stack([(und[..., 0] - k[0, 2]) / k[0, 0], (und[..., 1] - k[1, 2]) / k[1, 1]], axis=-1))
    return np.stack(out, axis=2)


def match_views(cams: CameraSet, views: Sequence[Keypoints2D]) -> tuple[CameraSet, list[Keypoints2D]]:
    """Pair each view with its camera (by ``Keypoints2D.camera``) and check they fit together:
    at least two cameras, equal frame counts, shared keypoint names."""
    if len(views) < 2:
        raise InputError(f"triangulation needs views from at least 2 cameras, got {len(views)}")
    names = [v.camera for v in views]
    if len(set(names)) != len(names):
        raise InputError(f"two keypoint files for the same camera: {names}")
    chosen = CameraSet(tuple(cams[n] for n in names), cams.world, cams.metadata)
    counts = {v.camera: v.num_frames for v in views}
    if len(set(counts.values())) > 1:
        listing = ", ".join(f"{k}: {c}" for k, c in counts.items())
        raise InputError(f"cameras have different frame counts ({listing}); the views must be synchronised frame by frame")
    keypoints = [n for n in views[0].names if all(n in v.names for v in views[1:])]
    if not keypoints:
        raise InputError(f"the cameras share no keypoint names ({', '.join(f'{v.camera}: {list(v.names)[:4]}' for v in views)})")
    for cam, v in zip(chosen.cameras, views, strict=True):
        finite = v.xy[np.isfinite(v.xy).all(axis=-1)]
        w, h = cam.size
        if finite.size and (finite.min() < -0.5 * w or finite[:, 0].max() > 1.5 * w or finite[:, 1].max() > 1.5 * h):
            raise InputError(f"camera '{cam.name}': keypoints lie far outside its {w}x{h} image (wrong camera or file?)")
    return chosen, [v.select(keypoints) for v in views]


def triangulate(cams: CameraSet, views: Sequence[Keypoints2D], cfg: TriangulationConfig = TriangulationConfig()) -> Triangulation:
    """3D keypoints from synchronised 2D keypoints of two or more calibrated cameras.

    ``views[i].camera`` names the camera in ``cams``; times come from the first view.
    """
    chosen, views = match_views(cams, views)
    rays = _normalised_rays(chosen, views)
    n_t, n_j, n_c, _ = rays.shape
    conf = np.stack([v.confidence for v in views], axis=2)
    rt = np.stack([np.hstack([c.rotation, c.tvec[:, None]]) for c in chosen.cameras])
    focal = np.array([[c.fx, c.fy] for c in chosen.cameras])
    flat_rays, flat_conf = rays.reshape(-1, n_c, 2), conf.reshape(-1, n_c)
    x, rms, inl, view_err = _triangulate(flat_rays, flat_conf, rt, focal, cfg)
    offered = np.isfinite(flat_rays).all(axis=-1) & (flat_conf >= cfg.min_confidence)
    health = camera_health(chosen.names, offered, inl, view_err)
    warnings = disagreements(health, cfg.health)
    inl = inl.reshape(n_t, n_j, n_c)
    used_conf = np.where(inl, conf, 0.0).sum(axis=2) / np.maximum(inl.sum(axis=2), 1)
    positions = x.reshape(n_t, n_j, 3)
    confidence = np.where(np.isfinite(positions).all(axis=-1), used_conf, 0.0)
    finite_err = rms[np.isfinite(rms)]
    prov = {
        "method": "weighted DLT" + (" + RANSAC over cameras" if cfg.ransac else ""),
        "cameras": list(chosen.names),
        "world": chosen.world,
        "gate_px": cfg.gate_px,
        "median_reprojection_px": float(np.median(finite_err)) if finite_err.size else None,
        "missing_fraction": float(1 - np.isfinite(positions).all(axis=-1).mean()),
        "sources": [v.provenance.get("source", v.camera) for v in views],
        "camera_health": {h.name: h.as_dict() for h in health},
        "camera_warnings": warnings,
    }
    seq = KeypointSeq(views[0].names, views[0].t, positions, confidence, prov)
    return Triangulation(seq, rms.reshape(n_t, n_j), inl, (np.isfinite(rays).all(-1) & (conf > 0)).sum(axis=2),
                         view_err.reshape(n_t, n_j, n_c), health, warnings)


def median_filter(seq: KeypointSeq, window: int = 5) -> KeypointSeq:
    """NaN-aware running median over ``window`` frames (odd) of each coordinate; missing points
    stay missing."""
    if window < 1 or window % 2 == 0:
        raise InputError(f"median window must be a positive odd number of frames, got {window}")
    if window == 1 or seq.num_frames < 2:
        return seq
    half = window // 2
    pad = np.pad(seq.positions, ((half, half), (0, 0), (0, 0)), constant_values=np.nan)
    win = np.lib.stride_tricks.sliding_window_view(pad, window, axis=0)  # (T, J, 3, window)
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN windows
            med = np.nanmedian(win, axis=-1)
    med[~np.isfinite(seq.positions).all(axis=-1)] = np.nan
    return replace(seq, positions=med, provenance={**seq.provenance, "median_filter": window})


def jump_filter(seq: KeypointSeq, max_speed: float = 5.0, reset_after: int = 5) -> KeypointSeq:
    """Drop positions farther than ``max_speed`` (m/s) x elapsed time from the keypoint's last kept
    position (tracking glitches, swapped markers); their confidence becomes 0. After
    ``reset_after`` drops in a row the keypoint restarts from its current position (the kept one
    was the glitch)."""
    pos = seq.positions.copy()
    conf = seq.confidence.copy()
    last = np.full(pos.shape[1:], np.nan)
    last_t = np.full(pos.shape[1], np.nan)
    dropped = np.zeros(pos.shape[1], dtype=int)
    for k in range(seq.num_frames):
        p = pos[k]
        have = np.isfinite(p).all(axis=1)
        prev = np.isfinite(last).all(axis=1)
        dist = np.linalg.norm(p - last, axis=1)
        jump = have & prev & (dist > max_speed * (seq.t[k] - last_t)) & (dropped < reset_after)
        dropped = np.where(jump, dropped + 1, np.where(have, 0, dropped))
        pos[k, jump] = np.nan
        conf[k, jump] = 0.0
        keep = have & ~jump
        last[keep] = p[keep]
        last_t[keep] = seq.t[k]
    return replace(seq, positions=pos, confidence=conf, provenance={**seq.provenance, "jump_filter_m_per_s": max_speed})
