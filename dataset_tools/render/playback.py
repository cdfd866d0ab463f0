"""Kinematic playback of a clip in the robot's MuJoCo model: the base pose of every frame.

A clip carries joint positions and the base orientation only. For playback the base stays above
the world origin, turned by the clip's quaternion, at the height where the lowest foot sphere just
touches the floor (z = 0), as the training env places an expert reset.
"""

from __future__ import annotations

import mujoco
import numpy as np

from dataset_tools.clips.clip import Clip


def playback_qpos(clip: Clip, robot, model: mujoco.MjModel | None = None) -> np.ndarray:
    """(T, nq) MuJoCo qpos = [x y z qw qx qy qz, joints] of every frame; x = y = 0, z puts the
    lowest foot on the floor. ``model`` defaults to ``robot.mujoco_model(visual=False)``."""
    model = model or robot.mujoco_model(visual=False)
    if tuple(clip.joint_names) != robot.joint_names:
        raise ValueError(f"clip joint order {list(clip.joint_names)} is not {robot.name}'s {list(robot.joint_names)}")
    data = mujoco.MjData(model)
    sites = [model.site(f).id for f in robot.foot_frames]
    quat = np.asarray(clip.base_quat_xyzw, dtype=float)
    quat = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    qpos = np.zeros((clip.num_frames, model.nq))
    qpos[:, 3] = quat[:, 3]
    qpos[:, 4:7] = quat[:, :3]
    qpos[:, 7:] = clip.q
    for t in range(clip.num_frames):
        data.qpos[:] = qpos[t]
        mujoco.mj_kinematics(model, data)
        qpos[t, 2] = robot.foot_radius - data.site_xpos[sites, 2].min()
    return qpos


def foot_heights(robot, qpos: np.ndarray, model: mujoco.MjModel | None = None) -> np.ndarray:
    """(T, feet) m: height of each foot sphere's bottom above the floor for qpos (T, nq)."""
    model = model or robot.mujoco_model(visual=False)
    data = mujoco.MjData(model)
    sites = [model.site(f).id for f in robot.foot_frames]
    out = np.empty((len(qpos), len(sites)))
    for t in range(len(qpos)):
        data.qpos[:] = qpos[t]
        mujoco.mj_kinematics(model, data)
        out[t] = data.site_xpos[sites, 2] - robot.foot_radius
    return out
