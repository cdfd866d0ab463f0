"""Settings of the Cassi baseline, each with its source.

Sources (shared notes CASSI.md): [C] martius-lab/cassi@a762cf5, the released code (cfg
``solo8_config.py``, alg ``cassi.py``, Q ``discriminator_ensemble.py``, ML ``motion_loader.py``);
[S] the SMSL paper, section 5.1. Where we differ from [C], the field says why.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from dataset_tools.files import InputError
from smsl_train.eval.config import PAPER_NOISE, NoiseCondition

FEATURE_SETS = ("full", "pos")
CASSI_PRESETS = ("cassi", "cassi-pos", "cassi-sta")  # smsl_train/cassi/presets.py


@dataclass(frozen=True)
class CassiConfig:
    enabled: bool = False  # True in the cassi presets (trainer.config.TrainConfig.cassi)
    num_skills: int = 6  # K: z ~ Uniform{0..5}, one-hot in the observation [C env]; = the six gaits [S]
    # phi: "full" = Cassi's 26 features (v_base, omega, gravity, height, q, qdot) [C ML]; "pos" =
    # joint positions and the base orientation quaternion, what [S] keeps for Cassi (pos)/(STA).
    features: str = "full"
    # Expert resets carry velocities (q-dot, base twist) derived from the clips: yes for the full
    # dataset [C: 85 % from a reference frame with q, q-dot, base pose and twist]; no for the pos
    # variants, whose dataset has no velocities [S] (what STA's stored states supply).
    expert_velocities: bool = True
    # Skill classifier ensemble q_m(z | W) [C Q]
    window: int = 8  # frames of phi per window W [C Q]
    ensemble_size: int = 5  # M [C Q]
    classifier_hidden_dims: tuple[int, ...] = (256, 256)  # BatchNorm -> 256-256 ReLU -> K logits [C Q]
    classifier_learning_rate: float = 1e-4  # Adam [C alg]
    classifier_weight_decay: float = 5e-4  # [C alg]
    buffer_size_per_skill: int = 100_000  # windows kept per skill, for class-balanced batches [C alg]
    classifier_mini_batches: int = 80  # per iteration [C alg]
    # Windows per mini-batch (split evenly over the K skills): [C] takes the rollout's 4096 x 24
    # transitions in 80 mini-batches, ~1,229 each.
    classifier_batch_size: int = 1229
    # Reward r = reward_scale x (w_I r^I + w_S r^S + w_D r^D + w_v r^v), clipped at >= 0 [C cfg, base].
    # w_I and w_v live in AmpConfig.w_style / GoalRewardConfig.w_goal (already times 0.02).
    reward_scale: float = 0.02  # [C base: the reward scales are multiplied by dt = 0.02]
    w_skill: float = 1.0  # r^S, DIAYN-like skill reward [C cfg]
    w_disdain: float = 10.0  # r^D, the DISDAIN ensemble-disagreement bonus [C cfg]
    clip_total_at_zero: bool = True  # [C base: only_positive_rewards]
    # Imitation discriminator optimiser: SGD lr 1e-4, momentum 0.5, weight decay 1e-4 [C alg]
    # ("adamw" uses the SMSL trainer's AmpConfig optimiser instead).
    discriminator_optimizer: str = "sgd"
    discriminator_momentum: float = 0.5  # [C alg]
    discriminator_weight_decay: float = 1e-4  # [C alg]
    # Velocity command v*_x ~ U[0, 1] m/s (EnvConfig.commands.velocity_range), values below 0.2
    # set to 0, redrawn every 5 s [C cfg].
    velocity_deadzone: float = 0.2
    velocity_resample_s: float = 5.0
    # Evaluation (survival over skill pairs [S]): z switches at this step of the 1,000.
    eval_switch_step: int = 500

    def __post_init__(self):
        if self.features not in FEATURE_SETS:
            raise InputError(f"cassi.features must be one of {FEATURE_SETS}, got {self.features!r}")
        if self.num_skills < 2 or self.window < 1 or self.ensemble_size < 1:
            raise InputError("cassi: num_skills >= 2, window >= 1 and ensemble_size >= 1 are required")
        if self.discriminator_optimizer not in ("sgd", "adamw"):
            raise InputError(f"cassi.discriminator_optimizer must be 'sgd' or 'adamw', got {self.discriminator_optimizer!r}")


@dataclass(frozen=True)
class CassiEvalConfig:
    """The section 5.1 evaluation of a Cassi policy (smsl_train/cassi/evaluate.py)."""

    agents: int = 500  # per ordered pair of z [S]
    steps: int = 1000  # [S]
    switch_step: int = 500  # [S]
    terrains: tuple[str, ...] = ("rough", "flat")  # rough: our stand-in for Isaac Gym's trimesh
    dtw_agents: int = 16
    dtw_steps: int = 500  # "recording 500 timesteps for each skill" [S]
    settle_steps: int = 50  # 1 s after the start left out of the DTW trajectories
    noise: tuple[NoiseCondition, ...] = field(default_factory=lambda: PAPER_NOISE)
    seed: int = 0


@dataclass(frozen=True)
class StaExperimentConfig:
    """``smsl-train experiment sta`` (smsl_train/cassi/experiment.py)."""

    presets: tuple[str, ...] = CASSI_PRESETS
    seeds: tuple[int, ...] = (0,)
    iterations: int = 200  # per run
    num_envs: int | None = None  # None: the preset size's
    size: str = "cpu"
    time_limit_min: float | None = None  # None: the preset's
    eval: CassiEvalConfig = field(default_factory=lambda: CassiEvalConfig(agents=50, dtw_agents=8))
