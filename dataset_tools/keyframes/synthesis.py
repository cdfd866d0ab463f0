"""Keyframe synthesis: a parsed keyframe file -> the joint angles and base orientation of every
frame (stance feet on straight ground lines, swing and free legs by monotone cubic Hermite
curves, the legs solved with the analytic planar-leg IK), with the world-frame feet and centre of
mass the check needs (Pinocchio). The interpolation rules are in ``dataset_tools.keyframes.source``."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dataset_tools.keyframes.checks import KeyframeCheckConfig, check_motion
from dataset_tools.keyframes.interpolation import fc_slope, hermite, periodic_pchip
from dataset_tools.keyframes.source import BASE_KEYS, PHASE_EPS, ROUND_DECIMALS, KeyframeSource, stance_keys
from dataset_tools.rotations import quat_to_matrix


@dataclass
class KeyframeMotion:
    """A synthesised motion and the world-frame quantities the check needs."""

    phase: np.ndarray  # (T,) cycle phase of each frame
    q: np.ndarray  # (T, n) rad
    base_quat_xyzw: np.ndarray  # (T, 4)
    base_height: np.ndarray  # (T,) m
    stance: np.ndarray  # (T, L) bool, by the schedule
    feet_world: np.ndarray  # (T, L, 3) m, Pinocchio FK of the output (base above the origin)
    com_world: np.ndarray  # (T, 3) m, whole-body centre of mass (Pinocchio), same frame
    quality: dict = field(default_factory=dict)


def _stance_leg_track(src: KeyframeSource, leg: str, phase: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(x, h) (T, 2) and stance mask (T,) of a foot leg with a stance phase."""
    td, duty = src.stance[leg]
    p_td, p_lo = stance_keys(src, leg, td, duty)
    keys = src.legs[leg]
    u = np.mod(phase - td, 1.0)
    u = np.where(u > 1 - PHASE_EPS, 0.0, u)
    stance = u <= duty + PHASE_EPS
    out = np.empty((len(phase), 2))
    s = np.clip(u / duty, 0.0, 1.0)
    out[stance] = p_td + (p_lo - p_td) * s[stance, None]
    # Swing: from lift-off (u = duty) to the next touchdown (u = 1), through the swing keys.
    ku = np.mod(keys.phases - td, 1.0)
    inner = (ku > duty + PHASE_EPS) & (ku < 1 - PHASE_EPS)
    order = np.argsort(ku[inner])
    xk = np.concatenate([[duty], ku[inner][order], [1.0]])
    yk = np.concatenate([p_lo[None], keys.values[inner][order], p_td[None]])
    v_stance = (p_lo[0] - p_td[0]) / duty  # dx / dphase on the ground
    sw = ~stance
    if not sw.any():  # duty 1: the foot never lifts
        return out, stance
    for c, end_slope in ((0, v_stance), (1, 0.0)):
        h = np.diff(xk)
        d = np.diff(yk[:, c]) / h
        m = np.empty(len(xk))
        m[0] = m[-1] = end_slope
        for k in range(1, len(xk) - 1):
            m[k] = fc_slope(h[k - 1], h[k], d[k - 1], d[k])
        out[sw, c] = hermite(xk, yk[:, c], m, u[sw])
    return out, stance


def frame_phases(src: KeyframeSource) -> np.ndarray:
    """(T,) cycle phase of each frame; exact fractions when a cycle is a whole number of frames."""
    k = np.arange(src.num_frames)
    fpc = src.frames_per_cycle
    if abs(fpc - round(fpc)) < 1e-9:
        n = int(round(fpc))
        return (k % n) / n
    return np.mod(k / src.fps / src.period_s, 1.0)


def _base_track(src: KeyframeSource, phase: np.ndarray) -> dict[str, np.ndarray]:
    out = {}
    for key in BASE_KEYS:
        if key in src.base_keys:
            out[key] = periodic_pchip(*src.base_keys[key], phase)
        else:
            out[key] = np.full(len(phase), src.base_default[key])
    return out


def synthesize(src: KeyframeSource, robot=None, config: KeyframeCheckConfig | None = None) -> KeyframeMotion:
    """Interpolate, solve the legs and check the motion; InputError (naming the file) on a failed check."""
    import robots as robots_pkg
    from dataset_tools.retarget.leg_ik import LegIK
    from dataset_tools.rotations import quat_from_rpy

    robot = robot or robots_pkg.load(src.robot)
    cfg = config or KeyframeCheckConfig()
    ik = LegIK.from_robot(robot)
    phase = frame_phases(src)
    T, L = len(phase), len(ik.legs)
    base = _base_track(src, phase)
    rpy = np.stack([np.radians(base["roll_deg"]), np.radians(base["pitch_deg"]), np.zeros(T)], axis=-1)
    quat = quat_from_rpy(rpy)
    quat = np.round(quat / np.linalg.norm(quat, axis=1, keepdims=True), ROUND_DECIMALS)
    R = quat_to_matrix(quat)  # normalises first
    height = base["height_m"]
    base_pos = np.stack([np.zeros(T), np.zeros(T), height], axis=-1)

    stance = np.zeros((T, L), dtype=bool)
    feet_base = np.zeros((T, L, 3))
    q = np.zeros((T, robot.num_joints))
    foot_legs = []
    for k, leg in enumerate(ik.legs):
        keys = src.legs[leg.name]
        if keys.kind == "joints":
            angles = periodic_pchip(keys.phases, keys.values, phase)
            q[:, leg.hfe_index], q[:, leg.kfe_index] = angles[:, 0], angles[:, 1]
            continue
        foot_legs.append(leg.name)
        if leg.name in src.stance:
            xh, stance[:, k] = _stance_leg_track(src, leg.name, phase)
        else:
            xh = periodic_pchip(keys.phases, keys.values, phase)
        hip_world = base_pos + np.einsum("tij,j->ti", R, leg.hip)
        n = R[:, :, 1]  # the leg plane's normal (base y axis) in the world
        dx = xh[:, 0]
        dz = robot.foot_radius + xh[:, 1] - hip_world[:, 2]
        dy = (leg.lateral_offset - n[:, 0] * dx - n[:, 2] * dz) / n[:, 1]
        target_world = hip_world + np.stack([dx, dy, dz], axis=-1)
        feet_base[:, k] = np.einsum("tji,tj->ti", R, target_world - base_pos)
    result = ik.solve(feet_base, q_init=q, legs=tuple(foot_legs))
    q = np.round(result.q, ROUND_DECIMALS)

    feet_world, com_world = _pinocchio_feet_and_com(robot, base_pos, quat, q)
    motion = KeyframeMotion(
        phase=phase,
        q=q,
        base_quat_xyzw=quat,
        base_height=height,
        stance=stance,
        feet_world=feet_world,
        com_world=com_world,
    )
    motion.quality = check_motion(src, robot, motion, result, cfg)
    return motion


def _pinocchio_feet_and_com(
    robot, base_pos: np.ndarray, quat: np.ndarray, q: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Pinocchio FK of the output: foot frames (T, L, 3) m and the whole-body centre of mass
    (T, 3) m (``pinocchio.centerOfMass`` of the full configuration), both in the world."""
    import pinocchio as pin

    model = robot.pinocchio_model()
    data = model.createData()
    ids = [model.getFrameId(f) for f in robot.foot_frames]
    feet = np.empty((len(q), len(ids), 3))
    com = np.empty((len(q), 3))
    unit = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    for t in range(len(q)):
        com[t] = pin.centerOfMass(model, data, np.concatenate([base_pos[t], unit[t], q[t]]))  # runs the FK
        pin.updateFramePlacements(model, data)
        for k, fid in enumerate(ids):
            feet[t, k] = data.oMf[fid].translation
    return feet, com
