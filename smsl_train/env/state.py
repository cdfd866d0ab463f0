"""RobotState: the quantities that observations, rewards and terminations read, derived once per
step from the backend's arrays as batched float32 torch tensors."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from smsl_train.env.backend import PhysicsBackend
from smsl_train.env.rotations import body_axes, quat_rotate_inverse


def canonical_quat(quat_wxyz: torch.Tensor) -> torch.Tensor:
    """Unit quaternion (N, 4) wxyz with the sign chosen so that w >= 0 (what observations see)."""
    quat = quat_wxyz / quat_wxyz.norm(dim=-1, keepdim=True)
    return torch.where(quat[:, :1] < 0, -quat, quat)


def pitch_from_axes(x_axis: torch.Tensor, z_axis: torch.Tensor) -> torch.Tensor:
    """Nose-up pitch (N,) rad: atan2(x_b.z, z_b.z), continuous through level (0) and vertical
    (pi/2), past vertical when the robot tips backwards (> pi/2) and negative nose-down."""
    return torch.atan2(x_axis[:, 2], z_axis[:, 2])


def roll_from_axes(y_axis: torch.Tensor) -> torch.Tensor:
    """Lateral tilt (N,) rad: asin of the base y axis's world z component."""
    return torch.asin(y_axis[:, 2].clamp(-1, 1))


@dataclass
class RobotState:
    base_pos: torch.Tensor  # (N, 3) m, world
    base_quat: torch.Tensor  # (N, 4) wxyz, sign chosen so that w >= 0
    base_lin_vel_world: torch.Tensor  # (N, 3) m/s
    base_lin_vel: torch.Tensor  # (N, 3) m/s, base frame
    base_ang_vel: torch.Tensor  # (N, 3) rad/s, base frame
    joint_pos: torch.Tensor  # (N, n) rad
    joint_vel: torch.Tensor  # (N, n) rad/s
    foot_pos: torch.Tensor  # (N, 4, 3) m, world, foot frames (sphere centres) [FL, FR, HL, HR]
    foot_contact: torch.Tensor  # (N, 4) bool, touch sensor above the contact threshold
    foot_height: torch.Tensor  # (N, 4) m, sphere bottom above the ground under it
    base_height: torch.Tensor  # (N,) m, base origin above the ground under it
    heading: torch.Tensor  # (N, 2) unit, horizontal forward direction (see below)
    forward_velocity: torch.Tensor  # (N,) m/s, base velocity along heading: v_t of eqs. 11 and 16
    pitch: torch.Tensor  # (N,) rad, nose-up pitch: 0 level, +pi/2 nose straight up (see below)
    roll: torch.Tensor  # (N,) rad, lateral tilt: asin of the base y axis's world z component
    link_contacts: torch.Tensor  # (N, k) bool, collision geoms touching the ground (backend order)

    @staticmethod
    def from_backend(backend: PhysicsBackend, contact_threshold: float, rows: torch.Tensor | None = None) -> RobotState:
        """The state of every simulation, or of ``rows`` (indices) only, in that order."""
        pick = (lambda a: a) if rows is None else (lambda a: a[rows])
        qpos = pick(backend.qpos).float()
        qvel = pick(backend.qvel).float()
        base_pos = qpos[:, :3]
        quat = canonical_quat(qpos[:, 3:7])
        lin_world = qvel[:, :3]
        x_axis, y_axis, z_axis = body_axes(quat)
        # Heading (Eq. 16 says "define the frame once"): the horizontal direction perpendicular to
        # the base's lateral (y) axis, i.e. normalise(y_b x e_z). It is the quadruped's forward
        # direction and stays the same while the body pitches up to the vertical bipedal stance,
        # where the base's x axis points up and has no horizontal part.
        heading = torch.stack((y_axis[:, 1], -y_axis[:, 0]), dim=-1)
        heading = heading / heading.norm(dim=-1, keepdim=True).clamp_min(1e-6)
        foot_pos = pick(backend.foot_pos).float()
        ground_feet = backend.ground_height(foot_pos[..., :2])
        ground_base = backend.ground_height(base_pos[:, :2])
        return RobotState(
            base_pos=base_pos,
            base_quat=quat,
            base_lin_vel_world=lin_world,
            base_lin_vel=quat_rotate_inverse(quat, lin_world),
            base_ang_vel=qvel[:, 3:6],  # MuJoCo's free-joint angular velocity is in the body frame
            joint_pos=qpos[:, 7:],
            joint_vel=qvel[:, 6:],
            foot_pos=foot_pos,
            foot_contact=pick(backend.foot_force).float() > contact_threshold,
            foot_height=foot_pos[..., 2] - backend.foot_radius - ground_feet,
            base_height=base_pos[:, 2] - ground_base,
            heading=heading,
            forward_velocity=(lin_world[:, :2] * heading).sum(-1),
            pitch=pitch_from_axes(x_axis, z_axis),
            roll=roll_from_axes(y_axis),
            link_contacts=pick(backend.link_contacts) > 0,
        )
