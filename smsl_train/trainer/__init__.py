"""The SMSL trainer: AMP (joint-position discriminator), STA and ACSM on rsl-rl PPO.

Modules: config (typed settings and presets), discriminator (eqs. 1-2), replay (policy
transition ring), expert_data (expert transitions at the policy rate), sta (eqs. 7-8, B_STA),
acsm (eqs. 5-6), amp_ppo (the PPO subclass), runner (build/train/resume), export, play.
"""

from smsl_train.trainer.config import PRESETS, SIZES, TrainConfig, preset

__all__ = ["PRESETS", "SIZES", "TrainConfig", "preset"]
