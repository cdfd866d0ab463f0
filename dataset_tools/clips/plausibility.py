"""Physical plausibility of a clip's kinematics in MuJoCo: PD tracking with the base held.

The base is held at each frame's playback pose (``dataset_tools.render.playback``: the clip's quaternion,
the lowest foot on the floor) while the robot's own PD controller (gains and torque limit from
``robots/<robot>.toml``) tracks the clip's joint positions against gravity, the legs' inertia and
the floor. A clip whose joints the robot cannot follow, whose stance feet do not reach the floor
or whose legs pass through each other shows up in the figures of ``TrackingResult``.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from dataset_tools.clips.clip import Clip


@dataclass(frozen=True)
class TrackingResult:
    rms_rad: float  # joint tracking error, RMS over all joints and frames
    rms_per_joint_rad: np.ndarray  # (n,) robot joint order
    max_abs_rad: float  # largest joint error of any frame
    max_stance_gap_m: float  # highest simulated foot bottom among feet the clip puts on the floor
    max_penetration_m: float  # deepest simulated foot bottom below the floor (>= 0)
    min_leg_clearance_m: float  # smallest distance between collision shapes of different legs or a shin and the base


def leg_clearance(robot, qpos: np.ndarray, model: mujoco.MjModel | None = None) -> float:
    """Smallest distance (m) over qpos (T, nq) between the collision geoms of two different legs,
    or between a leg's shin or foot and the base box (the thigh is attached to the base)."""
    model = model or robot.mujoco_model(visual=False)
    data = mujoco.MjData(model)
    leg_geoms: dict[str, list[int]] = {}
    base_geom = model.geom("base_collision").id
    for foot in robot.foot_frames:
        leg = foot.split("_")[0]
        foot_body = model.body(foot).id
        lower = model.body_parentid[foot_body]
        upper = model.body_parentid[lower]
        leg_geoms[leg] = [g for g in range(model.ngeom) if model.geom_bodyid[g] in (upper, lower, foot_body)]
    pairs = []
    legs = list(leg_geoms)
    for i, a in enumerate(legs):
        for b in legs[i + 1 :]:
            pairs += [(g, h) for g in leg_geoms[a] for h in leg_geoms[b]]
        upper_body = model.geom_bodyid[leg_geoms[a][0]]
        pairs += [(g, base_geom) for g in leg_geoms[a] if model.geom_bodyid[g] != upper_body]
    fromto = np.zeros(6)
    best = np.inf
    for t in range(len(qpos)):
        data.qpos[:] = qpos[t]
        mujoco.mj_kinematics(model, data)
        for g, h in pairs:
            best = min(best, mujoco.mj_geomDistance(model, data, g, h, 1.0, fromto))
    return float(best)


def track_held_base(clip: Clip, robot=None, contact_height: float = 1e-3) -> TrackingResult:
    """Simulate the robot's PD controller tracking ``clip`` with the base held at each frame's pose.

    Each policy step (1 / clip fps) the PD target is the next frame's joint positions; the base pose
    moves linearly from frame to frame over the physics substeps. ``contact_height``: a foot whose
    kinematic playback height is below it (m) is one that the clip puts on the floor."""
    import robots
    from dataset_tools.render.playback import foot_heights, playback_qpos

    robot = robot or robots.load(clip.robot)
    model = robot.mujoco_model(visual=False)
    data = mujoco.MjData(model)
    ref = playback_qpos(clip, robot, model)
    on_floor = foot_heights(robot, ref, model) < contact_height
    substeps = max(1, int(round(1.0 / (clip.fps * model.opt.timestep))))
    sites = [model.site(f).id for f in robot.foot_frames]
    n = robot.num_joints
    data.qpos[:] = ref[0]
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)
    err = np.zeros((clip.num_frames - 1, n))
    gap, depth = 0.0, 0.0
    for t in range(clip.num_frames - 1):
        data.ctrl[:] = clip.q[t + 1]
        for s in range(1, substeps + 1):
            w = s / substeps
            base = (1 - w) * ref[t, :7] + w * ref[t + 1, :7]
            base[3:7] /= np.linalg.norm(base[3:7])
            data.qpos[:7] = base
            data.qvel[:6] = 0.0
            mujoco.mj_step(model, data)
        data.qpos[:7] = ref[t + 1, :7]
        data.qvel[:6] = 0.0
        mujoco.mj_kinematics(model, data)
        err[t] = data.qpos[7 : 7 + n] - clip.q[t + 1]
        bottom = data.site_xpos[sites, 2] - robot.foot_radius
        depth = max(depth, float(-bottom.min()))
        if on_floor[t + 1].any():
            gap = max(gap, float(bottom[on_floor[t + 1]].max()))
    return TrackingResult(
        rms_rad=float(np.sqrt(np.mean(err**2))),
        rms_per_joint_rad=np.sqrt(np.mean(err**2, axis=0)),
        max_abs_rad=float(np.abs(err).max()),
        max_stance_gap_m=gap,
        max_penetration_m=max(depth, 0.0),
        min_leg_clearance_m=leg_clearance(robot, ref, model),
    )
