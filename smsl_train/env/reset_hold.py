"""How long the robot stays up from an expert reset without a policy: a check of the clips.

Every environment starts from a frame of the given expert clips (the env's expert reset: the
frame's joints, orientation and velocities, lowest foot on the ground) and then applies one
constant action until it is down: its episode ends (ground contact of the base or a leg link, an
orientation out of the skill's range; terminations.py), or it leaves the reset posture, i.e. its
nose-up pitch moves more than ``max_tilt`` from the reset's or its base sinks below
``min_height_ratio`` of the reset height. (The env's terminations alone do not see every fall: an
upright biped that tips forward onto its front feet rests on four feet, which ends no episode.)

- ``"zero"``: action 0, i.e. the PD target is the default pose;
- ``"hold"``: the action whose PD target is the reset frame's own joint positions,
  (q - default pose) / action scale.

A clip whose frames are statically balanced stands longer under ``"hold"``; nothing is learned.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import torch

from dataset_tools.files import InputError
from smsl_train.env.commands import FixedSkillSampler
from smsl_train.env.config import SKILLS, EnvConfig
from smsl_train.env.resets import ExpertMotion
from smsl_train.env.vec_env import SkillEnv

MODES = ("zero", "hold")
GROUND_CONTACT = 2e-3  # m, a foot whose sphere bottom is this close to the ground at the reset stands on it
MAX_TILT = 0.5  # rad (29 deg), nose-up pitch change from the reset that counts as down
MIN_HEIGHT_RATIO = 0.75  # base height below this share of the reset height counts as down


@dataclass(frozen=True)
class HoldResult:
    mode: str  # one of MODES
    duration_s: float  # the longest time measured (the episodes that last it are "up")
    seconds: np.ndarray  # (N,) s until each environment was first down (duration_s if it was not)
    feet_down: np.ndarray  # (N,) number of feet on the ground at the reset

    @property
    def up(self) -> np.ndarray:
        """(N,) bool: still up at duration_s."""
        return self.seconds >= self.duration_s

    def summary(self, mask: np.ndarray | None = None) -> str:
        s = self.seconds if mask is None else self.seconds[mask]
        up = self.up if mask is None else self.up[mask]
        if not len(s):
            return "no environments"
        return (
            f"mean {s.mean():.2f} s, median {np.median(s):.2f} s, max {s.max():.2f} s, {int(up.sum())}/{len(s)} up after "
            f"{self.duration_s:g} s"
        )


def expert_reset_hold(
    motions: Sequence[ExpertMotion],
    skill: str,
    mode: str = "hold",
    num_envs: int = 64,
    duration_s: float = 10.0,
    seed: int = 0,
    cfg: EnvConfig | None = None,
    max_tilt: float = MAX_TILT,
    min_height_ratio: float = MIN_HEIGHT_RATIO,
) -> HoldResult:
    """Start ``num_envs`` environments (commanded ``skill``) from the clips' frames, apply the
    ``mode`` action and measure how long each stays up (see the module docstring)."""
    if mode not in MODES:
        raise InputError(f"unknown mode '{mode}' (known: {', '.join(MODES)})")
    if skill not in SKILLS:
        raise InputError(f"unknown skill '{skill}' (known: {', '.join(SKILLS)})")
    if num_envs < 1 or not duration_s > 0:
        raise InputError(f"need num_envs >= 1 and duration_s > 0, got {num_envs} and {duration_s}")
    cfg = replace(cfg or EnvConfig(nthread=1), num_envs=num_envs, seed=seed)
    env = SkillEnv(cfg, expert=list(motions), skill_sampler=FixedSkillSampler(SKILLS.index(skill)))
    state = env.robot_state()
    feet_down = (state.foot_height < GROUND_CONTACT).sum(-1).numpy()
    pitch0, height0 = state.pitch.clone(), state.base_height.clone()
    if mode == "zero":
        action = torch.zeros(num_envs, env.num_actions)
    else:
        action = (state.joint_pos - env.default_pose) / env.action_scale
    steps = max(1, round(duration_s / env.dt))
    ended_at = torch.full((num_envs,), steps)
    ended = torch.zeros(num_envs, dtype=torch.bool)
    for k in range(steps):
        _, _, dones, _ = env.step(action)  # an ended environment restarts; only its first episode counts
        now = env.robot_state()  # after the restarts: only read where the episode went on
        left = ((now.pitch - pitch0).abs() > max_tilt) | (now.base_height < min_height_ratio * height0)
        down = dones | left
        first = down & ~ended
        ended_at[first] = k + 1
        ended |= down
        if ended.all():
            break
    seconds = ended_at.numpy() * env.dt
    return HoldResult(mode=mode, duration_s=steps * env.dt, seconds=seconds, feet_down=feet_down)
