"""The style weight omega^I of eq. 3 over a run: constant (the paper), or raised once when the
skills are learned (``AmpConfig.w_style_raised``).

Why: with Table 2's 0.02 the style reward is ~0.5 % of what the policy is paid, and the quadruped
settles on a shuffle. With 0.2 from the start the biped never rears; with 0.2 after an hour of
0.02 every skill stays and the gait moves toward the clips (docs/experiments/style-weight.md). The raise
waits for each skill's ACSM score (eq. 6, this iteration's mean goal reward over its optimum) to
hold at or above its threshold for ``style_raise_patience`` iterations in a row, and is never
undone.
"""

from __future__ import annotations

import torch

from dataset_tools.files import InputError
from smsl_train.env.config import SKILLS
from smsl_train.trainer.config import AmpConfig


class StyleWeightSchedule:
    def __init__(self, cfg: AmpConfig, num_skills: int = len(SKILLS)):
        if len(cfg.style_raise_scores) != num_skills:
            raise InputError(f"style_raise_scores needs one entry per skill ({num_skills})")
        self.cfg = cfg
        self.thresholds = torch.tensor(cfg.style_raise_scores)
        self.streak = 0  # iterations in a row with every score at or above its threshold
        self.raised = False

    @property
    def weight(self) -> float:
        """omega^I in use: the raised weight once raised (while the config has one), else w_style."""
        if self.raised and self.cfg.w_style_raised is not None:
            return self.cfg.w_style_raised
        return self.cfg.w_style

    def update(self, score: torch.Tensor) -> float:
        """After an iteration's ACSM update: this iteration's per-skill scores (SKILLS order).
        Returns the weight for the next rollout."""
        if self.cfg.w_style_raised is not None and not self.raised:
            self.streak = self.streak + 1 if bool((score >= self.thresholds).all()) else 0
            self.raised = self.streak >= self.cfg.style_raise_patience
        return self.weight

    def state_dict(self) -> dict:
        return {"streak": self.streak, "raised": self.raised}

    def load_state_dict(self, data: dict) -> None:
        """A raised weight stays raised on resume; an unraised one follows this run's config."""
        self.streak = int(data["streak"])
        self.raised = bool(data["raised"])
