"""Keypoints (3D, any skeleton) -> Solo8 joint positions and base orientation, in stages.

Each stage is a function with a typed config; ``retarget`` runs them in order and records every
stage's parameters and figures in ``RetargetResult.steps`` (the clip's ``source.processing``):

1. ``role_points``: the skeleton map's roles (body front/rear/left/right, hip/knee/foot per leg)
   resampled to the clip rate; short gaps interpolated, long gaps refused.
2. ``smooth_points``: Savitzky-Golay (default) or Gaussian smoothing of the source points.
3. ``fit_ground``: a plane through the feet's low samples becomes z = 0; feet below it are raised
   onto it (penetration repair, counted).
4. ``align_heading``: yaw so that the body's mean forward axis is +x, the start above the origin.
5. ``estimate_scale``: the factor from source to robot size (hip height, leg length or fixed);
   all three candidates and the stride are reported.
6. ``base_pose``: orientation from the body points (x: rear -> front, y: right -> left), position
   from the hips (or the body centre) mapped to the robot's hips.
7. ``foot_targets``: robot hip + scaled source hip -> foot offset, in the world; foot spheres
   rest on the ground where the source feet do.
8. ``detect_contacts`` (height and speed with hysteresis, minimum stance) and ``lock_stance_feet``
   (each stance foot held at one ground point, blended in and out: no foot skate).
9. IK: ``LegIK`` (analytic planar legs, knee branch from the robot config) or ``solve_body_ik``
   (Pinocchio damped least squares on the whole body, for targets off the leg planes); optionally
   ``base_trajectory.optimise_base`` after it (stance feet as hard constraints, the base moved
   and smoothed over a window or the whole clip, warm-started from the IK).
10. ``clamp_limits``: joints clamped to the robot's validation limits; the frames are flagged.
11. the base quaternion (x y z w, sign-continuous) from the fitted base orientation.
12. ``limit_joint_speed``: where the peak joint speed is above the limit, "retime" slows the whole
    clip down uniformly by the factor that brings the peak to the limit (every time stretched by
    it, resampled at the clip rate; the factor is in the step record and the quality figures), or
    "limit" rate-limits each joint forwards and backwards and averages the two (a speed-limited
    smoothing that touches only the fast frames).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from dataset_tools.files import InputError
from dataset_tools.retarget.base_trajectory import BaseOptConfig
from dataset_tools.retarget.keypoints import KeypointSeq
from dataset_tools.retarget.skeleton_map import SkeletonMap


@dataclass(frozen=True)
class SmoothConfig:
    method: str = "savgol"  # "savgol", "gaussian" or "none" (DOMAIN.md section 6: Savitzky-Golay or Gaussian)
    window_s: float = 0.21  # Savitzky-Golay window (11 frames at 50 Hz; rounded to an odd frame count)
    order: int = 3  # polynomial order (keeps gait accelerations)
    sigma_s: float = 0.02  # Gaussian sigma


@dataclass(frozen=True)
class GroundConfig:
    enabled: bool = True
    low_fraction: float = 0.3  # each foot's slowest 30 % of samples (below its median height) are ground
    # candidates: stance samples, chosen by speed so that the plane is not biased by noise
    inlier_m: float = 0.01  # refit on candidates within 1 cm of the first plane
    slope_prior_m: float = 0.1  # ridge on the slopes: a direction with less foot spread than this stays level


@dataclass(frozen=True)
class ContactConfig:
    on_height_m: float = 0.02  # touchdown below 2 cm (DOMAIN.md section 6: 0.01-0.03 m)
    off_height_m: float = 0.035  # lift-off above 3.5 cm (hysteresis band)
    on_speed_mps: float = 0.25  # touchdown needs horizontal speed below this
    off_speed_mps: float = 0.6  # lift-off when faster than this
    min_stance_s: float = 0.06  # shorter stances are dropped (blips)
    lock: bool = True  # hold stance feet at one ground point
    blend_s: float = 0.1  # ramp from the source path to the locked point before touchdown / after lift-off


@dataclass(frozen=True)
class IKConfig:
    # "analytic" (planar legs), "body" (Pinocchio whole-body damped least squares) or "auto": body
    # when stance feet are locked (a planar leg keeps a locked foot only if the base moves: the
    # Labrador mocap kept 5.3 cm/s of stance skate with analytic, 0.6 with body), analytic otherwise.
    method: str = "auto"
    clamp_limits: bool = True  # clamp to the robot's validation limits (violations are flagged either way)


@dataclass(frozen=True)
class SpeedConfig:
    mode: str = "retime"  # "retime", "limit" (speed-limited smoothing) or "none"
    limit_radps: float = 20.0  # DOMAIN.md section 6: joint speed warn > 20 rad/s (the quality gate's limit)
    margin: float = 0.98  # aim at this share of the limit (resampling must not land just above it)


@dataclass(frozen=True)
class RetargetConfig:
    fps: float = 50.0  # clip rate, Hz (the policy rate; DOMAIN.md section 6)
    max_gap_s: float = 0.1  # longer runs of missing samples in a mapped point are refused
    smooth: SmoothConfig = field(default_factory=SmoothConfig)
    ground: GroundConfig = field(default_factory=GroundConfig)
    heading: bool = True  # rotate the heading to +x
    # foot_targets: "relative" (robot's stance width), "plane" or "absolute"; "auto": plane for legs
    # without a sideways joint (the Solo8's HFE + KFE cannot reach a sideways offset: relative left
    # the Labrador 3.4 mm of penetration and 2.8 cm/s of skate under body IK), relative otherwise.
    lateral: str = "auto"
    contact: ContactConfig = field(default_factory=ContactConfig)
    ik: IKConfig = field(default_factory=IKConfig)
    body_ik: object = None  # body_ik.BodyIKConfig for ik.method = "body" (None: its defaults)
    # After the IK: the base trajectory re-solved with planted feet held still as hard constraints (off by
    # default: the defaults already pass the gates on the Labrador capture and the tests; see
    # docs/dataset/retargeting.md for the figures with it on).
    base_opt: BaseOptConfig = field(default_factory=BaseOptConfig)
    speed: SpeedConfig = field(default_factory=SpeedConfig)


@dataclass
class RolePoints:
    """Role trajectories, all (T, 3) or (T, L, 3) m, world z up."""

    t: np.ndarray
    front: np.ndarray
    rear: np.ndarray
    left: np.ndarray | None
    right: np.ndarray | None
    hips: np.ndarray | None
    knees: np.ndarray | None
    feet: np.ndarray
    foot_offsets: np.ndarray  # (L, 3) m, base frame

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: v for k in ("front", "rear", "left", "right", "hips", "knees", "feet")
                if (v := getattr(self, k)) is not None}

    def replace(self, **arrays) -> RolePoints:
        kw = {k: getattr(self, k) for k in ("t", "front", "rear", "left", "right", "hips", "knees", "feet", "foot_offsets")}
        kw.update(arrays)
        return RolePoints(**kw)

    def map(self, fn) -> RolePoints:
        return self.replace(**{k: fn(v) for k, v in self.arrays().items()})


@dataclass
class RetargetResult:
    t: np.ndarray  # (T,) s from 0
    q: np.ndarray  # (T, n) rad
    base_pos: np.ndarray  # (T, 3) m (not stored in a clip; used by the metrics)
    base_quat_xyzw: np.ndarray  # (T, 4)
    feet_target: np.ndarray  # (T, L, 3) m world, after locking
    stance: np.ndarray  # (T, L) bool
    limit_flags: np.ndarray  # (T, n) bool: joint outside the validation limits before clamping
    lateral_residual: np.ndarray  # (T, L) m (analytic IK; zeros for the body IK)
    reach_residual: np.ndarray  # (T, L) m
    rejected: np.ndarray  # (T,) bool: frames that needed gap filling beyond one sample
    steps: list[dict]  # the stages and their parameters/figures (provenance)
    scale: float
    retime_factor: float = 1.0  # > 1: the clip was slowed down uniformly by this factor (limit_joint_speed)


# ----------------------------------------------------------------------------- stage 1

def _fill_gaps(x: np.ndarray, t: np.ndarray, max_gap_s: float, what: str, path) -> tuple[np.ndarray, np.ndarray]:
    """Interpolate NaN runs of x (T, 3) shorter than max_gap_s; InputError for longer ones."""
    ok = np.isfinite(x).all(axis=1)
    if ok.all():
        return x, np.zeros(len(t), bool)
    if ok.sum() < 2:
        raise InputError(f"point {what} is missing in {int((~ok).sum())} of {len(t)} frames", path)
    idx = np.flatnonzero(ok)
    gaps = np.diff(t[idx])
    dt = np.median(np.diff(t)) if len(t) > 1 else 0.0
    worst = int(np.argmax(gaps)) if gaps.size else 0
    lead, trail = t[idx[0]] - t[0], t[-1] - t[idx[-1]]
    longest = max(gaps.max(initial=0) - dt, lead, trail)
    if longest > max_gap_s:
        at = t[idx[worst]] if gaps.size and gaps.max() - dt >= max(lead, trail) else (t[0] if lead >= trail else t[idx[-1]])
        raise InputError(f"point {what} is missing for {longest:.3f} s from t = {at:.3f} s "
                         f"(longer than the {max_gap_s} s gap limit)", path)
    out = np.stack([np.interp(t, t[idx], x[idx, k]) for k in range(3)], axis=1)
    return out, ~ok


def role_points(seq: KeypointSeq, smap: SkeletonMap, robot, cfg: RetargetConfig, path=None) -> tuple[RolePoints, np.ndarray, dict]:
    """Role trajectories at the clip rate. Returns (points, filled (T,) bool, step record)."""
    smap.check_points(seq.names, path)
    if seq.num_frames < 2:
        raise InputError(f"only {seq.num_frames} frame(s) of keypoints", path)
    filled_src = np.zeros(seq.num_frames, bool)
    positions = seq.positions.copy()
    positions[seq.confidence <= 0] = np.nan
    fixed = {}
    for name in sorted(smap.point_names()):
        j = seq.index(name)
        fixed[name], f = _fill_gaps(positions[:, j], seq.t, cfg.max_gap_s, f"'{name}'", path)
        filled_src |= f
    t_src = seq.t - seq.t[0]
    n_out = int(np.floor(t_src[-1] * cfg.fps + 1e-9)) + 1
    t = np.arange(n_out) / cfg.fps
    same = len(t) == len(t_src) and np.allclose(t, t_src, atol=1e-9)

    def at_rate(x):
        return x if same else np.stack([np.interp(t, t_src, x[:, k]) for k in range(3)], axis=1)

    def mean(names):
        return at_rate(np.mean([fixed[n] for n in names], axis=0)) if names else None

    legs = [smap.legs[leg] for leg in robot.leg_names]
    has = {r: all(getattr(lm, r) for lm in legs) for r in ("hip", "knee")}
    pts = RolePoints(
        t=t, front=mean(smap.front), rear=mean(smap.rear), left=mean(smap.left), right=mean(smap.right),
        hips=np.stack([mean(lm.hip) for lm in legs], axis=1) if has["hip"] else None,
        knees=np.stack([mean(lm.knee) for lm in legs], axis=1) if has["knee"] else None,
        feet=np.stack([mean(lm.foot) for lm in legs], axis=1),
        foot_offsets=np.array([lm.foot_offset for lm in legs]),
    )
    filled = np.interp(t, t_src, filled_src.astype(float)) > 0
    step = {"stage": "role_points", "fps_in": float(1 / np.median(np.diff(seq.t))), "fps": cfg.fps,
            "max_gap_s": cfg.max_gap_s, "frames_in": seq.num_frames, "frames": n_out,
            "gap_filled_source_frames": int(filled_src.sum()), "skeleton_map": smap.describe()}
    return pts, filled, step


# ----------------------------------------------------------------------------- stage 2

def smooth_points(pts: RolePoints, cfg: SmoothConfig, fps: float) -> tuple[RolePoints, dict]:
    step = {"stage": "smooth_points"} | asdict(cfg)
    if cfg.method == "none":
        return pts, step
    if cfg.method == "savgol":
        from scipy.signal import savgol_filter

        win = max(int(round(cfg.window_s * fps)) | 1, cfg.order + 2 | 1)
        if len(pts.t) < win:
            return pts, step | {"skipped": f"fewer frames ({len(pts.t)}) than the window ({win})"}
        step["window_frames"] = win
        return pts.map(lambda x: savgol_filter(x, win, cfg.order, axis=0, mode="interp")), step
    if cfg.method == "gaussian":
        from scipy.ndimage import gaussian_filter1d

        return pts.map(lambda x: gaussian_filter1d(x, cfg.sigma_s * fps, axis=0, mode="nearest")), step
    raise InputError(f"unknown smoothing method '{cfg.method}' (savgol, gaussian, none)")


# ----------------------------------------------------------------------------- stage 3

def _rotation_taking(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotation taking unit vector a to unit vector b."""
    v, c = np.cross(a, b), float(a @ b)
    if np.linalg.norm(v) < 1e-15:
        return np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


def _transform(pts: RolePoints, rot: np.ndarray, shift: np.ndarray) -> RolePoints:
    return pts.map(lambda x: x @ rot.T + shift)


def fit_ground(pts: RolePoints, cfg: GroundConfig) -> tuple[RolePoints, dict]:
    """The ground under the feet's stance samples becomes z = 0.

    Model: z = a x + b y + c_k for the candidates of foot k (a common slope; each foot's own
    height c_k, since a source foot point is a joint centre or a marker some way above the sole).
    The slopes are ridge-regularised with ``slope_prior_m`` (a walk along a line fixes no lateral
    slope: it stays level). After levelling, each foot's points are lowered by its c_k (minus the
    mean, which moves the whole motion), then any foot sample still below z = 0 is raised onto it
    (penetration repair, counted). ``foot_point_heights_m`` in the record: each foot point's height
    above the feet's mean."""
    step = {"stage": "fit_ground"} | asdict(cfg)
    if not cfg.enabled:
        return pts, step
    feet = pts.feet
    n_leg = feet.shape[1]
    rows, zs = [], []
    for k in range(n_leg):
        z = feet[:, k, 2]
        speed = np.linalg.norm(np.gradient(feet[:, k], axis=0), axis=1) if len(z) > 1 else np.zeros(len(z))
        low = z <= np.median(z)
        slow = speed <= np.quantile(speed[low], min(cfg.low_fraction / 0.5, 1.0))
        c = feet[low & slow, k]
        onehot = np.zeros((len(c), n_leg))
        onehot[:, k] = 1.0
        rows.append(np.c_[c[:, :2], onehot])
        zs.append(c[:, 2])
    A, z = np.concatenate(rows), np.concatenate(zs)

    def solve(A, z):
        centred = A.copy()
        centred[:, :2] -= A[:, :2].mean(axis=0)
        reg = np.zeros((2, n_leg + 2))
        reg[0, 0] = reg[1, 1] = cfg.slope_prior_m * np.sqrt(len(A))
        coef = np.linalg.lstsq(np.r_[centred, reg], np.r_[z, np.zeros(2)], rcond=None)[0]
        coef[2:] -= coef[:2] @ A[:, :2].mean(axis=0)  # back to z = a x + b y + c_k
        return coef

    coef = solve(A, z)
    resid = z - A @ coef
    inl = np.abs(resid) < cfg.inlier_m
    if inl.sum() > n_leg + 2:
        coef = solve(A[inl], z[inl])
    heights = coef[2:]
    normal = np.array([-coef[0], -coef[1], 1.0])
    normal /= np.linalg.norm(normal)
    rot = _rotation_taking(normal, np.array([0.0, 0.0, 1.0]))
    # A point on the plane (at the mean foot height) goes to the origin's height.
    out = _transform(pts, rot, -rot @ np.array([0.0, 0.0, heights.mean()]))
    feet = out.feet.copy()
    feet[..., 2] -= (heights - heights.mean())[None, :] / normal[2]
    below = feet[..., 2] < 0
    depth = float(-feet[..., 2].min(initial=0.0))
    feet[..., 2] = np.maximum(feet[..., 2], 0.0)
    step.update(tilt_deg=float(np.degrees(np.arccos(np.clip(normal[2], -1, 1)))),
                foot_point_heights_m=(heights - heights.mean()).round(5).tolist(), penetrating_samples=int(below.sum()),
                max_penetration_m=depth)
    return out.replace(feet=feet), step


# ----------------------------------------------------------------------------- stage 4

def align_heading(pts: RolePoints, enabled: bool = True) -> tuple[RolePoints, dict]:
    step = {"stage": "align_heading", "enabled": enabled}
    if not enabled:
        return pts, step
    fwd = np.mean(pts.front - pts.rear, axis=0)
    yaw = float(np.arctan2(fwd[1], fwd[0]))
    c, s = np.cos(-yaw), np.sin(-yaw)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    centre = (pts.hips.mean(axis=1) if pts.hips is not None else (pts.front + pts.rear) / 2)[0]
    shift = -rot @ np.array([centre[0], centre[1], 0.0])
    step["yaw_removed_deg"] = float(np.degrees(yaw))
    return _transform(pts, rot, shift), step


# ----------------------------------------------------------------------------- stage 5

def estimate_scale(pts: RolePoints, smap: SkeletonMap, robot, leg_ik) -> tuple[float, dict]:
    """Source -> robot scale factor. Candidates (all reported): robot standing height / median
    source hip height; robot leg length / median source hip-knee-foot length; the mode picks one."""
    cand = {}
    leg_len = float(np.mean([leg.thigh_length + leg.shin_length for leg in leg_ik.legs]))
    if pts.hips is not None:
        cand["height"] = robot.standing_height / float(np.median(pts.hips[..., 2]))
    if pts.hips is not None and pts.knees is not None:
        src = np.linalg.norm(pts.knees - pts.hips, axis=-1) + np.linalg.norm(pts.feet - pts.knees, axis=-1)
        cand["leg_length"] = leg_len / float(np.median(src))
    scale = smap.scale_value if smap.scale_mode == "fixed" else cand[smap.scale_mode]
    if not (np.isfinite(scale) and scale > 0):
        raise InputError(f"scale factor {scale} from mode '{smap.scale_mode}' is not positive (hips below the ground?)")
    centre = pts.hips.mean(axis=1) if pts.hips is not None else (pts.front + pts.rear) / 2
    dist = float(np.linalg.norm(centre[-1, :2] - centre[0, :2]))
    step = {"stage": "estimate_scale", "mode": smap.scale_mode, "scale": scale,
            "candidates": cand, "source_distance_m": dist, "robot_distance_m": dist * scale,
            "robot_leg_length_m": leg_len, "robot_standing_height_m": robot.standing_height}
    return float(scale), step


# ----------------------------------------------------------------------------- stage 6

def base_orientation(pts: RolePoints, left_hips: list[int], right_hips: list[int]) -> np.ndarray:
    """(T, 3, 3) base rotation: x from rear to front, y from right to left (orthogonalised), z = x cross y."""
    x = pts.front - pts.rear
    if pts.left is not None and pts.right is not None:
        y = pts.left - pts.right
    else:
        y = pts.hips[:, left_hips].mean(axis=1) - pts.hips[:, right_hips].mean(axis=1)
    x = x / np.linalg.norm(x, axis=1, keepdims=True)
    y = y - x * np.sum(x * y, axis=1, keepdims=True)
    y = y / np.linalg.norm(y, axis=1, keepdims=True)
    return np.stack([x, y, np.cross(x, y)], axis=2)


def base_pose(pts: RolePoints, scale: float, hips_base: np.ndarray, leg_names) -> tuple[np.ndarray, np.ndarray, dict]:
    """Base rotation (T, 3, 3) and position (T, 3) m: the robot's hip centre on the scaled source hip centre."""
    left = [i for i, n in enumerate(leg_names) if n.endswith("L")]
    right = [i for i, n in enumerate(leg_names) if n.endswith("R")]
    rot = base_orientation(pts, left, right)
    if pts.hips is not None:
        centre, c_robot = pts.hips.mean(axis=1), hips_base.mean(axis=0)
    else:
        centre, c_robot = (pts.front + pts.rear) / 2, np.zeros(3)
    pos = scale * centre - rot @ c_robot
    step = {"stage": "base_pose", "orientation": "x: rear->front, y: right->left (orthogonalised)",
            "position": "robot hip centre on the scaled source hip centre" if pts.hips is not None
            else "base origin on the scaled body centre"}
    return rot, pos, step


# ----------------------------------------------------------------------------- stage 7

def foot_targets(pts: RolePoints, scale: float, rot: np.ndarray, pos: np.ndarray, hips_base: np.ndarray,
                 foot_radius: float, lateral_base: np.ndarray, lateral: str = "relative") -> tuple[np.ndarray, np.ndarray, dict]:
    """World foot-frame targets (T, L, 3) m: robot hip + scale x (source foot - source hip), in the
    base frame. ``lateral = "relative"``: the source's mean sideways hip -> foot offset is replaced by
    the robot's (``lateral_base`` (L,) m, the leg planes' y), only its variation is kept (an animal's
    feet stand under its body, a Solo8's under its hips); "plane" drops the sideways offset (targets
    in the leg planes of the estimated base); "absolute" keeps it. The whole motion is
    raised by the foot radius so that feet on the ground put their spheres on it. Returns (feet,
    base position raised likewise, step)."""
    feet_src = pts.feet + np.einsum("tij,lj->tli", rot, pts.foot_offsets)
    hips_src = pts.hips if pts.hips is not None else (
        (pts.front + pts.rear)[:, None] / 2 + np.einsum("tij,lj->tli", rot, hips_base) / scale)
    rel_base = scale * np.einsum("tji,tlj->tli", rot, feet_src - hips_src)  # (T, L, 3) base frame
    step = {"stage": "foot_targets", "raised_by_foot_radius_m": foot_radius, "lateral": lateral,
            "relative_to": "robot hips"}
    if lateral == "relative":
        mean_y = rel_base[..., 1].mean(axis=0)
        rel_base[..., 1] += (lateral_base - hips_base[:, 1]) - mean_y
        step["source_mean_lateral_m"] = mean_y.round(5).tolist()
    elif lateral == "plane":
        rel_base[..., 1] = lateral_base - hips_base[:, 1]
    elif lateral != "absolute":
        raise InputError(f"unknown lateral mode '{lateral}' (auto, relative, plane, absolute)")
    feet = pos[:, None] + np.einsum("tij,tlj->tli", rot, hips_base[None] + rel_base)
    lift = np.array([0.0, 0.0, foot_radius])
    return feet + lift, pos + lift, step


# ----------------------------------------------------------------------------- stage 8

def detect_contacts(feet: np.ndarray, fps: float, foot_radius: float, cfg: ContactConfig) -> tuple[np.ndarray, dict]:
    """(T, L) bool stance, by height above the ground and horizontal speed, with hysteresis."""
    h = feet[..., 2] - foot_radius
    v = np.linalg.norm(np.gradient(feet[..., :2], 1 / fps, axis=0), axis=-1) if len(feet) > 1 else np.zeros(h.shape)
    stance = np.zeros(h.shape, bool)
    for k in range(h.shape[1]):
        on = False
        for t in range(h.shape[0]):
            if on and (h[t, k] > cfg.off_height_m or v[t, k] > cfg.off_speed_mps):
                on = False
            elif not on and h[t, k] < cfg.on_height_m and v[t, k] < cfg.on_speed_mps:
                on = True
            stance[t, k] = on
    min_len = int(round(cfg.min_stance_s * fps))
    for k in range(h.shape[1]):
        for a, b in _runs(stance[:, k]):
            if b - a < min_len:
                stance[a:b, k] = False
    return stance, {"stage": "detect_contacts"} | asdict(cfg) | {"stance_fraction": stance.mean(axis=0).round(4).tolist()}


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index ranges where mask is True."""
    d = np.diff(np.r_[0, mask.astype(int), 0])
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True))


def lock_stance_feet(feet: np.ndarray, stance: np.ndarray, fps: float, foot_radius: float,
                     cfg: ContactConfig) -> tuple[np.ndarray, dict]:
    """Each stance run holds its foot at one ground point (the median xy of the run's slower half, sphere on the
    ground); the offset ramps in over ``blend_s`` before touchdown and out after lift-off. Swing
    feet are kept at or above the ground."""
    out = feet.copy()
    n_t = len(feet)
    blend = max(int(round(cfg.blend_s * fps)), 0)
    moved = 0.0
    if cfg.lock:
        for k in range(feet.shape[1]):
            for a, b in _runs(stance[:, k]):
                run = feet[a:b, k, :2]
                speed = np.linalg.norm(np.gradient(run, axis=0), axis=1) if b - a > 1 else np.zeros(1)
                slow = speed <= np.median(speed)  # the run's slower half: the foot at rest, not its approach
                target = np.r_[np.median(run[slow], axis=0), foot_radius]
                moved = max(moved, float(np.linalg.norm(feet[a:b, k] - target, axis=1).max()))
                out[a:b, k] = target
                for j in range(1, blend + 1):
                    w = 1.0 - j / (blend + 1)
                    if a - j >= 0 and not stance[a - j, k]:
                        out[a - j, k] += w * (target - feet[a, k])
                    if b - 1 + j < n_t and not stance[b - 1 + j, k]:
                        out[b - 1 + j, k] += w * (target - feet[b - 1, k])
    out[..., 2] = np.maximum(out[..., 2], foot_radius)
    return out, {"stage": "lock_stance_feet", "lock": cfg.lock, "blend_frames": blend, "max_lock_shift_m": moved}


# ----------------------------------------------------------------------------- stage 10

def clamp_limits(q: np.ndarray, robot, clamp: bool = True) -> tuple[np.ndarray, np.ndarray, dict]:
    lim = robot.validation_limits
    flags = ~lim.contains(q)
    out = np.clip(q, lim.lower, lim.upper) if clamp else q
    return out, flags, {"stage": "clamp_limits", "limits": "validation", "clamp": clamp,
                        "flagged_frames": int(flags.any(axis=1).sum())}


# ----------------------------------------------------------------------------- stage 12

def _peak_speed(q: np.ndarray, fps: float) -> float:
    return float(np.abs(np.diff(q, axis=0)).max(initial=0.0) * fps)


def retime(res: RetargetResult, factor: float, fps: float) -> RetargetResult:
    """The result slowed down uniformly: time t becomes factor x t, resampled at ``fps`` (linear
    in joints, base and targets; the base quaternion normalised after the blend; a frame is stance,
    flagged or rejected where either neighbour was)."""
    n_new = int(np.floor((len(res.t) - 1) * factor + 1e-9)) + 1
    t_new = np.arange(n_new) / fps
    src = np.clip(t_new / factor * fps, 0, len(res.t) - 1)  # fractional source frame
    i0 = np.floor(src).astype(int)
    i1 = np.minimum(i0 + 1, len(res.t) - 1)
    w = (src - i0)

    def lerp(x):
        wx = w.reshape((-1,) + (1,) * (x.ndim - 1))
        return (1 - wx) * x[i0] + wx * x[i1]

    def either(x):
        return x[i0] | (x[i1] & (w > 1e-12)[(...,) + (None,) * (x.ndim - 1)])

    def both(x):
        return x[i0] & (x[i1] | ~(w > 1e-12)[(...,) + (None,) * (x.ndim - 1)])

    quat = lerp(res.base_quat_xyzw)
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    return RetargetResult(t_new, lerp(res.q), lerp(res.base_pos), quat, lerp(res.feet_target), both(res.stance),
                          either(res.limit_flags), lerp(res.lateral_residual), lerp(res.reach_residual),
                          either(res.rejected), res.steps, res.scale, res.retime_factor * factor)


def speed_limited(q: np.ndarray, fps: float, limit: float) -> np.ndarray:
    """Each joint rate-limited to ``limit`` forwards and backwards, the two averaged (the mean of
    two rate-limited signals is rate-limited; frames far from a fast stretch are unchanged)."""
    step = limit / fps
    fwd, bwd = q.copy(), q.copy()
    for t in range(1, len(q)):
        fwd[t] = fwd[t - 1] + np.clip(q[t] - fwd[t - 1], -step, step)
    for t in range(len(q) - 2, -1, -1):
        bwd[t] = bwd[t + 1] + np.clip(q[t] - bwd[t + 1], -step, step)
    return (fwd + bwd) / 2


def limit_joint_speed(res: RetargetResult, cfg: SpeedConfig, fps: float) -> tuple[RetargetResult, dict]:
    peak = _peak_speed(res.q, fps)
    step = {"stage": "limit_joint_speed"} | asdict(cfg) | {"peak_before_radps": peak, "factor": 1.0}
    target = cfg.margin * cfg.limit_radps
    if peak <= cfg.limit_radps or len(res.t) < 2 or cfg.mode == "none":
        return res, step | {"peak_after_radps": peak}
    if cfg.mode == "retime":
        factor = peak / target
        out = retime(res, factor, fps)
        # Resampling never raises a peak, but a clamp at the limits can leave a corner: one more pass.
        again = _peak_speed(out.q, fps)
        if again > cfg.limit_radps:
            out = retime(res, factor * again / target, fps)
        step |= {"factor": out.retime_factor / res.retime_factor, "frames_before": len(res.t), "frames_after": len(out.t)}
    elif cfg.mode == "limit":
        q = speed_limited(res.q, fps, target)
        changed = np.abs(q - res.q).max(axis=1) > 1e-12
        out = RetargetResult(res.t, q, res.base_pos, res.base_quat_xyzw, res.feet_target, res.stance, res.limit_flags,
                             res.lateral_residual, res.reach_residual, res.rejected, res.steps, res.scale,
                             res.retime_factor)
        step |= {"frames_changed": int(changed.sum()), "max_change_rad": float(np.abs(q - res.q).max())}
    else:
        raise InputError(f"unknown joint-speed mode '{cfg.mode}' (retime, limit, none)")
    return out, step | {"peak_after_radps": _peak_speed(out.q, fps)}


# ----------------------------------------------------------------------------- all stages

def _lateral_residual(feet: np.ndarray, pos: np.ndarray, rot: np.ndarray, legs) -> np.ndarray:
    """(T, L) m: each target's signed distance from its leg's plane in the solved base."""
    feet_base = np.einsum("tji,tlj->tli", rot, feet - pos[:, None])
    return np.stack([feet_base[:, k, 1] - leg.hip[1] - leg.lateral_offset for k, leg in enumerate(legs)], 1)


def resolved_choices(cfg: RetargetConfig, robot) -> tuple[str, str]:
    """(IK method, lateral mode) with "auto" resolved (see IKConfig.method, RetargetConfig.lateral)."""
    method = cfg.ik.method
    if method == "auto":
        method = "body" if cfg.contact.lock else "analytic"
    lateral = cfg.lateral
    if lateral == "auto":
        planar = all(name.rsplit("_", 1)[-1] in ("HFE", "KFE") for name in robot.joint_names)
        lateral = "plane" if planar else "relative"
    return method, lateral


def retarget(seq: KeypointSeq, smap: SkeletonMap, robot, config: RetargetConfig | None = None, path=None) -> RetargetResult:
    """Run every stage; ``seq`` is in metres, z up (see ``motion_files.to_metres_z_up``)."""
    from dataset_tools.retarget.kinematics import RobotKinematics, matrix_to_quat
    from dataset_tools.retarget.leg_ik import LegIK

    cfg = config or RetargetConfig()
    method, lateral_mode = resolved_choices(cfg, robot)
    leg_ik = LegIK.from_robot(robot)
    kin = RobotKinematics(robot)
    pts, rejected, s1 = role_points(seq, smap, robot, cfg, path)
    pts, s2 = smooth_points(pts, cfg.smooth, cfg.fps)
    pts, s3 = fit_ground(pts, cfg.ground)
    pts, s4 = align_heading(pts, cfg.heading)
    scale, s5 = estimate_scale(pts, smap, robot, leg_ik)
    rot, pos, s6 = base_pose(pts, scale, kin.hips_base, robot.leg_names)
    lateral_base = np.array([leg.hip[1] + leg.lateral_offset for leg in leg_ik.legs])
    feet, pos, s7 = foot_targets(pts, scale, rot, pos, kin.hips_base, robot.foot_radius, lateral_base, lateral_mode)
    stance, s8 = detect_contacts(feet, cfg.fps, robot.foot_radius, cfg.contact)
    feet, s9 = lock_stance_feet(feet, stance, cfg.fps, robot.foot_radius, cfg.contact)
    feet_base = np.einsum("tji,tlj->tli", rot, feet - pos[:, None])
    ik = leg_ik.solve(feet_base)
    q, lateral, reach = ik.q, ik.lateral_residual, ik.reach_residual
    s7 |= {"lateral_requested": cfg.lateral}
    s10 = {"stage": "ik", "method": method, "method_requested": cfg.ik.method, "analytic": "LegIK (planar legs)",
           "knee_branch": list(robot.knee_branch)}
    if method == "body":
        from dataclasses import replace

        from dataset_tools.retarget.body_ik import BodyIKConfig, solve_body_ik

        bcfg = replace(cfg.body_ik or BodyIKConfig(), foot_radius=robot.foot_radius)
        res = solve_body_ik(kin, feet, pos, rot, q, stance, bcfg)
        from dataset_tools.retarget.kinematics import quat_to_matrix

        q, pos_ik, rot_ik = res.q, res.base_pos, quat_to_matrix(res.base_quat_xyzw)
        lateral = _lateral_residual(feet, pos_ik, rot_ik, leg_ik.legs)
        s10 |= {"body_ik": asdict(bcfg), "mean_iterations": float(res.iterations.mean())}
    elif method == "analytic":
        pos_ik, rot_ik = pos, rot
    else:
        raise InputError(f"unknown IK method '{cfg.ik.method}' (auto, analytic, body)")
    steps = [s1, s2, s3, s4, s5, s6, s7, s8, s9, s10]
    if cfg.base_opt.mode != "off":
        from dataclasses import replace

        from dataset_tools.retarget.base_trajectory import optimise_base

        bo, s_bo = optimise_base(kin, robot.validation_limits, feet, stance, pos, rot, pos_ik, rot_ik, q, cfg.fps,
                                 replace(cfg.base_opt, foot_radius=robot.foot_radius))
        q, pos_ik, rot_ik = bo.q, bo.base_pos, bo.base_rot
        lateral = _lateral_residual(feet, pos_ik, rot_ik, leg_ik.legs)
        steps.append(s_bo | {"config": asdict(cfg.base_opt)})
    pos, rot = pos_ik, rot_ik
    q, flags, s11 = clamp_limits(q, robot, cfg.ik.clamp_limits)
    quat = matrix_to_quat(rot)
    steps += [s11, {"stage": "base_quaternion", "order": "xyzw", "from": "fitted base orientation"}]
    res = RetargetResult(pts.t, q, pos, quat, feet, stance, flags, lateral, reach, rejected, steps, scale)
    res, s12 = limit_joint_speed(res, cfg.speed, cfg.fps)
    res.steps = steps + [s12]
    return res
