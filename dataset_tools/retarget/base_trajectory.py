"""Base trajectory optimisation: stance feet held still, the base moves where planar legs cannot follow.

A Solo8 leg moves its foot only in its sagittal plane, so a stance foot locked at a ground point
off that plane can be kept still only by moving the base. Over a window of frames (or the whole
clip) this stage solves, for every frame's base pose (p_t, R_t) and joints q_t,

    min  w_pos^2 |p_t - p_ref,t|^2 + w_rot^2 |phi_t|^2                 (base near its estimate)
       + w_acc^2 |p_{t-1} - 2 p_t + p_{t+1}|^2 / dt^4                  (smooth base position)
       + w_ang^2 |phi_{t-1} - 2 phi_t + phi_{t+1}|^2 / dt^4            (smooth orientation correction)
       + w_stance^2 |foot_k - locked_k|^2 (stance) + w_swing^2 |foot_k - target_k|^2 (swing)
       + w_ground^2 min(0, z_k - r)^2 + w_limit^2 |q - clip(q, limits)|^2   (one-sided)
    s.t. foot_k(t) = foot_k(t - 1) while foot k is planted in both frames,

with phi_t = log(R_ref,t^T R_t) the orientation correction. The hard constraint is that a planted
foot does not move; where it plants is pulled to its locked point (the real Labrador's locked
points are up to 8 cm wider apart than the Solo8's fixed stance width allows, so holding each at
its locked point exactly has no solution there; where they do fit, as in a robot's own gait, the
pull puts them within 0.02 mm of it). Gauss-Newton on the Pinocchio tangent of every frame (free
flyer + joints, ``pin.integrate``), frame Jacobians LOCAL_WORLD_ALIGNED; each step solves the KKT
system of the linearised constraints (sparse), iterated until no planted foot moves by more than
``tolerance_m`` between frames. Warm start: the pipeline's IK solution.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from dataset_tools.files import InputError


@dataclass(frozen=True)
class BaseOptConfig:
    mode: str = "off"  # "off", "window" (sliding windows) or "clip" (the whole clip in one system)
    window_s: float = 1.0  # window length: a few steps of a walk, so the base sees the stances ahead
    overlap_s: float = 0.3  # a window's last 0.3 s is solved again as the next one's start (look-ahead)
    # Weights, as residual multipliers (a swing foot 1 cm off costs 1 per m x 0.01 m):
    base_pos_weight: float = 0.1  # 1/m: low, the hip-centre estimate is what the stance feet correct
    base_rot_weight: float = 0.3  # 1/rad: the orientation from four body points is trusted more than the
    # position, so a sideways error is fixed by moving the base, not by rolling it
    base_accel_weight: float = 0.002  # 1/(m/s^2): 5 m/s^2 (a trot's bounce) costs like a 1 cm swing error
    base_ang_accel_weight: float = 0.002  # 1/(rad/s^2) of the orientation correction, likewise
    stance_weight: float = 3.0  # 1/m: pull of a planted foot to its locked point (the hard constraint keeps
    # it still; where it plants is soft, since locked points need not fit the robot's fixed stance width)
    swing_weight: float = 1.0  # 1/m: swing feet follow their targets softly (the same scale as body IK)
    ground_weight: float = 30.0  # 1/m below the ground: one-sided, strong enough for sub-mm penetration
    limit_weight: float = 30.0  # 1/rad beyond the limits less the margin: one-sided
    limit_margin_rad: float = 0.002  # aim inside the validation limits, so the penalty's slack stays inside
    constraint_reg: float = 1e-8  # m^2: KKT regularisation, a 1e4/m penalty's equivalent: an inconsistent
    # set of locked feet (two planted feet closer than the legs' fixed stance width) gives a least-squares
    # compromise instead of a singular system; a consistent one is met to well under a micrometre
    damping: float = 1e-8  # Levenberg damping of the tangent step (keeps H positive definite)
    iterations: int = 50  # Gauss-Newton steps per window at most (4 on a robot gait, about 20 on the Labrador)
    tolerance_m: float = 1e-4  # stop when every stance foot is within 0.1 mm of its locked point ...
    step_tol: float = 1e-5  # ... and the last step was below this (m or rad): 0.01 mm changes nothing a clip shows
    max_step: float = 0.2  # m or rad: a longer step is scaled down to this (a linearisation that holds; without
    # it the Labrador's first steps, up to 0.8 rad, diverged to 0.68 m of planted-foot motion)
    foot_radius: float = 0.016  # m, foot sphere centre height on the ground (set by retarget)


@dataclass
class BaseOptResult:
    base_pos: np.ndarray  # (T, 3) m
    base_rot: np.ndarray  # (T, 3, 3)
    q: np.ndarray  # (T, n) rad
    stance_move_max_m: float  # largest frame-to-frame move of a planted foot (the hard constraint's residual)
    locked_point_residual_max_m: float  # largest planted-foot distance from its locked point (soft)
    iterations: list[int]  # Gauss-Newton steps per window
    seconds: float


class _Rows:
    """Rows of a sparse linear system over the window's tangent (frame-major, nv per frame)."""

    def __init__(self, nv: int):
        self.nv, self.n, self.r, self.c, self.v, self.e = nv, 0, [], [], [], []

    def add(self, residual, blocks) -> None:
        """residual (k,); blocks: (frame, first column in the frame's tangent, (k, m) matrix)."""
        residual = np.atleast_1d(residual)
        for frame, col, block in blocks:
            rr, cc = np.indices(block.shape)
            self.r.append(self.n + rr.ravel())
            self.c.append(frame * self.nv + col + cc.ravel())
            self.v.append(block.ravel())
        self.e.append(residual)
        self.n += len(residual)

    def matrix(self, n_frames: int):
        from scipy.sparse import csr_matrix

        cat = (lambda x: np.concatenate(x)) if self.e else (lambda x: np.zeros(0))
        a = csr_matrix((cat(self.v), (cat(self.r).astype(int), cat(self.c).astype(int))), shape=(self.n, n_frames * self.nv))
        return a, cat(self.e)


def _linearise(kin, qs: np.ndarray, rot_ref: np.ndarray) -> dict:
    """Feet (W, L, 3), their Jacobians (W, L, 3, nv), base p (W, 3), R (W, 3, 3), phi (W, 3), Jlog(phi) (W, 3, 3)."""
    pin, model, data = kin.pin, kin.model, kin.data
    n, n_leg = len(qs), len(kin.foot_ids)
    out = {"feet": np.empty((n, n_leg, 3)), "jac": np.empty((n, n_leg, 3, model.nv)), "p": qs[:, :3].copy(),
           "R": np.empty((n, 3, 3)), "phi": np.empty((n, 3)), "jlog": np.empty((n, 3, 3))}
    for t, q in enumerate(qs):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        for k, fid in enumerate(kin.foot_ids):
            out["feet"][t, k] = data.oMf[fid].translation
            out["jac"][t, k] = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
        out["R"][t] = data.oMi[1].rotation
        err = rot_ref[t].T @ out["R"][t]
        out["phi"][t], out["jlog"][t] = pin.log3(err), pin.Jlog3(err)
    return out


def _smoothness(cost: _Rows, lin: dict, fixed: dict | None, cfg: BaseOptConfig, dt: float) -> None:
    """Second differences of base position and orientation correction, across the fixed frames
    (the previous window's last ones: constants) and the window's own."""
    n_fix = 0 if fixed is None else len(fixed["p"])
    p = lin["p"] if fixed is None else np.r_[fixed["p"], lin["p"]]
    phi = lin["phi"] if fixed is None else np.r_[fixed["phi"], lin["phi"]]
    wa, ww = cfg.base_accel_weight / dt**2, cfg.base_ang_accel_weight / dt**2
    for i in range(max(1, n_fix - 1), len(p) - 1):
        frames = [(j - n_fix, c) for j, c in ((i - 1, 1.0), (i, -2.0), (i + 1, 1.0)) if j >= n_fix]
        cost.add(wa * (p[i - 1] - 2 * p[i] + p[i + 1]), [(f, 0, wa * c * lin["R"][f]) for f, c in frames])
        cost.add(ww * (phi[i - 1] - 2 * phi[i] + phi[i + 1]), [(f, 3, ww * c * lin["jlog"][f]) for f, c in frames])


def _assemble(lin: dict, fixed, targets, stance, pos_ref, limits, cfg: BaseOptConfig, dt: float):
    """(A, e) of the cost and (C, c) of the stance constraints, linearised at ``lin``."""
    n_t, n_leg = stance.shape
    nv = lin["jac"].shape[-1]
    cost, cons = _Rows(nv), _Rows(nv)
    ws, wg, wl = cfg.swing_weight, cfg.ground_weight, cfg.limit_weight
    lower, upper = limits.lower + cfg.limit_margin_rad, limits.upper - cfg.limit_margin_rad
    for t in range(n_t):
        cost.add(cfg.base_pos_weight * (lin["p"][t] - pos_ref[t]), [(t, 0, cfg.base_pos_weight * lin["R"][t])])
        cost.add(cfg.base_rot_weight * lin["phi"][t], [(t, 3, cfg.base_rot_weight * lin["jlog"][t])])
        for k in range(n_leg):
            err, jac = lin["feet"][t, k] - targets[t, k], lin["jac"][t, k]
            w = cfg.stance_weight if stance[t, k] else ws
            cost.add(w * err, [(t, 0, w * jac)])
            if stance[t, k] and t and stance[t - 1, k]:
                cons.add(lin["feet"][t, k] - lin["feet"][t - 1, k], [(t, 0, jac), (t - 1, 0, -lin["jac"][t - 1, k])])
            elif stance[t, k] and not t and fixed is not None and fixed["stance"][-1, k]:
                cons.add(lin["feet"][t, k] - fixed["feet"][-1, k], [(t, 0, jac)])
            depth = lin["feet"][t, k, 2] - cfg.foot_radius
            if depth < 0:
                cost.add(wg * depth, [(t, 0, wg * jac[2:3])])
        q = lin["q"][t]
        for j in np.flatnonzero((q < lower) | (q > upper)):
            cost.add(wl * (q[j] - np.clip(q[j], lower[j], upper[j])), [(t, 6 + j, np.array([[wl]]))])
    _smoothness(cost, lin, fixed, cfg, dt)
    return cost.matrix(n_t), cons.matrix(n_t)


def _kkt_step(A, e, C, c, cfg: BaseOptConfig) -> np.ndarray:
    """argmin |A dx + e|^2 + damping |dx|^2  s.t.  C dx + c = 0 (regularised by constraint_reg)."""
    from scipy.sparse import bmat, identity
    from scipy.sparse.linalg import spsolve

    n, m = A.shape[1], C.shape[0]
    H = (A.T @ A + cfg.damping * identity(n)).tocsc()
    K = bmat([[H, C.T], [C, -cfg.constraint_reg * identity(m)]], format="csc") if m else H
    rhs = np.r_[-(A.T @ e), -c] if m else -(A.T @ e)
    return np.atleast_1d(spsolve(K, rhs))[:n]


def _stance_motion(feet: np.ndarray, stance: np.ndarray, fixed: dict | None) -> np.ndarray:
    """(W,) m: each frame's largest stance-foot move since the previous frame (0 where none is planted in both)."""
    prev_feet = np.r_[fixed["feet"][-1:], feet[:-1]] if fixed is not None else np.r_[feet[:1], feet[:-1]]
    prev_stance = np.r_[fixed["stance"][-1:], stance[:-1]] if fixed is not None else np.r_[stance[:1] & False, stance[:-1]]
    move = np.linalg.norm(feet - prev_feet, axis=-1)
    return np.where(stance & prev_stance, move, 0.0).max(axis=1, initial=0.0)


def _solve_window(kin, qs, fixed, targets, stance, pos_ref, rot_ref, limits, cfg, dt) -> tuple[np.ndarray, np.ndarray, int]:
    """Gauss-Newton from ``qs`` (W, nq). Returns (configurations, each frame's largest stance-foot move (W,) m, steps)."""
    pin, model = kin.pin, kin.model
    nv, last = model.nv, np.inf
    for it in range(cfg.iterations + 1):
        lin = _linearise(kin, qs, rot_ref) | {"q": qs[:, 7:]}
        resid = _stance_motion(lin["feet"], stance, fixed)
        if it == cfg.iterations or (resid.max(initial=0.0) < cfg.tolerance_m and last < cfg.step_tol):
            break
        (A, e), (C, c) = _assemble(lin, fixed, targets, stance, pos_ref, limits, cfg, dt)
        dx = _kkt_step(A, e, C, c, cfg).reshape(len(qs), nv)
        last = float(np.abs(dx).max(initial=0.0))
        dx *= min(1.0, cfg.max_step / max(last, 1e-300))
        qs = np.array([pin.integrate(model, q, v) for q, v in zip(qs, dx, strict=True)])
    return qs, resid, it


def optimise_base(kin, limits, feet, stance, pos_ref, rot_ref, pos0, rot0, q0, fps: float,
                  cfg: BaseOptConfig) -> tuple[BaseOptResult, dict]:
    """feet (T, L, 3) m locked targets (world); stance (T, L) bool; pos_ref (T, 3), rot_ref (T, 3, 3):
    the base estimate; pos0, rot0, q0: the warm start (the pipeline's IK solution)."""
    from dataset_tools.retarget.kinematics import matrix_to_quat, quat_to_matrix

    if cfg.mode not in ("window", "clip"):
        raise InputError(f"unknown base optimisation mode '{cfg.mode}' (off, window, clip)")
    start = time.perf_counter()
    n_t = len(feet)
    qs = kin.q_pin(pos0, matrix_to_quat(rot0), q0)
    size = n_t if cfg.mode == "clip" else max(int(round(cfg.window_s * fps)), 3)
    advance = n_t if cfg.mode == "clip" else max(size - int(round(cfg.overlap_s * fps)), 1)
    moved, its, a = 0.0, [], 0
    while a < n_t:
        b = min(a + size, n_t)
        fixed = None
        if a:  # the two frames before the window, as solved: the smoothness terms continue across
            prev = slice(max(a - 2, 0), a)
            fixed = _linearise(kin, qs[prev], rot_ref[prev]) | {"stance": stance[prev]}
        sol, resid, it = _solve_window(kin, qs[a:b].copy(), fixed, feet[a:b], stance[a:b], pos_ref[a:b],
                                       rot_ref[a:b], limits, cfg, 1.0 / fps)
        keep = b if b == n_t else min(a + advance, b)
        qs[a:b] = sol  # frames past ``keep`` are the next window's warm start
        moved = max(moved, float(resid[:keep - a].max(initial=0.0)))
        its.append(it)
        a = keep
    rot = quat_to_matrix(qs[:, 3:7] / np.linalg.norm(qs[:, 3:7], axis=1, keepdims=True))
    feet_out = kin.feet(qs[:, :3], qs[:, 3:7], qs[:, 7:])
    locked = float(np.linalg.norm(feet_out - feet, axis=-1)[stance].max(initial=0.0))
    res = BaseOptResult(qs[:, :3], rot, qs[:, 7:], moved, locked, its, time.perf_counter() - start)
    step = {"stage": "base_trajectory", "mode": cfg.mode, "window_frames": size, "advance_frames": advance,
            "windows": len(its), "iterations": its, "stance_move_max_m": moved, "locked_point_residual_max_m": locked,
            "base_shift_from_ik_max_m": float(np.linalg.norm(qs[:, :3] - pos0, axis=1).max(initial=0.0)),
            "base_offset_from_estimate_max_m": float(np.linalg.norm(qs[:, :3] - pos_ref, axis=1).max(initial=0.0)),
            "ms_per_frame": 1e3 * res.seconds / max(n_t, 1)}
    return res, step
