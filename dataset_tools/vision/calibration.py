"""Camera calibration from board views: intrinsics per camera, extrinsics from shared views.

Steps (``calibrate``): find the board in each camera's frames; intrinsics and lens distortion
per camera (``cv2.calibrateCamera``); relative poses between cameras from the views they share
(``cv2.stereoCalibrate`` with the intrinsics fixed), chained from the reference camera over the
cameras with the most shared views; the world frame is the board lying on the floor in one view
(flipped to z up) or the reference camera's frame. A symmetric checkerboard's 180-degree turn is
settled per view against the cameras already placed (``board_turns``). Camera health: the
shared views' board corners are triangulated from all cameras (``triangulation``), and each
camera's inlier share and median reprojection error are reported (``camera_health``); a camera
that disagrees is named (a warning, an error with ``strict``). Then the quality gate: per-camera RMS
reprojection error above ``warn_px`` warns, above ``refuse_px`` refuses, implausible parameters
refuse, and a camera far worse than the others is named.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from dataset_tools.files import InputError
from dataset_tools.vision import board_turns
from dataset_tools.vision.boards import Board, BoardDetection
from dataset_tools.vision.camera_health import CameraHealth, camera_health, disagreements, health_table
from dataset_tools.vision.cameras import CameraModel, CameraSet, rotation_vector
from dataset_tools.vision.video import FrameSource

# Board frame -> z-up world for a board lying face up on the floor: (x, -y, -z).
FLOOR_FROM_BOARD = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class CalibrationConfig:
    """Thresholds and options. Error thresholds are per-camera RMS reprojection errors, px."""

    warn_px: float = 5.0  # warn above 5 px: a few times a good calibration's 0.2-1 px
    refuse_px: float = 15.0  # refuse above 15 px: triangulated points then err by centimetres
    min_views: int = 6  # views with the board per camera; fewer leaves the intrinsics ill-posed
    min_shared_views: int = 3  # views shared by two cameras to estimate their relative pose
    min_corners: int = 8  # corners in one view (ChArUco views may be partial)
    outlier_ratio: float = 3.0  # a camera whose error exceeds this x the others' median is flagged...
    outlier_floor_px: float = 1.0  # ...when it is also above this (sub-pixel differences are noise)
    allow_outliers: bool = False  # report an outlier camera as a warning instead of refusing
    fix_k3: bool = True  # k3 overfits with few views; k1, k2, p1, p2 are estimated
    view_outlier_ratio: float = 3.0  # views whose RMS exceeds this x the camera's median are dropped once
    view_outlier_floor_px: float = 0.2  # ...when they are also above this
    world: str = "board"  # "board": floor board of the world view, z up; "camera": reference camera
    strict: bool = False  # a camera that disagrees with the others (camera health) refuses the calibration


@dataclass
class CameraViews:
    """One camera's board detections: view key -> detection; size (w, h) px; source for messages."""

    name: str
    size: tuple[int, int]
    detections: dict[str, BoardDetection]
    frames_seen: int
    source: str = ""


@dataclass
class IntrinsicResult:
    camera: CameraModel  # pose not set
    view_keys: list[str]
    board_poses: dict[str, tuple[np.ndarray, np.ndarray]]  # key -> (rvec, tvec) board -> camera
    view_errors: dict[str, float]  # key -> RMS px
    dropped_views: list[str] = field(default_factory=list)  # views rejected as outliers


@dataclass
class CalibrationResult:
    cameras: CameraSet
    intrinsics: dict[str, IntrinsicResult]
    pair_errors: dict[tuple[str, str], float] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    health: list[CameraHealth] = field(default_factory=list)

    def report(self) -> str:
        lines = ["camera       fx        fy        cx       cy       k1       k2     views  RMS px"]
        for cam in self.cameras.cameras:
            r = self.intrinsics[cam.name]
            lines.append(
                f"{cam.name:10s} {cam.fx:9.2f} {cam.fy:9.2f} {cam.cx:8.2f} {cam.cy:8.2f} "
                f"{cam.distortion[0]:+8.4f} {cam.distortion[1]:+8.4f} {len(r.view_keys):6d}  {cam.error:6.3f}"
            )
        for name, r in self.intrinsics.items():
            if r.dropped_views:
                lines.append(f"camera {name}: dropped {len(r.dropped_views)} outlier views ({', '.join(r.dropped_views)})")
        for (a, b), e in self.pair_errors.items():
            lines.append(f"extrinsics {a} -> {b}: stereo RMS {e:.3f} px")
        if self.health:
            lines += ["camera health (board corners of the shared views triangulated from all cameras):",
                      *health_table(self.health)]
        lines.append(f"world frame: {self.cameras.world}")
        lines += [f"warning: {w}" for w in self.warnings]
        return "\n".join(lines)


def detect_views(name: str, source: FrameSource, board: Board, every: int = 1, limit: int | None = None,
                 progress: bool = False, min_corners: int = 8) -> CameraViews:
    """Find the board in every ``every``-th frame of ``source``."""
    import cv2
    from tqdm import tqdm

    detections: dict[str, BoardDetection] = {}
    size = None
    seen = 0
    for key, img in tqdm(source.frames(every, limit), desc=f"board {name}", disable=not progress, unit="frame"):
        h, w = img.shape[:2]
        if size is None:
            size = (w, h)
        elif size != (w, h):
            raise InputError(f"frame {key} is {w}x{h}, earlier frames {size[0]}x{size[1]}", source.path)
        seen += 1
        det = board.detect(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY))
        if det is not None and len(det.ids) >= min_corners:
            detections[key] = det
    if size is None:
        raise InputError("no frames", source.path)
    return CameraViews(name, size, detections, seen, str(source.path))


def views_from_images(name: str, images: list[np.ndarray], board: Board, keys: list[str] | None = None,
                      min_corners: int = 8) -> CameraViews:
    """Board detections in RGB images held in memory (e.g. from the render rig)."""
    import cv2

    keys = keys or [f"{i:06d}" for i in range(len(images))]
    dets = {}
    for key, img in zip(keys, images, strict=True):
        det = board.detect(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY))
        if det is not None and len(det.ids) >= min_corners:
            dets[key] = det
    h, w = images[0].shape[:2]
    return CameraViews(name, (w, h), dets, len(images), "<images>")


def _rms(err: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(np.square(err), axis=-1))))


def calibrate_intrinsics(views: CameraViews, board: Board, cfg: CalibrationConfig = CalibrationConfig()) -> IntrinsicResult:
    """K and distortion of one camera from its board views (InputError with too few views).

    Views whose reprojection error is far above the camera's median (a misdetected or blurred
    board) are dropped and the camera recalibrated once without them.
    """
    keys = sorted(views.detections)
    where = f"camera '{views.name}' ({views.source})"
    if len(keys) < cfg.min_views:
        raise InputError(
            f"{where}: board found in {len(keys)} of {views.frames_seen} frames, need at least {cfg.min_views} "
            "(more views of the board, a better-lit board, or the right --squares)"
        )
    first = _calibrate_views(views, board, cfg, keys)
    med = float(np.median(list(first.view_errors.values())))
    bad = [k for k, e in first.view_errors.items() if e > cfg.view_outlier_ratio * med and e > cfg.view_outlier_floor_px]
    if not bad or len(keys) - len(bad) < cfg.min_views:
        return first
    result = _calibrate_views(views, board, cfg, [k for k in keys if k not in bad])
    result.dropped_views = bad
    return result


def _calibrate_views(views: CameraViews, board: Board, cfg: CalibrationConfig, keys: list[str]) -> IntrinsicResult:
    import cv2

    obj_all = board.object_points().astype(np.float32)
    obj = [obj_all[views.detections[k].ids] for k in keys]
    img = [views.detections[k].xy.astype(np.float32).reshape(-1, 1, 2) for k in keys]
    flags = cv2.CALIB_FIX_K3 if cfg.fix_k3 else 0
    w, h = views.size
    try:
        rms, k, dist, rvecs, tvecs = cv2.calibrateCamera(obj, img, (w, h), None, None, flags=flags)
    except cv2.error as exc:
        raise InputError(f"camera '{views.name}' ({views.source}): OpenCV cannot calibrate from these views "
                         f"({str(exc).strip().splitlines()[-1]})") from None
    dist = np.asarray(dist, dtype=float).ravel()
    cam = CameraModel(views.name, (w, h), k, dist, error=float(rms))
    poses, errors = {}, {}
    for key, o, p, rv, tv in zip(keys, obj, img, rvecs, tvecs, strict=True):
        proj, _ = cv2.projectPoints(o, rv, tv, k, dist)
        errors[key] = _rms(proj.reshape(-1, 2) - p.reshape(-1, 2))
        poses[key] = (np.asarray(rv, dtype=float).ravel(), np.asarray(tv, dtype=float).ravel())
    return IntrinsicResult(cam, keys, poses, errors)


def _pose_matrix(rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    from dataset_tools.vision.cameras import rodrigues

    t = np.eye(4)
    t[:3, :3] = rodrigues(rvec)
    t[:3, 3] = tvec
    return t


def _stereo(a: CameraViews, b: CameraViews, ra: IntrinsicResult, rb: IntrinsicResult, board: Board,
            shared: list[str]) -> tuple[np.ndarray, float]:
    """4x4 pose of camera b relative to camera a (X_b = T X_a) and the stereo RMS, px."""
    import cv2

    obj_all = board.object_points().astype(np.float32)
    obj, pa, pb = [], [], []
    for key in shared:
        da, db = a.detections[key], b.detections[key]
        common, ia, ib = np.intersect1d(da.ids, db.ids, return_indices=True)
        if len(common) < 6:
            continue
        obj.append(obj_all[common])
        pa.append(da.xy[ia].astype(np.float32).reshape(-1, 1, 2))
        pb.append(db.xy[ib].astype(np.float32).reshape(-1, 1, 2))
    ca, cb = ra.camera, rb.camera
    if len(obj) < 1:
        raise InputError(f"cameras '{a.name}' and '{b.name}': no shared view shows 6 common board corners")
    try:
        rms, *_, rot, trans, _, _ = cv2.stereoCalibrate(
            obj, pa, pb, ca.matrix, ca.distortion, cb.matrix, cb.distortion, ca.size, flags=cv2.CALIB_FIX_INTRINSIC
        )
    except cv2.error as exc:
        raise InputError(f"cameras '{a.name}' and '{b.name}': OpenCV cannot relate them "
                         f"({str(exc).strip().splitlines()[-1]})") from None
    t = np.eye(4)
    t[:3, :3] = rot
    t[:3, 3] = np.asarray(trans).ravel()
    return t, float(rms)


def calibrate_extrinsics(views: list[CameraViews], intrinsics: dict[str, IntrinsicResult], board: Board,
                         cfg: CalibrationConfig = CalibrationConfig(), world_view: str | None = None,
                         warnings: list[str] | None = None) -> tuple[CameraSet, dict[tuple[str, str], float]]:
    """Poses of all cameras in one world frame. The first camera is the reference.

    With a symmetric board, the views' corner order is settled in place (``views`` detections
    and ``intrinsics`` board poses); views it cannot settle are left out and named in ``warnings``.
    """
    by_name = {v.name: v for v in views}
    symmetric = board.symmetric
    left_out: dict[str, set[str]] = {v.name: set() for v in views}
    if symmetric:
        board_turns.follow_own_views(by_name[views[0].name], intrinsics[views[0].name], board)
    names = [v.name for v in views]
    ref = names[0]
    cam_from_ref = {ref: np.eye(4)}
    pair_errors: dict[tuple[str, str], float] = {}
    while len(cam_from_ref) < len(names):
        best = None
        for placed in cam_from_ref:
            for other in names:
                if other in cam_from_ref:
                    continue
                shared = sorted((set(intrinsics[placed].view_keys) - left_out[placed])
                                & (set(intrinsics[other].view_keys) - left_out[other]))
                if best is None or len(shared) > len(best[2]):
                    best = (placed, other, shared)
        placed, other, shared = best
        if symmetric:
            placed_poses = {n: (intrinsics[n], t) for n, t in cam_from_ref.items()}
            _, unresolved = board_turns.align_to_placed(by_name[other], intrinsics[other], placed_poses, board,
                                                        sorted(intrinsics[other].view_keys))
            if unresolved:
                left_out[other].update(unresolved)
                shared = [k for k in shared if k not in left_out[other]]
                if warnings is not None:
                    warnings.append(
                        f"camera '{other}': the corner order of the symmetric {board.squares[0]} x {board.squares[1]} "
                        f"board (turned by 180 degrees or not) agrees with no other camera in views "
                        f"{', '.join(unresolved)}; left out of the extrinsics")
        if len(shared) < cfg.min_shared_views:
            raise InputError(
                f"camera '{other}' shares {len(shared)} board views with the calibrated cameras, need at least "
                f"{cfg.min_shared_views} (show the board to '{other}' and another camera at the same time)"
            )
        t_other_placed, rms = _stereo(by_name[placed], by_name[other], intrinsics[placed], intrinsics[other], board, shared)
        cam_from_ref[other] = t_other_placed @ cam_from_ref[placed]
        pair_errors[(placed, other)] = rms

    if cfg.world == "camera":
        ref_from_world = np.eye(4)
        world_desc = f"camera '{ref}' (x right, y down, z forward)"
    elif cfg.world == "board":
        ref_from_world, world_desc = _floor_world(views, intrinsics, cam_from_ref, world_view)
    else:
        raise InputError(f"unknown world frame '{cfg.world}' (board or camera)")
    cams = []
    for name in names:
        t = cam_from_ref[name] @ ref_from_world
        c = intrinsics[name].camera
        cams.append(CameraModel(c.name, c.size, c.matrix, c.distortion, rotation_vector(t[:3, :3]), t[:3, 3], c.error))
    meta = {"board": f"{board.kind} {board.squares[0]}x{board.squares[1]} squares of {board.square} m"}
    return CameraSet(tuple(cams), world=world_desc, metadata=meta), pair_errors


def _floor_world(views, intrinsics, cam_from_ref, world_view):
    """ref-camera-from-world for the board lying on the floor in ``world_view`` (default: the
    first view in key order that any camera saw), world = board frame flipped to z up."""
    candidates = sorted({k for v in views for k in v.detections})
    key = world_view if world_view is not None else candidates[0]
    for v in views:
        if key in intrinsics[v.name].board_poses:
            rvec, tvec = intrinsics[v.name].board_poses[key]
            cam_from_board = _pose_matrix(rvec, tvec)
            board_from_world = np.eye(4)
            board_from_world[:3, :3] = FLOOR_FROM_BOARD
            ref_from_cam = np.linalg.inv(cam_from_ref[v.name])
            return ref_from_cam @ cam_from_board @ board_from_world, f"board on the floor in view {key} (z up)"
    raise InputError(f"world view '{key}': no camera found the board in it (views with the board: {', '.join(candidates[:10])}...)")


def quality_findings(cams: CameraSet, cfg: CalibrationConfig = CalibrationConfig()) -> tuple[list[str], list[str]]:
    """(refusals, warnings), one line each, naming the camera."""
    refuse, warn = [], []
    for c in cams.cameras:
        probs = c.plausibility_problems()
        if probs:
            refuse.append(f"camera '{c.name}': implausible calibration: {'; '.join(probs)}")
        if c.error > cfg.refuse_px:
            refuse.append(f"camera '{c.name}': reprojection error {c.error:.2f} px is above {cfg.refuse_px:g} px")
        elif c.error > cfg.warn_px:
            warn.append(f"camera '{c.name}': reprojection error {c.error:.2f} px is above {cfg.warn_px:g} px")
    if len(cams) >= 2:
        for c in cams.cameras:
            others = [o.error for o in cams.cameras if o.name != c.name and math.isfinite(o.error)]
            if not others:
                continue
            med = float(np.median(others))
            if c.error > cfg.outlier_floor_px and c.error > cfg.outlier_ratio * max(med, 1e-9):
                msg = (
                    f"camera '{c.name}': reprojection error {c.error:.2f} px is {c.error / max(med, 1e-9):.1f}x the other "
                    f"cameras' median {med:.2f} px (out of focus, moved during capture, or wrong board?)"
                )
                (warn if cfg.allow_outliers else refuse).append(msg)
    return refuse, warn


def calibrate(views: list[CameraViews], board: Board, cfg: CalibrationConfig = CalibrationConfig(),
              world_view: str | None = None, log: Callable[[str], None] | None = None) -> CalibrationResult:
    """Intrinsics for every camera, extrinsics when there are several, and the quality gate.

    Raises InputError (naming the camera) for too few views, too few shared views, or a
    calibration the gate refuses.
    """
    intr = {v.name: calibrate_intrinsics(v, board, cfg) for v in views}
    turn_notes: list[str] = []
    health: list[CameraHealth] = []
    if len(views) > 1:
        # The extrinsics may relabel a symmetric board's views: work on copies of the caller's.
        views = [replace(v, detections=dict(v.detections)) for v in views]
        intr = {n: replace(r, board_poses=dict(r.board_poses)) for n, r in intr.items()}
        cams, pairs = calibrate_extrinsics(views, intr, board, cfg, world_view, turn_notes)
        health = board_health(views, cams)
    else:
        only = intr[views[0].name].camera
        cams, pairs = CameraSet((only,), world="none (single camera)"), {}
    refuse, warn = quality_findings(cams, cfg)
    warn = turn_notes + warn
    disagree = disagreements(health)
    (refuse if cfg.strict else warn).extend(disagree)
    for (a, b), e in pairs.items():
        if e > cfg.refuse_px:
            refuse.append(f"cameras '{a}' and '{b}': stereo reprojection error {e:.2f} px is above {cfg.refuse_px:g} px")
        elif e > cfg.warn_px:
            warn.append(f"cameras '{a}' and '{b}': stereo reprojection error {e:.2f} px is above {cfg.warn_px:g} px")
    if refuse:
        raise InputError("calibration refused: " + " | ".join(refuse))
    if log:
        for w in warn:
            log(f"warning: {w}")
    return CalibrationResult(cams, intr, pairs, warn, health)


def board_health(views: list[CameraViews], cams: CameraSet) -> list[CameraHealth]:
    """Camera health over the views two or more cameras share: each view's board corners are
    triangulated from every camera that found them (RANSAC over cameras) and reprojected."""
    from dataset_tools.vision.triangulation import TriangulationConfig, reprojection_errors, triangulate_rays

    by_name = {v.name: v for v in views}
    names = list(cams.names)
    keys = sorted({k for v in views for k in v.detections if sum(k in w.detections for w in views) >= 2})
    blocks = []
    for key in keys:
        ids = sorted({int(i) for v in views if key in v.detections for i in v.detections[key].ids})
        where = {i: n for n, i in enumerate(ids)}
        block = np.full((len(ids), len(names), 2), np.nan)
        for c, name in enumerate(names):
            det = by_name[name].detections.get(key)
            if det is None:
                continue
            cam = cams[name]
            und = cam.undistort_points(det.xy[None])[0]
            rows = [where[int(i)] for i in det.ids]
            block[rows, c, 0] = (und[:, 0] - cam.cx) / cam.fx
            block[rows, c, 1] = (und[:, 1] - cam.cy) / cam.fy
        blocks.append(block)
    if not blocks:
        return []
    rays = np.concatenate(blocks)
    conf = np.isfinite(rays).all(axis=-1).astype(float)
    rt = np.stack([np.hstack([c.rotation, c.tvec[:, None]]) for c in cams.cameras])
    focal = np.array([[c.fx, c.fy] for c in cams.cameras])
    x, _, inliers = triangulate_rays(rays, conf, rt, focal, TriangulationConfig())
    return camera_health(names, conf > 0, inliers, reprojection_errors(x, rays, rt, focal))
