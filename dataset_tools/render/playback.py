"""Kinematic playback of a clip in the robot's MuJoCo model: the base pose of every frame.

A clip carries joint positions and the base orientation only. For playback the base stays above
the world origin, turned by the clip's quaternion, at the height where the lowest foot sphere just
touches the floor (z = 0), as the training env places an expert reset.
"""

from __future__ import annotations

import mujoco
import numpy as np

from dataset_tools.clips.clip import Clip
from robots.floor import base_height_on_floor, foot_heights

__all__ = ["foot_heights", "playback_qpos"]


def playback_qpos(clip: Clip, robot, model: mujoco.MjModel | None = None) -> np.ndarray:
    """(T, nq) MuJoCo qpos = [x y z qw qx qy qz, joints] of every frame; x = y = 0, z puts the
    lowest foot on the floor. ``model`` defaults to ``robot.mujoco_model(visual=False)``."""
    model = model or robot.mujoco_model(visual=False)
    if tuple(clip.joint_names) != robot.joint_names:
        raise ValueError(f"clip joint order {list(clip.joint_names)} is not {robot.name}'s {list(robot.joint_names)}")
    quat = np.asarray(clip.base_quat_xyzw, dtype=float)
    quat = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    qpos = np.zeros((clip.num_frames, model.nq))
    qpos[:, 3] = quat[:, 3]
    qpos[:, 4:7] = quat[:, :3]
    qpos[:, 7:] = clip.q
    qpos[:, 2] = base_height_on_floor(robot, clip.q, qpos[:, 3:7], model)
    return qpos

