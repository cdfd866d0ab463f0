"""The Solo8 training environment: MuJoCo batched CPU physics behind rsl-rl's VecEnv.

    from smsl_train.env import SkillEnv, EnvConfig
    env = SkillEnv(EnvConfig(num_envs=1024, terrain="rough"))

Modules: config (typed settings, paper defaults), backend (physics interface + mujoco.batch),
state (derived quantities), commands, rewards (eqs. 9-18), observations, terminations,
resets (expert / state sampler / random), vec_env (the VecEnv), render (MP4).
"""

from dataset_tools.lazy_import import lazy_exports

# Names -> the submodule that defines them, imported on first use (PEP 562) so that reading the
# config (smsl_train.env.config: the CLIs' --help, presets) does not import torch and MuJoCo.
_EXPORTS = {
    "FixedSkillSampler": "commands",
    "SkillSampler": "commands",
    "UniformSkillSampler": "commands",
    "BIPED": "config",
    "QUADRUPED": "config",
    "SKILLS": "config",
    "EnvConfig": "config",
    "ExpertMotion": "resets",
    "ExpertResetSource": "resets",
    "ResetStates": "resets",
    "StateSampler": "resets",
    "SkillEnv": "vec_env",
}


__getattr__, __dir__ = lazy_exports(globals(), _EXPORTS)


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
