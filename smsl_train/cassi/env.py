"""CassiEnv: the SMSL Solo8 env with Cassi's discrete skill variable z and features phi.

On top of ``SkillEnv`` (every step, reward, termination and reset rule is the SMSL env's):
  - z in {0..K-1}, drawn uniformly at each episode start and held through the episode ([C env]:
    ``reset_idx`` only); its one-hot is appended to the policy and critic groups;
  - the "amp" group is phi (``features.py``): what the imitation discriminator compares;
  - the env's own skill command is always the quadruped (all six gaits are quadrupedal; the
    two-skill machinery of SMSL stays idle) and its mid-episode switch is off;
  - the velocity command is redrawn every ``velocity_resample_s`` and values under
    ``velocity_deadzone`` are set to 0 ([C cfg]);
  - evaluation: ``set_latent_schedule(first, second)`` gives each environment z = first until
    ``eval_switch_step`` and z = second from then on (the survival heatmaps over skill pairs).
``extras["latent"]`` holds each step's z (before any reset), the transition's skill.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDict

import robots
from smsl_train.cassi.config import CassiConfig
from smsl_train.cassi.expert import expert_reset_source
from smsl_train.cassi.features import state_features
from smsl_train.env.commands import FixedSkillSampler
from smsl_train.env.config import QUADRUPED, EnvConfig
from smsl_train.env.resets import ExpertMotion, ExpertResetSource
from smsl_train.env.vec_env import SkillEnv


class CassiEnv(SkillEnv):
    def __init__(self, cfg: EnvConfig, cassi: CassiConfig, expert: Sequence[ExpertMotion] | ExpertResetSource | None = None,
                 **kwargs):
        self.cassi = cassi
        self.num_latents = cassi.num_skills
        self.latent = torch.zeros(cfg.num_envs, dtype=torch.long)
        self.latent_schedule: tuple[torch.Tensor, torch.Tensor] | None = None
        if expert is not None and not isinstance(expert, ExpertResetSource):
            expert = expert_reset_source(list(expert), robots.load(cfg.robot), cassi.expert_velocities)
        kwargs.setdefault("skill_sampler", FixedSkillSampler(QUADRUPED))
        super().__init__(cfg, expert=expert, **kwargs)
        self.velocity_steps = max(1, round(cassi.velocity_resample_s / self.dt))

    # --- evaluation hooks ---
    def set_latent_schedule(self, first: torch.Tensor | None, second: torch.Tensor | None = None) -> None:
        """z of each environment before / from ``cassi.eval_switch_step`` on (None: drawn at random,
        as in training); takes effect at the next reset."""
        if first is None:
            self.latent_schedule = None
            return
        first = torch.as_tensor(first, dtype=torch.long).expand(self.num_envs).clone()
        second = first.clone() if second is None else torch.as_tensor(second, dtype=torch.long).expand(self.num_envs).clone()
        self.latent_schedule = (first, second)

    # --- overrides ---
    def _observe(self, state=None, rows=None) -> TensorDict:
        if state is None:
            state = self.robot_state(rows)
        obs = super()._observe(state, rows)
        pick = slice(None) if rows is None else rows
        z = torch.nn.functional.one_hot(self.latent[pick], self.num_latents).to(obs["policy"].dtype)
        return TensorDict({
            "policy": torch.cat((obs["policy"], z), dim=-1),
            "critic": torch.cat((obs["critic"], z), dim=-1),
            "amp": state_features(self.cassi.features, state),
        }, batch_size=obs.batch_size)

    def _reset(self, ids: torch.Tensor) -> None:
        super()._reset(ids)
        if self.latent_schedule is not None:
            self.latent[ids] = self.latent_schedule[0][ids]
        else:
            self.latent[ids] = torch.randint(self.num_latents, (len(ids),), generator=self.generator)
        self._deadzone(ids)

    def _deadzone(self, ids: torch.Tensor) -> None:
        v = self.commands.velocity
        v[ids] = torch.where(v[ids].abs() < self.cassi.velocity_deadzone, torch.zeros_like(v[ids]), v[ids])

    def _step(self, actions: torch.Tensor):
        latent = self.latent.clone()
        obs, reward, dones, extras = super()._step(actions)
        extras["latent"] = latent
        steps = self.episode_length_buf
        redraw = (steps % self.velocity_steps == 0) & (steps > 0) & ~dones
        switch = torch.zeros_like(redraw)
        if self.latent_schedule is not None:
            switch = (steps == self.cassi.eval_switch_step) & ~dones
        changed = torch.nonzero(redraw | switch).flatten()
        if len(changed):
            ids = torch.nonzero(redraw).flatten()
            if len(ids):
                lo, hi = self.cfg.commands.velocity_range
                self.commands.velocity[ids] = lo + (hi - lo) * torch.rand(len(ids), generator=self.generator)
                self._deadzone(ids)
            if self.latent_schedule is not None:
                sw = torch.nonzero(switch).flatten()
                self.latent[sw] = self.latent_schedule[1][sw]
            obs = obs.clone()
            obs[changed] = self._observe(rows=changed)
            self.obs = obs
        return obs, reward, dones, extras
