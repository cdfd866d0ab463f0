"""CassiPPO: AMPPPO with Cassi's skill discriminator and reward ([C alg, cfg]).

Inherited unchanged from AMPPPO: PPO, the imitation discriminator on [phi(s), phi(s')] (the env's
"amp" group is phi; LSGAN + gradient penalty, reward max(0, 1 - (d - 1)^2 / 4)), its policy replay,
and STA when the preset enables it. Replaced: the expert pairs (phi of the clips' playback,
``expert.py``) and, with ``discriminator_optimizer = "sgd"``, the discriminator's optimiser.
Added per rollout step: the window W of the last 8 frames of phi ending at s', the ensemble's
probabilities q_m(. | W), the skill reward r^S and DISDAIN bonus r^D for the episode's z, and
(full windows only) W into z's buffer. The step's reward is

    r = w^G r^G + w^I r^I + s (w_S r^S + w_D r^D),   clipped at >= 0

with s = ``reward_scale`` (0.02; w^G and w^I carry it already in the presets). After PPO's and
the discriminator's updates, each ensemble member takes ``classifier_mini_batches`` Adam steps of
cross-entropy on its own class-balanced batches.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict

from dataset_tools.files import InputError
from smsl_train.cassi.config import CassiConfig
from smsl_train.cassi.expert import ExpertFeatureTransitions
from smsl_train.cassi.skills import (
    SkillClassifierEnsemble,
    SkillWindowBuffers,
    WindowTracker,
    disdain_bonus,
    fit_classifiers,
    skill_reward,
)
from smsl_train.trainer.amp_ppo import AMPPPO, _cfg


class CassiPPO(AMPPPO):
    def __init__(self, actor, critic, storage, cassi: dict | None = None, **kwargs):
        super().__init__(actor, critic, storage, **kwargs)
        if self.amp_cfg.history != 1:  # its expert pairs (expert.py) are (phi(s), phi(s')) only
            raise InputError(f"the Cassi baseline's discriminator takes pairs: amp.history must be 1, is "
                             f"{self.amp_cfg.history}")
        self.cassi_cfg: CassiConfig = _cfg(CassiConfig, cassi)
        c = self.cassi_cfg
        feature_dim = storage.observations["amp"].shape[-1]
        self.window_dim = c.window * feature_dim
        self.classifier = SkillClassifierEnsemble(self.window_dim, c.num_skills, c.ensemble_size,
                                                  c.classifier_hidden_dims).to(self.device)
        self.classifier_optimizers = [
            torch.optim.Adam(m.parameters(), lr=c.classifier_learning_rate, weight_decay=c.classifier_weight_decay)
            for m in self.classifier.members
        ]
        self.skill_buffers = SkillWindowBuffers(c.num_skills, c.buffer_size_per_skill, self.window_dim)
        if c.discriminator_optimizer == "sgd":
            self.disc_optimizer = torch.optim.SGD(
                self.discriminator.parameters(), lr=self.amp_cfg.learning_rate, momentum=c.discriminator_momentum,
                weight_decay=c.discriminator_weight_decay,
            )
        self.windows: WindowTracker | None = None
        self._skill_terms: tuple[torch.Tensor, torch.Tensor] | None = None
        self._skill_sums = torch.zeros(3)  # r^S, r^D, steps

    def attach(self, env, motions) -> None:
        super().attach(env, motions)
        self.expert = ExpertFeatureTransitions(motions, env.robot, env.dt, self.cassi_cfg.features,
                                               self.amp_cfg.clip_weights)
        phi = env.get_observations()["amp"].to(self.device)
        self.windows = WindowTracker(env.num_envs, self.cassi_cfg.window, phi.shape[-1], self.device)
        self.windows.restart(phi)

    # --- rollout ---
    def process_env_step(self, obs: TensorDict, rewards: torch.Tensor, dones: torch.Tensor, extras: dict) -> None:
        z = extras["latent"].to(self.device)
        windows = self.windows.push(extras["next_obs"]["amp"].to(self.device))
        probs = self.classifier.probabilities(windows)
        r_skill, r_disdain = skill_reward(probs, z), disdain_bonus(probs)
        full = self.windows.full
        self.skill_buffers.insert(windows[full], z[full])
        self._skill_terms = (r_skill, r_disdain)
        self._skill_sums += torch.tensor([float(r_skill.mean()), float(r_disdain.mean()), 1.0])
        log = extras.setdefault("log", {})
        log["/reward/skill"] = r_skill.mean()
        log["/reward/disdain"] = r_disdain.mean()
        super().process_env_step(obs, rewards, dones, extras)
        ended = torch.nonzero(dones.bool()).flatten()
        if len(ended):
            self.windows.restart(obs["amp"][ended].to(self.device), ended)

    def total_reward(self, env_reward: torch.Tensor, style: torch.Tensor, extras: dict) -> torch.Tensor:
        c = self.cassi_cfg
        r_skill, r_disdain = self._skill_terms
        total = env_reward + style + c.reward_scale * (c.w_skill * r_skill + c.w_disdain * r_disdain)
        return total.clamp(min=0.0) if c.clip_total_at_zero else total

    def compute_returns(self, obs: TensorDict) -> None:
        super().compute_returns(obs)
        s = self._skill_sums
        self.iteration_stats["Cassi/skill_reward"] = float(s[0] / s[2].clamp_min(1))
        self.iteration_stats["Cassi/disdain_bonus"] = float(s[1] / s[2].clamp_min(1))
        self._skill_sums.zero_()

    # --- learning ---
    def update(self) -> dict[str, float]:
        losses = super().update()
        losses.update(self.update_classifier())
        return losses

    def update_classifier(self) -> dict[str, float]:
        """Cross-entropy steps of every member on class-balanced, per-member bootstrap batches."""
        c = self.cassi_cfg
        loss, accuracy = fit_classifiers(self.classifier, self.classifier_optimizers, self.skill_buffers,
                                         c.classifier_mini_batches, c.classifier_batch_size, self.generator,
                                         self.device)
        if not accuracy:
            return {}
        for m, acc in enumerate(accuracy):
            self.iteration_stats[f"Cassi/classifier_accuracy_{m}"] = acc
        self.iteration_stats["Cassi/classifier_loss"] = loss
        self.iteration_stats["Cassi/classifier_accuracy"] = sum(accuracy) / len(accuracy)
        return {"skill_classifier": loss}

    def train_mode(self) -> None:
        super().train_mode()
        self.classifier.train()

    def eval_mode(self) -> None:
        super().eval_mode()
        self.classifier.eval()

    # --- checkpoints (the window buffers are not saved: they refill within a few iterations) ---
    def save(self) -> dict:
        out = super().save()
        out["skill_classifier_state_dict"] = self.classifier.state_dict()
        out["skill_classifier_optimizer_state_dicts"] = [o.state_dict() for o in self.classifier_optimizers]
        return out

    def load(self, loaded_dict: dict, load_cfg: dict | None, strict: bool) -> bool:
        iteration = super().load(loaded_dict, load_cfg, strict)
        if "skill_classifier_state_dict" in loaded_dict:
            self.classifier.load_state_dict(loaded_dict["skill_classifier_state_dict"], strict=strict)
            for o, state in zip(self.classifier_optimizers, loaded_dict["skill_classifier_optimizer_state_dicts"],
                                strict=True):
                o.load_state_dict(state)
        return iteration
