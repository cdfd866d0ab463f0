"""phi: the state features Cassi's discriminators see, from the env's state or a clip's playback.

full (Cassi's own dataset, [C ML], 26):
  base_lin_vel 3 (m/s, base frame), base_ang_vel 3 (rad/s, base frame), projected_gravity 3
  (unit gravity in the base frame), base_height 1 (m), joint_pos 8 (rad), joint_vel 8 (rad/s)
pos (the SMSL paper's Cassi (pos) and Cassi (STA): "we retain the information of the quaternion
and joint position", section 5.1), 12:
  joint_pos 8 (rad), base_quat 4 (x y z w, heading removed, w >= 0)

The quaternion's heading (yaw) is removed: every reset turns the robot to a random heading and
the clips all face +x, so with yaw the discriminator would separate policy from expert by the
heading alone. What is left is the roll and pitch of the body, which the clips do carry.
"""

from __future__ import annotations

import torch

from smsl_train.env.rotations import body_axes, quat_mul, quat_rotate_inverse, wxyz_to_xyzw, yaw_quat

JOINTS = ("FL_HFE", "FL_KFE", "FR_HFE", "FR_KFE", "HL_HFE", "HL_KFE", "HR_HFE", "HR_KFE")


def feature_columns(features: str, joint_names: tuple[str, ...] = JOINTS) -> tuple[str, ...]:
    """Column names of phi, in order."""
    xyz = ("x", "y", "z")
    if features == "full":
        return (
            *(f"base_lin_vel_{a}" for a in xyz),
            *(f"base_ang_vel_{a}" for a in xyz),
            *(f"projected_gravity_{a}" for a in xyz),
            "base_height",
            *(f"joint_pos_{j}" for j in joint_names),
            *(f"joint_vel_{j}" for j in joint_names),
        )
    if features == "pos":
        return (*(f"joint_pos_{j}" for j in joint_names), *(f"base_quat_{a}" for a in ("x", "y", "z", "w")))
    raise ValueError(f"unknown feature set {features!r} (known: full, pos)")


def heading_free_quat(quat_wxyz: torch.Tensor) -> torch.Tensor:
    """(N, 4) wxyz -> (N, 4) wxyz with the heading (the SMSL env's: the horizontal direction
    perpendicular to the base's y axis) turned back to +x, sign w >= 0."""
    _, y_axis, _ = body_axes(quat_wxyz)
    yaw = torch.atan2(-y_axis[:, 0], y_axis[:, 1])  # heading = (y_b.y, -y_b.x)
    out = quat_mul(yaw_quat(-yaw).to(quat_wxyz.dtype), quat_wxyz)
    out = out / out.norm(dim=-1, keepdim=True)
    return torch.where(out[:, :1] < 0, -out, out)


def features_from_parts(features: str, joint_pos: torch.Tensor, joint_vel: torch.Tensor, quat_wxyz: torch.Tensor,
                        base_lin_vel: torch.Tensor, base_ang_vel: torch.Tensor, base_height: torch.Tensor
                        ) -> torch.Tensor:
    """phi (N, F) from joint_pos, joint_vel (N, J), the base quaternion (N, 4) wxyz, its linear and
    angular velocity (N, 3) in the base frame and its height (N,) above the ground."""
    if features == "pos":
        return torch.cat((joint_pos, wxyz_to_xyzw(heading_free_quat(quat_wxyz))), dim=-1)
    if features != "full":
        raise ValueError(f"unknown feature set {features!r} (known: full, pos)")
    down = torch.zeros_like(base_lin_vel)
    down[:, 2] = -1.0
    gravity = quat_rotate_inverse(quat_wxyz, down)
    return torch.cat((base_lin_vel, base_ang_vel, gravity, base_height[:, None], joint_pos, joint_vel), dim=-1)


def state_features(features: str, state) -> torch.Tensor:
    """phi of a ``smsl_train.env.state.RobotState`` (N rows)."""
    return features_from_parts(features, state.joint_pos, state.joint_vel, state.base_quat, state.base_lin_vel,
                               state.base_ang_vel, state.base_height)
