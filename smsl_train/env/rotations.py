"""Batched quaternion helpers (torch). Quaternions are MuJoCo's w x y z unless a name says xyzw."""

from __future__ import annotations

import math

import torch


def quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton product a * b, (..., 4) wxyz."""
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack(
        (
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ),
        dim=-1,
    )


def quat_conj(q: torch.Tensor) -> torch.Tensor:
    return torch.cat((q[..., :1], -q[..., 1:]), dim=-1)


def quat_rotate(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """R(q) v: body -> world. q (..., 4) wxyz unit, v (..., 3)."""
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * torch.cross(u, v, dim=-1)
    return v + w * t + torch.cross(u, t, dim=-1)


def quat_rotate_inverse(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """R(q)^T v: world -> body."""
    return quat_rotate(quat_conj(q), v)


def body_axes(q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The base's x, y, z axes in world coordinates, each (..., 3): the columns of R(q)."""
    w, x, y, z = q.unbind(-1)
    ax = torch.stack((1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)), dim=-1)
    ay = torch.stack((2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)), dim=-1)
    az = torch.stack((2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)), dim=-1)
    return ax, ay, az


def yaw_quat(yaw: torch.Tensor) -> torch.Tensor:
    """Rotation about world z by yaw (rad), (..., 4) wxyz."""
    zeros = torch.zeros_like(yaw)
    return torch.stack((torch.cos(yaw / 2), zeros, zeros, torch.sin(yaw / 2)), dim=-1)


def xyzw_to_wxyz(q: torch.Tensor) -> torch.Tensor:
    return torch.cat((q[..., 3:], q[..., :3]), dim=-1)


def wxyz_to_xyzw(q: torch.Tensor) -> torch.Tensor:
    return torch.cat((q[..., 1:], q[..., :1]), dim=-1)


def angular_velocity_body(q0: torch.Tensor, q1: torch.Tensor, dt: float) -> torch.Tensor:
    """Body-frame angular velocity (rad/s) that turns q0 into q1 in dt seconds, (..., 3).

    delta = q0^-1 q1 is the rotation in body coordinates; its axis-angle over dt is the rate.
    """
    delta = quat_mul(quat_conj(q0), q1)
    delta = torch.where(delta[..., :1] < 0, -delta, delta)  # shortest way round
    vec = delta[..., 1:]
    s = vec.norm(dim=-1, keepdim=True)
    angle = 2.0 * torch.atan2(s, delta[..., :1])
    scale = torch.where(s > 1e-12, angle / s.clamp_min(1e-12), torch.full_like(s, 2.0))
    return vec * scale / dt


HALF_PI = math.pi / 2
