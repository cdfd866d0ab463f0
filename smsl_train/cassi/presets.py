"""The Cassi preset family: ``cassi``, ``cassi-pos`` and ``cassi-sta``, in the ``cpu`` and
``paper`` sizes, on the SMSL env (``CassiEnv``) and runner.

Sources as in config.py: [C] the released Cassi code, [S] the SMSL paper's section 5.1.
"""

from __future__ import annotations

import dataclasses

from smsl_train.cassi.config import CASSI_PRESETS, CassiConfig
from smsl_train.env.config import (
    CommandConfig,
    EnvConfig,
    GoalRewardConfig,
    ResetConfig,
    TerminationConfig,
)
from smsl_train.trainer.config import CPU_ITERATIONS, AcsmConfig, AmpConfig, PpoConfig, StaConfig, TrainConfig

__all__ = ["CASSI_PRESETS", "cassi_env", "cassi_preset"]


def cassi_env(num_envs: int) -> EnvConfig:
    """The SMSL Solo8 env set up as Cassi's task."""
    return EnvConfig(
        num_envs=num_envs,
        # [C cfg]: the policy sees the base angular velocity (omega x 0.25). Its base linear
        # velocity is left out as the SMSL env's O leaves it out (section 3: not measurable).
        policy_base_ang_vel=True,
        commands=CommandConfig(
            velocity_range=(0.0, 1.0),  # v*_x ~ U[0, 1] m/s [C cfg] (deadzone in CassiConfig)
            episode_steps=1000,  # 20 s episodes at 50 Hz [C cfg]
            switch_step=10**9,  # no mid-episode switch of the env's skill: z is held through the episode [C env]
        ),
        rewards=GoalRewardConfig(
            # The task reward is v_x tracking only (weight 1 [C cfg]) x the 0.02 reward scale
            # [C base]. The SMSL quadruped's trot-pattern and foot-lift terms are off: they would
            # pay one gait of the six. Not here from [C cfg]: feet air time 0.5, torque, stand-still,
            # |omega_x|, |v_y|, |omega_z|, joint acceleration and action-rate penalties (the SMSL
            # env has no such terms; the discriminators carry the style). The SMSL env's tracking
            # kernel exp(-|e| / 0.25) stands for [C]'s exp(-e^2 / 0.25).
            w_goal=0.02,
            w_quad_gait=0.0,
            w_foot_lift=0.0,
            w_velocity=1.0,
        ),
        # Termination on base or upper-leg contact [C cfg] (the SMSL env also ends on the shins).
        terminations=TerminationConfig(terminating_links=(("base", "upper_legs"), ("base", "upper_legs"))),
        # 85 % from a reference frame, 15 % from the perturbed default pose [C, S].
        resets=ResetConfig(p_state_sampler=0.0, p_random=0.15),
    )


def cassi_preset(name: str, size: str = "cpu", **changes) -> TrainConfig:
    """``cassi`` (full features, expert resets with velocities), ``cassi-pos`` (joint positions and
    base orientation, resets without velocities) and ``cassi-sta`` (cassi-pos with STA)."""
    if name not in CASSI_PRESETS:
        raise ValueError(f"unknown Cassi preset '{name}' (known: {', '.join(CASSI_PRESETS)})")
    if size not in ("cpu", "paper"):
        raise ValueError(f"unknown preset size '{size}' (known: cpu, paper)")
    pos = name != "cassi"
    if size == "paper":
        env = cassi_env(4096)  # 4096 envs [C cfg]
        # PPO: 5 epochs x 4 mini-batches, lr 1e-3 adaptive (KL 0.01), entropy 0.01, 128-128-128 ELU [C cfg]
        ppo = PpoConfig()
        # D: 512-256 ReLU [C D], 80 mini-batches of ~1,229 pairs per iteration [C alg], lr 1e-4 (SGD, CassiConfig)
        amp = AmpConfig(hidden_dims=(512, 256), num_mini_batches=80, mini_batch_size=1229, replay_size=100_000)
        cassi = CassiConfig()
        sta = StaConfig(capacity=200_000, max_insert_per_iteration=20_000)
        iterations, time_limit = 5000, None  # [C cfg]
    else:
        # 2 cores: the SMSL cpu size's 1,024 environments, ReLU networks and a lighter update
        # (its reasons in trainer/config.py); the classifier and discriminator take 8 and 4
        # mini-batches per iteration instead of 80, and each skill buffer keeps 20,000 windows
        # (6 x 20,000 x 208 floats = 100 MB).
        env = cassi_env(1024)
        ppo = PpoConfig(num_learning_epochs=4, num_mini_batches=2, activation="relu")
        amp = AmpConfig(hidden_dims=(256, 128), num_mini_batches=4, mini_batch_size=2048, replay_size=50_000)
        cassi = CassiConfig(classifier_mini_batches=8, classifier_batch_size=1200, buffer_size_per_skill=20_000)
        sta = StaConfig()
        # The SMSL cpu size's iteration count (about 1 hour of the smsl preset on 2 cores); Cassi's
        # iterations cost more (the classifier ensemble). No time limit: a command and a seed
        # give the same policy on any machine, as for every preset.
        iterations, time_limit = CPU_ITERATIONS, None
    # Imitation weight 1 x the 0.02 reward scale [C cfg, base]; the SMSL style-weight raise is off.
    amp = dataclasses.replace(amp, w_style=0.02, w_style_raised=None)
    cassi = dataclasses.replace(cassi, enabled=True, features="pos" if pos else "full", expert_velocities=not pos)
    if name == "cassi-sta":
        # [S] Figure 5c: "the STA method is introduced with a sampling probability set to 15 %"; the
        # 15 % random starts are kept ([S]: "the STA method in the with random initialization"):
        # 70 % clips, 15 % STA, 15 % random (while the buffer is empty its share goes to the clips).
        env = dataclasses.replace(env, resets=ResetConfig(p_state_sampler=0.15, p_random=0.15))
    else:
        sta = dataclasses.replace(sta, enabled=False)
    acsm = AcsmConfig(enabled=False)  # one env skill: nothing to balance (z is uniform [C env])
    cfg = TrainConfig(name=name, env=env, ppo=ppo, amp=amp, sta=sta, acsm=acsm, cassi=cassi,
                      max_iterations=iterations, time_limit_min=time_limit)
    return dataclasses.replace(cfg, **changes)
