"""Commands C = [c_v, one-hot skill] (paper section 4.1) and the pluggable skill sampler.

Each episode has two halves (paper section 4.2: 1,000 steps, 500 per skill), or more segments
with ``CommandConfig.switch_interval``. At the episode start and at each switch the skill
sampler draws the skill of each environment concerned;
c_v is drawn uniformly from the velocity range. The trainer replaces the uniform sampler with
ACSM (adaptive command sampling) through the same interface.
"""

from __future__ import annotations

from typing import Protocol

import torch

from smsl_train.env.config import SKILLS, CommandConfig


class SkillSampler(Protocol):
    """Chooses skills for environments starting an episode or reaching the switch step."""

    def sample(self, env_ids: torch.Tensor, previous: torch.Tensor | None, generator: torch.Generator) -> torch.Tensor:
        """Skill indices (len(env_ids),) long. ``previous`` is the ending half's skill at a
        switch, None at an episode start."""
        ...


class UniformSkillSampler:
    """Every skill with the same probability (or fixed probabilities ``probs``)."""

    def __init__(self, num_skills: int = len(SKILLS), probs: list[float] | None = None):
        p = torch.full((num_skills,), 1.0 / num_skills) if probs is None else torch.tensor(probs, dtype=torch.float)
        if p.shape != (num_skills,) or (p < 0).any() or p.sum() <= 0:
            raise ValueError(f"skill probabilities {probs} do not fit {num_skills} skills")
        self.probs = p / p.sum()

    def sample(self, env_ids: torch.Tensor, previous: torch.Tensor | None, generator: torch.Generator) -> torch.Tensor:
        return torch.multinomial(self.probs, len(env_ids), replacement=True, generator=generator).to(env_ids.device)


class FixedSkillSampler:
    """A given skill in the first half and another in the second (evaluation of skill pairs)."""

    def __init__(self, first: int, second: int | None = None):
        self.first, self.second = first, first if second is None else second

    def sample(self, env_ids: torch.Tensor, previous: torch.Tensor | None, generator: torch.Generator) -> torch.Tensor:
        return torch.full(
            (len(env_ids),), self.first if previous is None else self.second, dtype=torch.long, device=env_ids.device
        )


def is_switch(cfg: CommandConfig, steps: torch.Tensor) -> torch.Tensor:
    """Whether each episode step count (after the step) is a switch of the skill command: at
    ``switch_step``, and with ``switch_interval`` every that many steps after it."""
    if not cfg.switch_interval:
        return steps == cfg.switch_step
    return (steps >= cfg.switch_step) & ((steps - cfg.switch_step) % cfg.switch_interval == 0)


class CommandManager:
    """Holds each environment's command and draws new ones at episode start and at the switch."""

    def __init__(self, num_envs: int, cfg: CommandConfig, sampler: SkillSampler, device: torch.device):
        self.cfg = cfg
        self.sampler = sampler
        self.num_skills = len(SKILLS)
        self.skill = torch.zeros(num_envs, dtype=torch.long, device=device)  # index into SKILLS
        self.velocity = torch.zeros(num_envs, device=device)  # c_v, m/s

    def _draw_velocity(self, n: int, generator: torch.Generator) -> torch.Tensor:
        lo, hi = self.cfg.velocity_range
        return lo + (hi - lo) * torch.rand(n, generator=generator).to(self.velocity.device)

    def resample(self, ids: torch.Tensor, generator: torch.Generator, at_switch: bool) -> None:
        if len(ids) == 0:
            return
        previous = self.skill[ids] if at_switch else None
        self.skill[ids] = self.sampler.sample(ids, previous, generator).to(self.skill.device)
        if not at_switch or self.cfg.resample_velocity_at_switch:
            self.velocity[ids] = self._draw_velocity(len(ids), generator)

    def as_observation(self) -> torch.Tensor:
        """(N, 1 + num_skills): [c_v, one-hot skill]."""
        return command_observation(self.skill, self.velocity, self.num_skills)


def command_observation(skill: torch.Tensor, velocity: torch.Tensor, num_skills: int = len(SKILLS)) -> torch.Tensor:
    """(N, 1 + num_skills) [c_v, one-hot skill] of skill indices (N,) long and c_v (N,) m/s."""
    one_hot = torch.nn.functional.one_hot(skill, num_skills).float()
    return torch.cat((velocity[:, None].float(), one_hot), dim=-1)
