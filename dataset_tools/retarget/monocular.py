"""Monocular fit: one calibrated camera and 2D keypoints of a robot -> base pose and joint angles.

Each frame's configuration (free-flyer base + joints) minimises, by Levenberg-Marquardt steps
with Pinocchio kinematics and frame Jacobians,

    sum_points c_j |project(p_j(q)) - uv_j|^2 / sigma_px^2          reprojection
    + |difference(q_pred, q)|^2_W                                    smoothness (constant velocity)
    + w_lim sum max(0, q - upper, lower - q)^2                       joint limits (validation)
    + w_br sum_knees min(0, branch_k KFE_k)^2                        the knee stays on its branch
    + w_gnd sum_feet min(0, z_k - r)^2                               no ground penetration
    + w_con sum_feet [z_k - r < contact height] (z_k - r)^2          low feet rest on the ground (optional)

The first frame starts from the robot's default pose with the base from ``cv2.solvePnP`` of the
visible points. Keypoints sit on robot frames at fixed offsets (``PointMap``): by default the
render rig's markers (``vision.render_rig.solo8_markers``) and <leg>_HIP/_KNEE/_FOOT.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path

import numpy as np

from dataset_tools.files import InputError, read_toml


@dataclass(frozen=True)
class MonocularConfig:
    fps: float = 50.0  # clip rate, Hz
    pixel_sigma: float = 1.0  # px, keypoint noise (a marker tracker: < 1 px; docs/dataset/video.md)
    min_confidence: float = 0.5  # keypoints below are ignored (DOMAIN.md section 6: threshold 0.6-0.8 for DLC)
    min_points: int = 4  # fewer usable keypoints in a frame: the frame is rejected (prediction kept)
    smooth_pos_m: float = 0.05  # per-frame base position change allowed around the constant-velocity prediction
    smooth_rot_rad: float = 0.2
    smooth_joint_rad: float = 0.5  # (weak: the keypoints decide where they see; measured on the rig)
    limit_weight: float = 100.0  # 1/rad beyond the validation limits
    branch_weight: float = 100.0  # 1/rad of knee bend on the wrong side (robots/solo8.toml legs.knee_branch)
    ground_weight: float = 1000.0  # 1/m below the ground
    contact_height_m: float = 0.0  # feet lower than this are pulled onto the ground (0: off; e.g. 0.01 for
    # a walking robot: the pull biases motions whose feet pass close above the ground)...
    contact_sigma_m: float = 0.02  # ...with this softness
    # A leg none of whose lower-leg points (on or below its knee) is seen in a frame is unobserved
    # there: its joints follow the priors only. Hidden stretches up to this long, with the leg seen
    # on both sides, are filled by a cubic spline through the leg's fitted frames; the rest stay flagged
    # (MonocularResult.unobserved, metric unobserved_leg_fraction).
    max_fill_gap_s: float = 0.5
    iterations: int = 8  # Levenberg-Marquardt steps per frame (40 on the first)
    damping: float = 1e-3  # initial LM damping (divided by 3 after a kept step, times 10 after a refused one)


@dataclass(frozen=True)
class PointMap:
    names: tuple[str, ...]
    frames: tuple[str, ...]  # Pinocchio frame of each point
    offsets: np.ndarray  # (P, 3) m in that frame


def default_point_map(robot) -> PointMap:
    from dataset_tools.vision.render_rig import solo8_markers

    names, frames, offsets = [], [], []
    for m in solo8_markers():
        names.append(m.name)
        frames.append(m.body)
        offsets.append(m.pos)
    for leg, foot in zip(robot.leg_names, robot.foot_frames, strict=True):
        for role, frame in (("HIP", f"{leg}_HFE"), ("KNEE", f"{leg}_KFE"), ("FOOT", foot)):
            if f"{leg}_{role}" not in names:
                names.append(f"{leg}_{role}")
                frames.append(frame)
                offsets.append((0.0, 0.0, 0.0))
    return PointMap(tuple(names), tuple(frames), np.array(offsets, dtype=float))


def load_point_map(path: str | Path, robot) -> PointMap:
    """TOML: ``[points] NAME = { frame = "FL_FOOT", offset = [0, 0.026, 0] }`` (Pinocchio frame
    names of the robot; offset in m in that frame)."""
    path = Path(path)
    raw = read_toml(path, "point map")
    pts = raw.get("points")
    if not isinstance(pts, dict) or not pts:
        raise InputError("point map needs a [points] table: NAME = { frame = ..., offset = [x, y, z] }", path)
    model = robot.pinocchio_model()
    names, frames, offsets = [], [], []
    for name, entry in pts.items():
        frame = entry.get("frame") if isinstance(entry, dict) else None
        if not isinstance(frame, str) or not model.existFrame(frame):
            raise InputError(f"point '{name}': frame {frame!r} is not a frame of {robot.name}", path)
        off = entry.get("offset", [0.0, 0.0, 0.0])
        if not (isinstance(off, list) and len(off) == 3):
            raise InputError(f"point '{name}': offset must be three numbers (m)", path)
        names.append(name)
        frames.append(frame)
        offsets.append([float(v) for v in off])
    return PointMap(tuple(names), tuple(frames), np.array(offsets))


def _skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


class _Model:
    def __init__(self, robot, points: PointMap):
        import pinocchio as pin

        self.pin = pin
        self.robot = robot
        self.model = robot.pinocchio_model()
        self.data = self.model.createData()
        self.frame_ids = [self.model.getFrameId(f) for f in points.frames]
        self.offsets = points.offsets
        self.foot_ids = [self.model.getFrameId(f) for f in robot.foot_frames]

    def update(self, q, jacobians: bool):
        pin = self.pin
        if jacobians:
            pin.computeJointJacobians(self.model, self.data, q)
        else:
            pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)

    def point(self, j):
        f = self.data.oMf[self.frame_ids[j]]
        return f.translation + f.rotation @ self.offsets[j]

    def point_jacobian(self, j):
        pin = self.pin
        fid = self.frame_ids[j]
        jac = pin.getFrameJacobian(self.model, self.data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        arm = self.data.oMf[fid].rotation @ self.offsets[j]
        return jac[:3] - _skew(arm) @ jac[3:]


@dataclass
class MonocularResult:
    t: np.ndarray
    q: np.ndarray
    base_pos: np.ndarray
    base_quat_xyzw: np.ndarray
    feet_target: np.ndarray  # (T, L, 3): the fitted feet (the fit has no separate targets)
    stance: np.ndarray
    limit_flags: np.ndarray
    lateral_residual: np.ndarray
    reach_residual: np.ndarray
    rejected: np.ndarray
    reprojection_rms_px: np.ndarray  # (T,)
    steps: list
    scale: float = 1.0
    unobserved: np.ndarray | None = None  # (T, L) bool: the leg was not seen and not interpolated


def leg_point_masks(m: _Model, robot) -> np.ndarray:
    """(L, P) bool: point j moves with leg l's knee joint (it constrains both of the leg's joints)."""
    model = m.model
    masks = np.zeros((len(robot.leg_names), len(m.frame_ids)), bool)
    for leg_i, leg in enumerate(robot.leg_names):
        below_knee = set(model.subtrees[model.getJointId(f"{leg}_KFE")])
        masks[leg_i] = [model.frames[fid].parentJoint in below_knee for fid in m.frame_ids]
    return masks


def fill_hidden_legs(q: np.ndarray, observed: np.ndarray, leg_joints: list[list[int]], max_gap: int):
    """Fill each leg's joint columns of q (T, J) across runs of unobserved frames that are at most
    ``max_gap`` frames long and have observed frames on both sides, with a cubic spline through
    the leg's observed frames (smooth motion: a 0.17 s gap of the rig's motion was 0.2 rad off
    with linear interpolation, ~0.1 with the spline). Returns the filled q and the (T, L) mask
    of frames still unobserved."""
    from scipy.interpolate import CubicSpline

    q = q.copy()
    left = ~observed
    frames = np.arange(len(q))
    for leg_i, cols in enumerate(leg_joints):
        seen = observed[:, leg_i]
        fill = np.zeros(len(q), bool)
        edges = np.flatnonzero(np.diff(np.r_[0, (~seen).astype(int), 0]))  # starts and ends of hidden runs
        for start, end in zip(edges[::2], edges[1::2], strict=True):
            if start > 0 and end < len(q) and end - start <= max_gap:
                fill[start:end] = True
        if fill.any():
            spline = CubicSpline(frames[seen], q[seen][:, cols], axis=0, bc_type="natural")
            q[np.ix_(fill, cols)] = spline(frames[fill])
            left[fill, leg_i] = False
    return q, left


def _initial_pose(m: _Model, uv: np.ndarray, ok: np.ndarray, cam, robot) -> np.ndarray:
    """Default joints; base pose from solvePnP of the visible points on the default-pose robot."""
    import cv2

    q = np.concatenate([[0, 0, 0, 0, 0, 0, 1.0], robot.default_pose])
    m.update(q, False)
    obj = np.array([m.point(j) for j in range(len(m.frame_ids))])[ok]
    flag = cv2.SOLVEPNP_ITERATIVE if ok.sum() >= 6 else cv2.SOLVEPNP_EPNP
    good, rvec, tvec = cv2.solvePnP(obj, uv[ok], cam.matrix, None, flags=flag)
    if not good:
        raise InputError("monocular fit: the first frame's pose cannot be found (solvePnP failed)")
    r_cb = cv2.Rodrigues(rvec)[0]  # base -> camera
    r_wc = cam.rotation.T
    rot = r_wc @ r_cb
    pos = r_wc @ (tvec.ravel() - cam.tvec)
    q[:3] = pos
    q[3:7] = m.pin.Quaternion(rot).coeffs()
    return q


def fit_monocular(kp, cam, robot, points: PointMap | None = None, config: MonocularConfig = MonocularConfig(),
                  path=None) -> MonocularResult:
    """kp: Keypoints2D (names of ``points``); cam: vision.cameras.CameraModel.

    The keypoints that name robot points are kept, every clip frame is fitted in turn
    (``_fit_frames``), then hidden legs are bridged, the joints clamped and the contacts found
    (``_monocular_result``)."""
    cfg = config
    known, pm, kp = _known_points(kp, points or default_point_map(robot), cfg.min_points, path)
    m = _Model(robot, pm)
    t_src = kp.t - kp.t[0]
    n_out = int(np.floor(t_src[-1] * cfg.fps + 1e-9)) + 1
    t = np.arange(n_out) / cfg.fps
    fits = _fit_frames(m, kp, t_src, t, cam, robot, cfg, path)
    return _monocular_result(t, fits, known, cam, robot, cfg)


def _known_points(kp, points: PointMap, min_points: int, path):
    """The keypoint names that are robot points (in the keypoints' order), the point map and the
    keypoints narrowed to them. Refuses keypoints that name fewer than ``min_points``."""
    known = [n for n in kp.names if n in points.names]
    if len(known) < min_points:
        raise InputError(f"monocular fit: keypoints {list(kp.names)} name fewer than {min_points} robot points "
                         f"(known: {', '.join(points.names)})", path)
    sel = [points.names.index(n) for n in known]
    pm = PointMap(tuple(known), tuple(points.frames[i] for i in sel), points.offsets[sel])
    return known, pm, kp.select(known)


class _FrameCost:
    """One frame's cost (the module docstring's terms): stacked weighted residuals and their
    Jacobian at a configuration, and the reprojection error of the fitted one."""

    def __init__(self, m: _Model, cam, robot, cfg: MonocularConfig):
        self.m, self.robot, self.cfg = m, robot, cfg
        self.nv, self.nj = m.model.nv, robot.num_joints
        self.lo, self.hi = robot.validation_limits.lower, robot.validation_limits.upper
        self.kfe_idx = np.array([robot.joint_names.index(f"{leg}_KFE") for leg in robot.leg_names])
        self.branch = np.array(robot.knee_branch, dtype=float)
        self.r_cw, self.t_cw = cam.rotation, cam.tvec
        self.fx, self.fy, self.cx, self.cy = cam.fx, cam.fy, cam.cx, cam.cy
        self.prior_w = np.r_[np.full(3, 1 / cfg.smooth_pos_m), np.full(3, 1 / cfg.smooth_rot_rad),
                             np.full(self.nj, 1 / cfg.smooth_joint_rad)]

    def _pixel(self, pc):
        """Pinhole projection of a camera-frame point (the keypoints are undistorted)."""
        return np.array([self.fx * pc[0] / pc[2] + self.cx, self.fy * pc[1] / pc[2] + self.cy])

    def residuals(self, q, ok, uv, conf, pred, use_prior):
        """Stacked weighted residuals and their Jacobian (rows, nv) at q; None without any row.
        ok, uv, conf: the frame's usable points, their pixels and confidences; pred: the
        constant-velocity prediction the smoothness prior pulls towards (when use_prior)."""
        m = self.m
        m.update(q, True)
        rows, res = self._reprojection_rows(ok, uv, conf)
        if use_prior:
            rows.append(np.diag(self.prior_w))
            res.append(self.prior_w * m.pin.difference(m.model, pred, q))
        self._penalty_rows(q, rows, res)
        return (np.vstack(rows), np.concatenate(res)) if rows else None

    def _reprojection_rows(self, ok, uv, conf):
        """Pixel residuals (weighted by sqrt(confidence) / sigma) of the points in front of the camera."""
        m, cfg, fx, fy = self.m, self.cfg, self.fx, self.fy
        rows, res = [], []
        for j in np.flatnonzero(ok):
            p = m.point(j)
            pc = self.r_cw @ p + self.t_cw
            z = pc[2]
            if z <= 1e-6:
                continue
            w = np.sqrt(conf[j]) / cfg.pixel_sigma
            dproj = np.array([[fx / z, 0, -fx * pc[0] / z**2], [0, fy / z, -fy * pc[1] / z**2]])
            rows.append(w * dproj @ self.r_cw @ m.point_jacobian(j))
            res.append(w * (self._pixel(pc) - uv[j]))
        return rows, res

    def _penalty_rows(self, q, rows, res):
        """Append the joint-limit, knee-branch and ground (and contact) rows that are active at q."""
        m, cfg, nj, nv, kfe_idx = self.m, self.cfg, self.nj, self.nv, self.kfe_idx
        pin = m.pin
        qj = q[7:]
        over = np.maximum(qj - self.hi, 0) - np.maximum(self.lo - qj, 0)
        if np.any(over):
            jl = np.zeros((nj, nv))
            jl[:, 6:] = np.diag((over != 0) * cfg.limit_weight)
            rows.append(jl)
            res.append(cfg.limit_weight * over)
        bend = self.branch * q[7 + kfe_idx]
        if np.any(bend < 0):
            jb = np.zeros((len(kfe_idx), nv))
            jb[np.arange(len(kfe_idx)), 6 + kfe_idx] = cfg.branch_weight * self.branch * (bend < 0)
            rows.append(jb)
            res.append(cfg.branch_weight * np.minimum(bend, 0.0))
        for fid in m.foot_ids:
            h = m.data.oMf[fid].translation[2] - self.robot.foot_radius
            if h < cfg.contact_height_m:
                jz = pin.getFrameJacobian(m.model, m.data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[2]
                w = cfg.ground_weight if h < 0 else 1 / cfg.contact_sigma_m
                rows.append(w * jz[None])
                res.append(np.array([w * h]))

    def reprojection_rms(self, q, ok, uv) -> float:
        """RMS pixel error of the usable points at q (NaN without any)."""
        m = self.m
        m.update(q, False)
        err = [np.hypot(*(self._pixel(self.r_cw @ m.point(j) + self.t_cw) - uv[j])) for j in np.flatnonzero(ok)]
        return float(np.sqrt(np.mean(np.square(err)))) if err else np.nan


def _levenberg_marquardt(residuals, m: _Model, q, iterations: int, damping: float):
    """Up to ``iterations`` damped Gauss-Newton steps from q; a step is kept only when it lowers
    the cost (plain Gauss-Newton steps diverged on frames where a foot leaves the view: 0.1 px ->
    270 px in one frame). Returns the last kept q, or None when the cost has no row at q."""
    lin = residuals(q)
    if lin is None:
        return None
    nv = m.model.nv
    for _ in range(iterations):
        J, e = lin
        dv = -np.linalg.solve(J.T @ J + damping * np.eye(nv), J.T @ e)
        q_try = m.pin.integrate(m.model, q, dv)
        lin_try = residuals(q_try)
        if lin_try is not None and lin_try[1] @ lin_try[1] <= e @ e:
            q, lin = q_try, lin_try
            damping = max(damping / 3.0, 1e-9)
            if dv @ dv < 1e-16:
                break
        else:
            damping *= 10.0
            if damping > 1e8:
                break
    return q


@dataclass
class _FrameFits:
    q: np.ndarray  # (T, nq) fitted configurations: base position, quaternion x y z w, joints
    rms: np.ndarray  # (T,) px
    rejected: np.ndarray  # (T,) bool: too few usable keypoints (or no cost row): the prediction kept
    observed: np.ndarray  # (T, L) bool: a lower-leg point of the leg was usable


def _fit_frames(m: _Model, kp, t_src, t, cam, robot, cfg: MonocularConfig, path) -> _FrameFits:
    """Fit the clip frames in order, each from the keypoints of the nearest source frame (a
    keypoint is not interpolated across detections): the first from solvePnP with more steps,
    the others from the constant-velocity prediction with the smoothness prior."""
    from tqdm import tqdm

    pin, model = m.pin, m.model
    n_out = len(t)
    uv_all = cam.undistort_points(kp.xy)
    conf = np.where(np.isfinite(uv_all).all(axis=2), kp.confidence, 0.0)
    src_idx = np.clip(np.searchsorted(t_src, t - 0.5 / max(cfg.fps, 1e-9)), 0, len(t_src) - 1)
    cost = _FrameCost(m, cam, robot, cfg)
    out = np.empty((n_out, model.nq))
    rms = np.full(n_out, np.nan)
    rejected = np.zeros(n_out, bool)
    leg_masks = leg_point_masks(m, robot)
    observed = np.zeros((n_out, len(robot.leg_names)), bool)
    q = q_prev = v_prev = None
    for k in tqdm(range(n_out), desc="monocular fit", unit="frame", disable=n_out < 500, leave=False):
        s = src_idx[k]
        ok = conf[s] >= cfg.min_confidence
        observed[k] = (leg_masks & ok[None]).any(axis=1) if ok.sum() >= cfg.min_points else False
        uv = uv_all[s]
        if q is None:
            if ok.sum() < max(cfg.min_points, 4):
                raise InputError(f"monocular fit: the first frame has {int(ok.sum())} usable keypoints (need 4)", path)
            q = _initial_pose(m, uv, ok, cam, robot)
            pred, its, use_prior = q.copy(), 5 * cfg.iterations, False
        else:
            pred = pin.integrate(model, q, v_prev) if v_prev is not None else q.copy()
            q, its, use_prior = pred.copy(), cfg.iterations, True
        if ok.sum() < cfg.min_points:
            rejected[k] = True
        elif its:
            residuals = partial(cost.residuals, ok=ok, uv=uv, conf=conf[s], pred=pred, use_prior=use_prior)
            fitted = _levenberg_marquardt(residuals, m, q, its, cfg.damping)
            if fitted is None:
                rejected[k] = True
            else:
                q = fitted
        rms[k] = cost.reprojection_rms(q, ok, uv)
        if q_prev is not None:
            v_prev = pin.difference(model, q_prev, q)
        q_prev = q.copy()
        out[k] = q
    return _FrameFits(out, rms, rejected, observed)


def _monocular_result(t, fits: _FrameFits, known, cam, robot, cfg: MonocularConfig) -> MonocularResult:
    """Sign-continuous base quaternions, hidden legs bridged (``fill_hidden_legs``), the joints
    clamped to the validation limits, the fitted feet and their contacts, and the provenance."""
    from dataset_tools.retarget.kinematics import RobotKinematics
    from dataset_tools.retarget.pipeline import ContactConfig, clamp_limits, detect_contacts

    out, rms, rejected, observed = fits.q, fits.rms, fits.rejected, fits.observed
    n_out = len(t)
    quat = out[:, 3:7].copy()
    for k in range(1, n_out):
        if quat[k] @ quat[k - 1] < 0:
            quat[k] = -quat[k]
    leg_joints = [[robot.joint_names.index(f"{leg}_{j}") for j in ("HFE", "KFE")] for leg in robot.leg_names]
    max_gap = int(round(cfg.max_fill_gap_s * cfg.fps))
    out[:, 7:], unobserved = fill_hidden_legs(out[:, 7:], observed, leg_joints, max_gap)
    filled = (~observed & ~unobserved).sum(axis=0)
    q_joints, flags, s_lim = clamp_limits(out[:, 7:], robot)
    kin = RobotKinematics(robot)
    feet = kin.feet(out[:, :3], quat, q_joints)
    stance, s_contact = detect_contacts(feet, cfg.fps, robot.foot_radius, ContactConfig())
    zeros = np.zeros(feet.shape[:2])
    steps = [{"stage": "monocular_fit", "camera": cam.name, "points": list(known), **asdict(cfg),
              "reprojection_rms_px_median": float(np.nanmedian(rms)), "rejected_frames": int(rejected.sum()),
              "hidden_leg_frames_interpolated": dict(zip(robot.leg_names, filled.tolist(), strict=True)),
              "unobserved_leg_frames": dict(zip(robot.leg_names, unobserved.sum(axis=0).tolist(), strict=True))},
             s_lim, s_contact | {"note": "contacts of the fitted feet (for the metrics)"},
             {"stage": "base_quaternion", "order": "xyzw", "from": "fitted base orientation"}]
    return MonocularResult(t, q_joints, out[:, :3], quat, feet, stance, flags, zeros, zeros, rejected, rms, steps,
                           unobserved=unobserved)
