"""A robot's feet and a flat floor at z = 0, by MuJoCo kinematics of the robot's model.

The one place that answers "at which base height does the lowest foot sphere just touch the
floor", for the dataset tools' kinematic playback and the training env's expert resets alike.
"""

from __future__ import annotations

import mujoco
import numpy as np


def _foot_site_heights(robot, qpos: np.ndarray, model: mujoco.MjModel | None) -> np.ndarray:
    """(T, feet) m: world height of each foot sphere's centre for qpos (T, nq)."""
    model = model or robot.mujoco_model(visual=False)
    data = mujoco.MjData(model)
    sites = [model.site(f).id for f in robot.foot_frames]
    out = np.empty((len(qpos), len(sites)))
    for t in range(len(qpos)):
        data.qpos[:] = qpos[t]
        mujoco.mj_kinematics(model, data)
        out[t] = data.site_xpos[sites, 2]
    return out


def foot_heights(robot, qpos: np.ndarray, model: mujoco.MjModel | None = None) -> np.ndarray:
    """(T, feet) m: height of each foot sphere's bottom above the floor for MuJoCo qpos (T, nq).
    ``model`` defaults to ``robot.mujoco_model(visual=False)``."""
    return _foot_site_heights(robot, np.asarray(qpos, dtype=float), model) - robot.foot_radius


def base_height_on_floor(
    robot, joint_pos: np.ndarray, quat_wxyz: np.ndarray, model: mujoco.MjModel | None = None
) -> np.ndarray:
    """(T,) m: the base height at which the lowest foot sphere just touches the floor, for joint
    positions (T, joints) and base orientations (T, 4) w x y z (the base above the origin)."""
    joint_pos = np.asarray(joint_pos, dtype=float)
    model = model or robot.mujoco_model(visual=False)
    qpos = np.zeros((len(joint_pos), model.nq))
    qpos[:, 3:7] = quat_wxyz
    qpos[:, 7:] = joint_pos
    return robot.foot_radius - _foot_site_heights(robot, qpos, model).min(axis=1)
