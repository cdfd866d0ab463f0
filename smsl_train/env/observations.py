"""Observation groups (a TensorDict per step), batched torch code.

policy (the paper's O, section 3: the state S without base velocities and foot positions), 32:
  base_quat      4  x y z w (the paper's order), sign with w >= 0
  base_height    1  m above the ground under the base            x scales.base_height
  joint_pos      8  rad, relative to the default pose            x scales.joint_pos
  joint_vel      8  rad/s                                        x scales.joint_vel (0.05)
  last_action    8  the previous step's (clipped) action
  command        3  [c_v m/s, one-hot skill (biped, quadruped)]
  base_ang_vel   3  rad/s, base frame, only with EnvConfig.policy_base_ang_vel (35 then; not the
                    paper's O, which leaves the IMU's gyro out)  x scales.base_ang_vel (0.25)
  gait_clock     2  [sin, cos] of 2 pi f t, t s since the episode start, only with
                    EnvConfig.gait_clock_hz = f > 0 (not the paper's O); never noised
critic (asymmetric actor-critic: all of S and the feet), 46 = policy without noise, then:
  base_lin_vel   3  m/s, base frame                              x scales.base_lin_vel
  base_ang_vel   3  rad/s, base frame                            x scales.base_ang_vel (0.25)
  foot_contact   4  1 where the foot touches the ground, [FL, FR, HL, HR]
  foot_height    4  m, sphere bottom above the ground            x scales.foot_height
amp (the discriminator's state, joint positions only, section 3.1), 8:
  joint_pos      8  rad, absolute (as in the expert clips)

Observation noise (config.noise, off by default) is uniform, added to the policy group only.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict

from smsl_train.env.config import ObservationNoise, ObservationScales
from smsl_train.env.rotations import wxyz_to_xyzw
from smsl_train.env.state import RobotState

POLICY_LAYOUT = (
    ("base_quat", 4),
    ("base_height", 1),
    ("joint_pos", 8),
    ("joint_vel", 8),
    ("last_action", 8),
    ("command", 3),
)
# Optional policy input (EnvConfig.policy_base_ang_vel, not the paper's O), appended after
# "command" so that the paper's columns keep their places.
POLICY_ANG_VEL_LAYOUT = (("base_ang_vel", 3),)
POLICY_CLOCK_LAYOUT = (("gait_clock", 2),)
CRITIC_EXTRA_LAYOUT = (("base_lin_vel", 3), ("base_ang_vel", 3), ("foot_contact", 4), ("foot_height", 4))
AMP_LAYOUT = (("joint_pos", 8),)


def policy_layout(base_ang_vel: bool = False, gait_clock: bool = False) -> tuple[tuple[str, int], ...]:
    """The policy group's columns: the paper's O, plus the IMU's angular velocity and the gait
    clock when asked (in that order)."""
    return (POLICY_LAYOUT + (POLICY_ANG_VEL_LAYOUT if base_ang_vel else ())
            + (POLICY_CLOCK_LAYOUT if gait_clock else ()))


def gait_clock(seconds: torch.Tensor, hz: float) -> torch.Tensor:
    """(N,) seconds since the episode start -> (N, 2) [sin, cos] of 2 pi hz t."""
    phase = (2.0 * torch.pi * hz) * seconds.to(torch.float64)
    return torch.stack((torch.sin(phase), torch.cos(phase)), dim=-1).float()


def layout_slices(layout: tuple[tuple[str, int], ...]) -> dict[str, slice]:
    """Name -> slice of the group's columns."""
    out, start = {}, 0
    for name, size in layout:
        out[name] = slice(start, start + size)
        start += size
    return out


def _uniform(shape: tuple[int, ...], bound: float, generator: torch.Generator, device: torch.device) -> torch.Tensor:
    return ((2 * torch.rand(shape, generator=generator) - 1) * bound).to(device)


def policy_observation(
    quat_xyzw: torch.Tensor,
    base_height: torch.Tensor,
    joint_pos_rel: torch.Tensor,
    joint_vel: torch.Tensor,
    last_action: torch.Tensor,
    command: torch.Tensor,
    scales: ObservationScales,
    base_ang_vel: torch.Tensor | None = None,
    clock: torch.Tensor | None = None,
) -> torch.Tensor:
    """The policy group from its physical parts (N rows each): the one function that both the
    training env and the deployment runtime (``smsl_train.deploy``) build the policy's input with.
    ``quat_xyzw`` with w >= 0, ``base_height`` (N, 1) m, ``joint_pos_rel`` rad from the default
    pose; ``base_ang_vel`` (base frame, rad/s) and ``clock`` (:func:`gait_clock`) are appended
    when given."""
    parts = [quat_xyzw, base_height * scales.base_height, joint_pos_rel * scales.joint_pos,
             joint_vel * scales.joint_vel, last_action, command]
    if base_ang_vel is not None:
        parts.append(base_ang_vel * scales.base_ang_vel)
    if clock is not None:
        parts.append(clock.to(quat_xyzw.dtype))
    return torch.cat(parts, dim=-1)


def compute_observations(
    state: RobotState,
    last_action: torch.Tensor,
    command: torch.Tensor,
    default_pose: torch.Tensor,
    scales: ObservationScales,
    noise: ObservationNoise,
    generator: torch.Generator,
    policy_base_ang_vel: bool = False,
    clock: torch.Tensor | None = None,
) -> TensorDict:
    """All groups for the environments in ``state`` (N rows). ``policy_base_ang_vel`` appends the
    base angular velocity (base frame, x scales.base_ang_vel) to the policy group; ``clock``
    (N, 2), the gait clock, goes after it, without noise."""
    n = state.joint_pos.shape[0]
    quat = wxyz_to_xyzw(state.base_quat)
    height = state.base_height[:, None]
    joint_pos = state.joint_pos - default_pose
    joint_vel = state.joint_vel
    ang_vel = state.base_ang_vel

    def policy_group(quat, height, joint_pos, joint_vel, ang_vel):
        return policy_observation(quat, height, joint_pos, joint_vel, last_action, command, scales,
                                  ang_vel if policy_base_ang_vel else None, clock)

    clean = policy_group(quat, height, joint_pos, joint_vel, ang_vel)
    if noise.enabled:
        dev = clean.device
        quat = quat + _uniform(quat.shape, noise.base_quat, generator, dev)
        height = height + _uniform(height.shape, noise.base_height, generator, dev)
        joint_pos = joint_pos + _uniform(joint_pos.shape, noise.joint_pos, generator, dev)
        joint_vel = joint_vel + _uniform(joint_vel.shape, noise.joint_vel, generator, dev)
        ang_vel = ang_vel + _uniform(ang_vel.shape, noise.base_ang_vel, generator, dev)
        policy = policy_group(quat, height, joint_pos, joint_vel, ang_vel)
    else:
        policy = clean
    critic = torch.cat(
        (
            clean,
            state.base_lin_vel * scales.base_lin_vel,
            state.base_ang_vel * scales.base_ang_vel,
            state.foot_contact.float(),
            state.foot_height * scales.foot_height,
        ),
        dim=-1,
    )
    amp = state.joint_pos.clone()
    return TensorDict({"policy": policy, "critic": critic, "amp": amp}, batch_size=[n])
