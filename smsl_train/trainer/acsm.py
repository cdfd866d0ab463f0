"""Adaptive command selection (paper section 4.2, eqs. 5-6): train the weaker skill more often.

Eq. 5: rbar_x = mean over the steps of environments commanded skill x of r^G (one rollout).
Eq. 6: score_x = rbar_x / r*_x, r*_x the goal reward per step of an optimal state of skill x
       (:func:`optimal_goal_rewards`, derived from the reward definitions and their config).
The score is capped at 1: r*_x is the reward of the skill done as intended (the quadruped's is a
trot's: two stance feet on the ground), and eq. 10's mean over the four feet pays a flight phase
more (all four feet at h*: 1.0 against the trot's 0.65), so a rollout with flight phases (the
hopping the paper's section 4.4.1 calls undesired) can average above r*_x. Above 1 the weight
is at its floor either way; the cap keeps the score a share of the optimum (docs/decisions.md).
The unclipped ratio is mean_goal / r*_x.
Weights: w_x = clip(1 - score_x, floor, 1); sampling probability p_x = w_x / sum(w) (the
paper's "minimum sampling probability of 50%" read as the floor of w, DOMAIN.md s1). Until a
skill has been seen its score is 0 (weight 1).

Not in the paper, off by default (``AcsmConfig.step_share``): the weights set each skill's share
of the simulated steps instead of its share of the draws. A skill whose halves end early (a
biped that falls after 1-2 s against a quadruped that walks the whole 500 steps) gets few steps
from half of the draws; with ``step_share`` p_x is proportional to w_x / L_x, L_x the mean
number of steps a half of skill x lasts, so the expected step share p_x L_x / sum(p L) equals
w_x / sum(w). L_x is the mean length of the halves that ended in the rollout (the sampler sees
every half start, and a new draw for an environment ends its previous half), smoothed across
rollouts. Halves whose start it did not see (those running when it was attached, e.g. after a
resume) are left out, so a restored L_x is not disturbed.
"""

from __future__ import annotations

import torch

from dataset_tools.files import InputError
from smsl_train.env.rewards import optimal_goal_rewards  # noqa: F401 (r*_x of eq. 6, re-exported)
from smsl_train.trainer.distributed import all_reduce_sum


def skill_weights(score: torch.Tensor, floor: float) -> torch.Tensor:
    """w_x = clip(1 - score_x, floor, 1)."""
    return (1.0 - score).clamp(min=floor, max=1.0)


class ACSMSampler:
    """The env's SkillSampler: skills drawn with p = w / sum(w), w updated once per rollout."""

    def __init__(self, optimal: torch.Tensor, floor: float = 0.5, smoothing: float = 1.0,
                 step_share: bool = False, length_smoothing: float = 0.1):
        if not 0.0 <= floor <= 1.0:
            raise InputError(f"ACSM weight floor must be in [0, 1], is {floor}")
        if (optimal <= 0).any():
            raise ValueError(f"ACSM optimal goal rewards must be positive, are {optimal.tolist()}")
        self.optimal = optimal.float()
        self.floor = floor
        self.smoothing = smoothing
        self.step_share = step_share
        self.length_smoothing = length_smoothing  # EMA factor of L_x across rollouts
        k = len(optimal)
        self.goal_sum = torch.zeros(k)  # this rollout's r^G sums and step counts per skill
        self.count = torch.zeros(k)
        self.mean_goal = torch.zeros(k)  # rbar_x (smoothed)
        self.seen = torch.zeros(k, dtype=torch.bool)
        self.score = torch.zeros(k)
        self.weights = torch.ones(k)
        self.probs = torch.full((k,), 1.0 / k)
        self.half_length = torch.zeros(k)  # L_x, steps (smoothed); 0 until measured
        self._ended_sum = torch.zeros(k)  # this rollout's ended halves: summed lengths, count
        self._ended_count = torch.zeros(k)
        self._age = torch.zeros(0, dtype=torch.long)  # per env: steps recorded in its current half
        self._current = torch.zeros(0, dtype=torch.long)  # per env: skill of its current half
        self._seen_start = torch.zeros(0, dtype=torch.bool)  # per env: that half's start was sampled here

    def record(self, goal: torch.Tensor, skill: torch.Tensor) -> None:
        """One step: goal (N,) r^G, skill (N,) long."""
        k = len(self.optimal)
        self.goal_sum += torch.bincount(skill.cpu(), weights=goal.float().cpu(), minlength=k)
        self.count += torch.bincount(skill.cpu(), minlength=k).float()
        if len(self._age) != len(skill):  # first step: one slot per environment
            self._age = torch.zeros(len(skill), dtype=torch.long)
            self._current = torch.zeros(len(skill), dtype=torch.long)
            self._seen_start = torch.zeros(len(skill), dtype=torch.bool)
        self._age += 1

    def update(self) -> None:
        """End of a rollout: eqs. 5-6, the weights and probabilities for the next one (over all
        ranks' environments in a distributed run)."""
        self._reduce_over_ranks()
        have = self.count > 0
        mean = torch.where(have, self.goal_sum / self.count.clamp_min(1), self.mean_goal)
        a = self.smoothing
        blend = torch.where(self.seen, (1 - a) * self.mean_goal + a * mean, mean)
        self.mean_goal = torch.where(have, blend, self.mean_goal)
        self.seen |= have
        ratio = (self.mean_goal / self.optimal).clamp(max=1.0)  # see the module docstring
        self.score = torch.where(self.seen, ratio, torch.zeros_like(self.optimal))
        self.weights = skill_weights(self.score, self.floor)
        self._update_lengths()
        share = self.weights
        if self.step_share and (self.half_length > 0).all():
            share = self.weights / self.half_length
        self.probs = share / share.sum()
        self.goal_sum.zero_()
        self.count.zero_()

    def _reduce_over_ranks(self) -> None:
        """Sum this rollout's per-skill sums over all ranks (one collective; none for one process)."""
        sums = all_reduce_sum(torch.stack((self.goal_sum, self.count, self._ended_sum, self._ended_count)))
        self.goal_sum, self.count, self._ended_sum, self._ended_count = (row.clone() for row in sums)

    def _update_lengths(self) -> None:
        """L_x = mean length of this rollout's ended halves, blended into the running estimate."""
        have = self._ended_count > 0
        length = self._ended_sum / self._ended_count.clamp_min(1)
        a = self.length_smoothing
        measured = self.half_length > 0
        blend = torch.where(measured, (1 - a) * self.half_length + a * length, length)
        self.half_length = torch.where(have, blend, self.half_length)
        self._ended_sum.zero_()
        self._ended_count.zero_()

    def sample(self, env_ids: torch.Tensor, previous: torch.Tensor | None, generator: torch.Generator) -> torch.Tensor:
        skills = torch.multinomial(self.probs, len(env_ids), replacement=True, generator=generator)
        ids = env_ids.cpu()
        if len(ids) and int(ids.max()) < len(self._age):  # environments it records (see record)
            self._end_halves(ids, skills)
        return skills.to(env_ids.device)

    def _end_halves(self, ids: torch.Tensor, skills: torch.Tensor) -> None:
        """New halves start in ``ids``: their previous halves end. Called inside the env's step,
        before that step is recorded; the step belongs to the ended half, so its length is the
        recorded steps + 1, and the new half's count starts at -1."""
        k = len(self.optimal)
        seen = self._seen_start[ids]
        ended = self._current[ids][seen]
        self._ended_sum += torch.bincount(ended, weights=(self._age[ids][seen] + 1).float(), minlength=k)
        self._ended_count += torch.bincount(ended, minlength=k).float()
        self._current[ids] = skills
        self._age[ids] = -1
        self._seen_start[ids] = True

    def state_dict(self) -> dict:
        keys = ("mean_goal", "seen", "score", "weights", "probs", "half_length")
        return {k: getattr(self, k).clone() for k in keys}

    def load_state_dict(self, data: dict) -> None:
        for k, v in data.items():
            # "steps_per_draw": the first step_share runs' name of L_x (steps over draws)
            setattr(self, "half_length" if k == "steps_per_draw" else k, v.clone())
