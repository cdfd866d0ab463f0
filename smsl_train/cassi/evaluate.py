"""Evaluation of a Cassi policy (the SMSL paper's section 5.1): survival over ordered skill pairs
(Figure 5), the command-skill correspondence by DTW (Figure 6) and DTW to the expert under
observation noise (Tables 3-4). The "commands" are the K values of z; the "skills" are the
labelled clips (labels used here only, never in training).

- Survival: for every ordered pair (z1, z2), ``agents`` agents start from the same state (the
  default pose, level, at rest, at the terrain's centre, heading +x); z = z1 until the switch step,
  z2 after; a termination before the last step is a death. Velocity commands as in training.
- Correspondence: per z, ``dtw_agents`` agents on flat ground, z held; each agent's joint
  trajectory after ``settle_steps`` against each clip's (at the policy rate): mean DTW (C, K).
- Noise: per clip, the z whose trajectories are nearest to it (its column's best command in the
  clean correspondence), run again under each noise condition; mean DTW to that clip.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from smsl_train.cassi.config import CassiEvalConfig
from smsl_train.cassi.env import CassiEnv
from smsl_train.env.config import ObservationNoise, ResetConfig
from smsl_train.env.resets import ExpertMotion
from smsl_train.eval.config import NoiseCondition
from smsl_train.eval.dtw import Correspondence, correspondence, dtw_distance, resample
from smsl_train.eval.rollout import FixedStartSampler, standing_start

Policy = Callable[[object], torch.Tensor]


@dataclass
class CassiEvalResult:
    commands: list[str]  # "z=0" ...
    clips: list[str]  # clip labels
    survival: dict[str, np.ndarray]  # terrain -> (K, K) rate, row = first z, column = second
    correspondence: Correspondence
    noise_dtw: dict[str, list[float]]  # condition -> per clip mean DTW of its nearest z under that noise
    noise_command: list[int]  # per clip, the z used for its noise rows

    def to_json(self) -> dict:
        def clean(m):
            return [[None if not np.isfinite(v) else round(float(v), 4) for v in row] for row in np.atleast_2d(m)]

        return {
            "commands": self.commands,
            "clips": self.clips,
            "survival": {t: clean(m) for t, m in self.survival.items()},
            "correspondence": self.correspondence.to_json(),
            "noise_dtw": {k: [None if not np.isfinite(v) else round(float(v), 4) for v in row]
                          for k, row in self.noise_dtw.items()},
            "noise_command": [self.commands[k] if k >= 0 else None for k in self.noise_command],
        }


def _eval_env(train_env, cassi, motions, num_envs: int, terrain: str, steps: int, noise: ObservationNoise,
              seed: int) -> CassiEnv:
    env_cfg = dataclasses.replace(
        train_env, num_envs=num_envs, terrain=terrain, seed=seed, noise=noise,
        commands=dataclasses.replace(train_env.commands, episode_steps=steps),
        resets=ResetConfig(p_state_sampler=1.0, p_random=0.0, random_yaw=False, spawn_half_range=0.0),
    )
    cassi = dataclasses.replace(cassi, eval_switch_step=min(cassi.eval_switch_step, steps - 1))
    env = CassiEnv(env_cfg, cassi, expert=motions)
    env.set_state_sampler(FixedStartSampler([standing_start(env.robot)] * 2))
    return env


def _run(env: CassiEnv, policy: Policy, steps: int, record_from: int | None = None):
    """Roll ``steps`` steps from a fresh reset; returns died (N,) bool and, when ``record_from`` is
    given, the joint positions (steps - record_from, N, J) and the alive mask over them."""
    obs = env.reset()
    alive = torch.ones(env.num_envs, dtype=torch.bool)
    died = torch.zeros(env.num_envs, dtype=torch.bool)
    q, live = [], []
    with torch.inference_mode():
        for t in range(steps):
            obs, _, dones, extras = env.step(policy(obs))
            if record_from is not None and t >= record_from:
                q.append(env.robot_state().joint_pos.clone())
                live.append(alive & ~dones.bool())
            ended = dones.bool() & alive
            died |= ended & ~extras["time_outs"].bool()
            alive &= ~dones.bool()
    if record_from is None:
        return died, None, None
    return died, torch.stack(q).numpy(), torch.stack(live).numpy()


def survival_matrix(policy: Policy, train_cfg, motions, terrain: str, cfg: CassiEvalConfig) -> np.ndarray:
    k = train_cfg.cassi.num_skills
    pairs = [(a, b) for a in range(k) for b in range(k)]
    n = cfg.agents
    env = _eval_env(train_cfg.env, dataclasses.replace(train_cfg.cassi, eval_switch_step=cfg.switch_step), motions,
                    n * len(pairs), terrain, cfg.steps, ObservationNoise(), cfg.seed)
    first = torch.tensor([a for a, _ in pairs]).repeat_interleave(n)
    second = torch.tensor([b for _, b in pairs]).repeat_interleave(n)
    env.set_latent_schedule(first, second)
    died, _, _ = _run(env, policy, cfg.steps)
    rate = 1.0 - died.float().view(len(pairs), n).mean(1)
    return rate.view(k, k).numpy()


def _trajectories(policy, train_cfg, motions, latents: Sequence[int], cfg: CassiEvalConfig,
                  noise: NoiseCondition) -> list[list[np.ndarray]]:
    """Per z in ``latents``: the joint trajectories (T, J) of its agents that lived through."""
    n = cfg.dtw_agents
    steps = cfg.settle_steps + cfg.dtw_steps
    env = _eval_env(train_cfg.env, train_cfg.cassi, motions, n * len(latents), "flat", steps + 1,
                    ObservationNoise(joint_pos=noise.joint_pos, joint_vel=noise.joint_vel), cfg.seed)
    z = torch.tensor(list(latents)).repeat_interleave(n)
    env.set_latent_schedule(z, z)
    _, q, live = _run(env, policy, steps, record_from=cfg.settle_steps)
    out = []
    for i in range(len(latents)):
        rows = range(i * n, (i + 1) * n)
        out.append([q[:, r] for r in rows if live[:, r].all()])
    return out


def evaluate_cassi(policy: Policy, train_cfg, motions: Sequence[ExpertMotion], labels: Sequence[str],
                   cfg: CassiEvalConfig | None = None) -> CassiEvalResult:
    """All three measures for one policy; ``motions``/``labels``: the clips and their skill names."""
    cfg = cfg or CassiEvalConfig()
    k = train_cfg.cassi.num_skills
    commands = [f"z={i}" for i in range(k)]
    dt = 1.0 / 50.0
    references = [resample(np.asarray(m.q), m.fps, dt) for m in motions]
    survival = {t: survival_matrix(policy, train_cfg, motions, t, cfg) for t in cfg.terrains}
    clean = next((c for c in cfg.noise if c.joint_pos == 0 and c.joint_vel == 0), NoiseCondition("clean"))
    trajs = _trajectories(policy, train_cfg, motions, range(k), cfg, clean)
    corr = correspondence(trajs, references, commands, list(labels))
    nearest = corr.best_command
    noise_dtw: dict[str, list[float]] = {}
    for cond in cfg.noise:
        if cond is clean:
            rows = [[dtw_distance(t, references[c]) for t in trajs[z]] if z >= 0 else [] for c, z in enumerate(nearest)]
        else:
            used = sorted({z for z in nearest if z >= 0})
            got = dict(zip(used, _trajectories(policy, train_cfg, motions, used, cfg, cond), strict=True))
            rows = [[dtw_distance(t, references[c]) for t in got[z]] if z >= 0 else [] for c, z in enumerate(nearest)]
        noise_dtw[cond.name] = [float(np.mean(r)) if r else float("nan") for r in rows]
    return CassiEvalResult(commands, list(labels), survival, corr, noise_dtw, nearest)
