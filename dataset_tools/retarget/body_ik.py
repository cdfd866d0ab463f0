"""General inverse kinematics with Pinocchio: damped least squares on the whole body.

Per frame, the configuration (free-flyer base + joints) minimises

    sum_legs w_leg |foot_k(q) - target_k|^2 + w_pos |p - p_ref|^2 + w_rot |log(R_ref^T R)|^2
    + w_post |q_j - q_j,prev|^2 + w_ground sum_legs min(0, z_k - r)^2

by Gauss-Newton steps damped by lambda (Levenberg's damped least squares), with Pinocchio's frame
Jacobians (LOCAL_WORLD_ALIGNED) and ``pin.integrate`` on the configuration manifold. Frames are
solved in order, each warm-started from the previous solution, so a few steps per frame suffice.
Targets need not lie in a leg's plane (the base moves to bring them there where the weights
allow), which is what the analytic planar-leg IK cannot do.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dataset_tools.retarget.kinematics import RobotKinematics, matrix_to_quat, quat_to_matrix


@dataclass(frozen=True)
class BodyIKConfig:
    iterations: int = 4  # Gauss-Newton steps per frame (warm start from the previous frame)
    damping: float = 1e-6  # lambda of the damped least squares (m^2): keeps steps bounded near singularities
    base_pos_weight: float = 0.2  # 1/m: how strongly the base stays at its estimate (relative to feet 1.0 per m)
    base_rot_weight: float = 0.1  # 1/rad
    posture_weight: float = 0.003  # 1/rad: pull towards the previous frame's joints (smoothness)
    stance_weight: float = 3.0  # stance feet (locked on the ground) count this much per m
    swing_weight: float = 1.0  # feet in swing
    ground_weight: float = 10.0  # per m below the ground (foot sphere below z = 0): a one-sided penalty
    foot_radius: float = 0.016  # m, sphere centre height on the ground (robots/solo8.toml feet.radius; set by retarget)
    tolerance: float = 1e-10  # stop a frame's iterations when the step norm falls below this


@dataclass
class BodyIKResult:
    base_pos: np.ndarray  # (T, 3) m
    base_quat_xyzw: np.ndarray  # (T, 4)
    q: np.ndarray  # (T, n) rad
    iterations: np.ndarray  # (T,) steps taken


def solve_body_ik(kin: RobotKinematics, feet_world: np.ndarray, base_pos_ref: np.ndarray, base_rot_ref: np.ndarray,
                  q_init: np.ndarray, stance: np.ndarray | None = None,
                  config: BodyIKConfig = BodyIKConfig()) -> BodyIKResult:
    """feet_world: (T, L, 3) m targets; base_pos_ref (T, 3) m, base_rot_ref (T, 3, 3): the base estimate;
    q_init: (T, n) rad first guess of frame 0 (and posture reference); stance: (T, L) bool."""
    from tqdm import tqdm

    pin = kin.pin
    model, data = kin.model, kin.data
    n_t, n_leg = feet_world.shape[:2]
    nv = model.nv
    stance = np.ones((n_t, n_leg), bool) if stance is None else stance
    quat_ref = matrix_to_quat(base_rot_ref)
    q = np.concatenate([base_pos_ref[0], quat_ref[0], q_init[0]])
    out_q = np.empty((n_t, model.nq))
    its = np.zeros(n_t, dtype=int)
    J = np.zeros((3 * n_leg + 6 + nv - 6 + n_leg, nv))
    e = np.zeros(J.shape[0])
    rows_post = slice(3 * n_leg + 6, 3 * n_leg + nv)
    g0 = 3 * n_leg + nv  # ground rows
    J[rows_post, 6:] = np.eye(nv - 6) * config.posture_weight
    eye = np.eye(nv) * config.damping
    ref = pin.SE3.Identity()
    for t in tqdm(range(n_t), desc="body IK", unit="frame", disable=n_t < 5000, leave=False):
        w = np.where(stance[t], config.stance_weight, config.swing_weight)
        ref.rotation = base_rot_ref[t]
        ref.translation = base_pos_ref[t]
        q_prev_j = q[7:].copy() if t else q_init[0]
        for it in range(config.iterations):
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacements(model, data)
            for k, fid in enumerate(kin.foot_ids):
                jac = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
                J[3 * k:3 * k + 3] = w[k] * jac
                e[3 * k:3 * k + 3] = w[k] * (data.oMf[fid].translation - feet_world[t, k])
                depth = data.oMf[fid].translation[2] - config.foot_radius
                if depth < 0:
                    J[g0 + k] = config.ground_weight * jac[2]
                    e[g0 + k] = config.ground_weight * depth
                else:
                    J[g0 + k] = 0.0
                    e[g0 + k] = 0.0
            rot = data.oMi[1].rotation
            r0 = 3 * n_leg
            # Free-flyer velocity is in the base frame: d(p)/dv_lin = R, d(log(R_ref^T R))/dv_ang ~ I.
            J[r0:r0 + 3, :3] = config.base_pos_weight * rot
            J[r0:r0 + 3, 3:] = 0.0
            e[r0:r0 + 3] = config.base_pos_weight * (data.oMi[1].translation - base_pos_ref[t])
            J[r0 + 3:r0 + 6, :] = 0.0
            J[r0 + 3:r0 + 6, 3:6] = config.base_rot_weight * np.eye(3)
            e[r0 + 3:r0 + 6] = config.base_rot_weight * pin.log3(base_rot_ref[t].T @ rot)
            e[rows_post] = config.posture_weight * (q[7:] - q_prev_j)
            dv = -np.linalg.solve(J.T @ J + eye, J.T @ e)
            q = pin.integrate(model, q, dv)
            its[t] = it + 1
            if dv @ dv < config.tolerance**2:
                break
        out_q[t] = q
    quat = out_q[:, 3:7].copy()
    for k in range(1, n_t):
        if quat[k] @ quat[k - 1] < 0:
            quat[k] = -quat[k]
    return BodyIKResult(out_q[:, :3], quat, out_q[:, 7:], its)


__all__ = ["BodyIKConfig", "BodyIKResult", "solve_body_ik", "quat_to_matrix"]
