"""The policy's input from one robot's sensor values, with the training env's own code
(``smsl_train.env.observations.policy_observation``, ``state.canonical_quat``,
``commands.command_observation``): same columns, same scales, same float32 arithmetic.

The paper's O holds the base height, which a Solo8 does not measure. A simulator sends it
("base_height" in the sensor line); on a robot the runtime estimates it by forward kinematics:
the base's height above its lowest foot, from the joint positions and the IMU's orientation
(exact while a foot touches flat ground; see docs/deploy.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import torch

from smsl_train.env.backend import build_env_model
from smsl_train.env.commands import command_observation
from smsl_train.env.config import ObservationScales
from smsl_train.env.observations import gait_clock, policy_observation
from smsl_train.env.rotations import body_axes, wxyz_to_xyzw, xyzw_to_wxyz
from smsl_train.env.state import canonical_quat, pitch_from_axes, roll_from_axes


@dataclass
class RobotSensors:
    """One robot's readings in the robot's joint order."""

    joint_pos: np.ndarray  # (n,) rad
    joint_vel: np.ndarray  # (n,) rad/s
    quat_xyzw: np.ndarray  # (4,) base orientation (IMU)
    gyro: np.ndarray  # (3,) rad/s, base frame
    base_height: float | None = None  # m; None: estimated


class BaseHeightEstimator:
    """Base origin above the lowest foot's contact point, by MuJoCo kinematics of the training model."""

    def __init__(self, robot):
        self.model = build_env_model(robot, "flat")
        self.data = mujoco.MjData(self.model)
        self.sites = [self.model.site(f).id for f in robot.foot_frames]
        self.foot_radius = robot.foot_radius

    def __call__(self, quat_xyzw: np.ndarray, joint_pos: np.ndarray) -> float:
        q = self.data.qpos
        q[:3] = 0.0
        q[3:7] = (quat_xyzw[3], quat_xyzw[0], quat_xyzw[1], quat_xyzw[2])
        q[7:] = joint_pos
        mujoco.mj_kinematics(self.model, self.data)
        return float(-min(self.data.site_xpos[s][2] for s in self.sites) + self.foot_radius)


def tilt(quat_xyzw: np.ndarray) -> tuple[float, float]:
    """(nose-up pitch, roll) rad of a base orientation, as the env's terminations measure them."""
    quat = canonical_quat(xyzw_to_wxyz(torch.as_tensor(quat_xyzw, dtype=torch.float32)[None]))
    x_axis, y_axis, z_axis = body_axes(quat)
    return float(pitch_from_axes(x_axis, z_axis)[0]), float(roll_from_axes(y_axis)[0])


class ObservationBuilder:
    """Sensors + last action + command -> the policy's (1, obs_dim) float32 input."""

    def __init__(self, default_pose, scales: ObservationScales, base_ang_vel: bool, num_skills: int,
                 height_estimator: BaseHeightEstimator | None = None, gait_clock_hz: float = 0.0):
        self.default_pose = torch.as_tensor(np.asarray(default_pose), dtype=torch.float32)[None]
        self.scales = scales
        self.base_ang_vel = base_ang_vel
        self.num_skills = num_skills
        self.height_estimator = height_estimator
        self.gait_clock_hz = gait_clock_hz  # > 0: the policy sees the gait clock (env.observations)

    def height(self, s: RobotSensors) -> float:
        if s.base_height is not None:
            return s.base_height
        if self.height_estimator is None:
            raise ValueError("the robot sends no base height and no estimator is set")
        return self.height_estimator(s.quat_xyzw, s.joint_pos)

    def __call__(self, s: RobotSensors, last_action: np.ndarray, skill: int, velocity: float,
                 clock_s: float = 0.0) -> np.ndarray:
        """``clock_s``: the gait clock's time, seconds since the policy took over (the env's
        episode start); unused unless the policy sees the clock."""
        f32 = torch.float32
        # float64 sensor values -> float32, as RobotState.from_backend converts the simulator's
        quat = canonical_quat(xyzw_to_wxyz(torch.as_tensor(np.asarray(s.quat_xyzw, np.float64))[None]).float())
        joint_pos = torch.as_tensor(np.asarray(s.joint_pos, np.float64))[None].float()
        joint_vel = torch.as_tensor(np.asarray(s.joint_vel, np.float64))[None].float()
        height = torch.tensor([[self.height(s)]], dtype=torch.float64).float()
        gyro = torch.as_tensor(np.asarray(s.gyro, np.float64))[None].float() if self.base_ang_vel else None
        command = command_observation(torch.tensor([skill]), torch.tensor([velocity], dtype=f32), self.num_skills)
        clock = gait_clock(torch.tensor([clock_s]), self.gait_clock_hz) if self.gait_clock_hz > 0 else None
        obs = policy_observation(wxyz_to_xyzw(quat), height, joint_pos - self.default_pose, joint_vel,
                                 torch.as_tensor(np.asarray(last_action), dtype=f32)[None], command, self.scales, gyro,
                                 clock)
        return obs.numpy()
