"""Generated expert motions and constructed states for the environment tests."""

from __future__ import annotations

import numpy as np
import torch

from smsl_train.env.resets import ExpertMotion
from smsl_train.env.state import RobotState


def quat_xyzw_about_y(angle: np.ndarray) -> np.ndarray:
    """(T, 4) xyzw rotation about the world y axis by angle (rad); negative = nose up."""
    angle = np.asarray(angle, dtype=float)
    return np.stack([np.zeros_like(angle), np.sin(angle / 2), np.zeros_like(angle), np.cos(angle / 2)], axis=-1)


def trot_motion(
    default_pose: np.ndarray, seconds: float = 2.0, fps: float = 50.0, freq: float = 1.5, amplitude: float = 0.25
) -> ExpertMotion:
    """Diagonal legs in phase: q = default + a sin(2 pi f t + phase), level base rocking slightly."""
    t = np.arange(int(seconds * fps)) / fps
    phase = np.array([0, 0, np.pi, np.pi, np.pi, np.pi, 0, 0])  # FL & HR together, FR & HL together
    q = default_pose + amplitude * np.sin(2 * np.pi * freq * t[:, None] + phase)
    return ExpertMotion(
        q=q,
        base_quat_xyzw=quat_xyzw_about_y(0.05 * np.sin(2 * np.pi * freq * t)),
        fps=fps,
        skill="quadruped",
        name="generated_trot",
    )


def biped_motion(seconds: float = 1.0, fps: float = 50.0, pitch_rate: float = 0.5) -> ExpertMotion:
    """Nose-up body (80 deg, pitching at a constant rate), hind legs stretched below, front legs tucked."""
    t = np.arange(int(seconds * fps)) / fps
    angle = -np.deg2rad(80) - pitch_rate * t  # about y; negative = nose up
    q = np.tile([0.5, -1.0, 0.5, -1.0, 1.6, -0.6, 1.6, -0.6], (len(t), 1))
    q[:, 5] += 0.2 * np.sin(2 * np.pi * t)
    return ExpertMotion(q=q, base_quat_xyzw=quat_xyzw_about_y(angle), fps=fps, skill="biped", name="generated_biped")


def constructed_state(n: int = 1, **fields) -> RobotState:
    """A RobotState with neutral values (level, at rest, feet down) and the given fields replaced."""
    base = dict(
        base_pos=torch.tensor([[0.0, 0.0, 0.22]]).repeat(n, 1),
        base_quat=torch.tensor([[1.0, 0.0, 0.0, 0.0]]).repeat(n, 1),
        base_lin_vel_world=torch.zeros(n, 3),
        base_lin_vel=torch.zeros(n, 3),
        base_ang_vel=torch.zeros(n, 3),
        joint_pos=torch.zeros(n, 8),
        joint_vel=torch.zeros(n, 8),
        foot_pos=torch.zeros(n, 4, 3),
        foot_contact=torch.ones(n, 4, dtype=torch.bool),
        foot_height=torch.zeros(n, 4),
        base_height=torch.full((n,), 0.22),
        heading=torch.tensor([[1.0, 0.0]]).repeat(n, 1),
        forward_velocity=torch.zeros(n),
        pitch=torch.zeros(n),
        roll=torch.zeros(n),
        link_contacts=torch.zeros(n, 9, dtype=torch.bool),
    )
    base.update(fields)
    return RobotState(**base)
