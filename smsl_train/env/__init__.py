"""The Solo8 training environment: MuJoCo batched CPU physics behind rsl-rl's VecEnv.

    from smsl_train.env import SkillEnv, EnvConfig
    env = SkillEnv(EnvConfig(num_envs=1024, terrain="rough"))

Modules: config (typed settings, paper defaults), backend (physics interface + mujoco.batch),
state (derived quantities), commands, rewards (eqs. 9-18), observations, terminations,
resets (expert / state sampler / random), vec_env (the VecEnv), render (MP4).
"""

from smsl_train.env.commands import FixedSkillSampler, SkillSampler, UniformSkillSampler
from smsl_train.env.config import BIPED, QUADRUPED, SKILLS, EnvConfig
from smsl_train.env.resets import ExpertMotion, ExpertResetSource, ResetStates, StateSampler
from smsl_train.env.vec_env import SkillEnv

__all__ = [
    "BIPED",
    "QUADRUPED",
    "SKILLS",
    "EnvConfig",
    "ExpertMotion",
    "ExpertResetSource",
    "FixedSkillSampler",
    "ResetStates",
    "SkillEnv",
    "SkillSampler",
    "StateSampler",
    "UniformSkillSampler",
]
