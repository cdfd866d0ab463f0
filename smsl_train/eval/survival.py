"""Survival over ordered skill pairs (paper section 5.1, Figure 5).

For every ordered pair (first, second) of skills, N agents start from the same state (same pose,
position and heading), are commanded ``first`` until the switch step and ``second`` after it; an
agent "dies" when its episode terminates (fall: contact, orientation, failed simulation). The
velocity command c_v of each agent is drawn uniformly from the training range at the start and
again at the switch (as in training): it is what makes the agents' runs differ. Time-outs before
the end (the rough patch's edge) are not deaths: they are counted apart ("censored").
All pairs run in one batch of pairs x N environments.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from smsl_train.env import BIPED, SKILLS, ExpertMotion, SkillEnv
from smsl_train.env.config import CommandConfig, EnvConfig, ObservationNoise
from smsl_train.env.terminations import TERMINAL_CAUSES
from smsl_train.eval.config import EvalConfig
from smsl_train.eval.gait import GaitStats, gait_statistics, upright_steps
from smsl_train.eval.rollout import (
    FixedStartSampler,
    PerEnvSkillSampler,
    Policy,
    Rollout,
    expert_start,
    run_rollout,
    standing_start,
    velocity_target,
)


@dataclass
class SurvivalResult:
    terrain: str
    skills: tuple[str, ...]
    pairs: list[tuple[int, int]]  # (first, second) skill indices, in batch order
    agents: int
    rate: np.ndarray  # (S, S): survival rate of pair (first=row, second=column)
    died_first_half: np.ndarray  # (S, S) int: deaths before the switch
    died_second_half: np.ndarray  # (S, S) int: deaths at or after the switch
    censored: np.ndarray  # (S, S) int: time-outs before the end (terrain edge)
    death_causes: np.ndarray  # (S, S, C) int: deaths per terminal rule (TERMINAL_CAUSES order)
    median_life_s: np.ndarray  # (S, S) float: median time from the start to death of those who died, NaN none
    # (S, S, 2) float: share of each half's steady living steps that are upright (EvalConfig's rule),
    # NaN where none; a biped half that survives on four feet shows here, not in the rate
    upright_share: np.ndarray
    # Steady-state velocity tracking of the survival runs, per commanded skill: steps of living
    # agents outside the settle window after the start and the switch.
    velocity_abs_error: dict[str, float]
    velocity_samples: dict[str, int]
    # Per agent and half: commanded c_v and mean forward velocity (the tracking scatter plot)
    half_command: np.ndarray  # (pairs x N, 2) m/s
    half_velocity: np.ndarray  # (pairs x N, 2) m/s, NaN where the agent was not alive long enough
    half_skill: np.ndarray  # (pairs x N, 2) int
    gait: dict[str, GaitStats]  # per commanded skill, over the same steady living steps
    rollout: Rollout

    def velocity_fit(self) -> dict[str, tuple[float, float, int]]:
        """Per commanded skill: (gain, offset m/s, halves) of the least-squares line through the
        agents' half means against their targets (velocity_target: c_v, or -|c_v| for the biped).
        The mean error mixes a policy that reaches part of every command with one that misses
        some; gain 1 and offset 0 is tracking, a gain of 0.6 reaches 60 % of every command."""
        target = velocity_target(self.half_skill, self.half_command, BIPED)
        out = {}
        for s, name in enumerate(self.skills):
            m = (self.half_skill == s) & np.isfinite(self.half_velocity)
            out[name] = (*tracking_line(target[m], self.half_velocity[m]), int(m.sum()))
        return out

    def to_json(self) -> dict:
        names = list(self.skills)
        return {
            "terrain": self.terrain,
            "agents_per_pair": self.agents,
            "rows_first_skill": names,
            "columns_second_skill": names,
            "rate": self.rate.round(4).tolist(),
            "died_first_half": self.died_first_half.tolist(),
            "died_second_half": self.died_second_half.tolist(),
            "censored": self.censored.tolist(),
            "death_causes": {c: self.death_causes[:, :, i].tolist() for i, c in enumerate(TERMINAL_CAUSES)},
            "median_life_s": [[None if np.isnan(v) else round(float(v), 3) for v in row] for row in self.median_life_s],
            "upright_share_first_second_half": [[[None if np.isnan(v) else round(float(v), 4) for v in pair]
                                                 for pair in row] for row in self.upright_share],
            "mean_rate": float(self.rate.mean()),
            "velocity_abs_error_mps": self.velocity_abs_error,
            "velocity_samples": self.velocity_samples,
            "velocity_fit": {k: {"gain": _finite(g, 4), "offset_mps": _finite(b, 4), "halves": n}
                             for k, (g, b, n) in self.velocity_fit().items()},
            "gait": {name: g.to_json() for name, g in self.gait.items()},
        }


def count_causes(death_cause: np.ndarray) -> np.ndarray:
    """(C,) int: how many of the given deaths each terminal rule ended (TERMINAL_CAUSES order)."""
    return np.bincount(death_cause, minlength=len(TERMINAL_CAUSES))


def describe_causes(counts: np.ndarray) -> str:
    """'contact 30, front_feet_down 2' (rules that ended none left out; '' if none died)."""
    return ", ".join(f"{c} {int(n)}" for c, n in zip(TERMINAL_CAUSES, counts, strict=True) if n)


def eval_env_config(train_env: EnvConfig, num_envs: int, terrain: str, steps: int, switch_step: int,
                    noise: ObservationNoise | None = None, seed: int = 0, same_start: bool = False) -> EnvConfig:
    """The training env's settings for an evaluation: num_envs, terrain, one episode of ``steps``
    with the switch at ``switch_step``, no STA or random resets (``same_start``: every reset from
    the state sampler, no random heading or spawn position), the given observation noise."""
    commands = CommandConfig(velocity_range=train_env.commands.velocity_range, episode_steps=steps,
                             switch_step=switch_step, resample_velocity_at_switch=True)
    resets = dataclasses.replace(train_env.resets, p_state_sampler=1.0 if same_start else 0.0, p_random=0.0)
    if same_start:
        resets = dataclasses.replace(resets, random_yaw=False, spawn_half_range=0.0)
    return dataclasses.replace(train_env, num_envs=num_envs, terrain=terrain, commands=commands, resets=resets,
                               noise=noise or ObservationNoise(), seed=seed)


def survival(policy: Policy, train_env: EnvConfig, motions: Sequence[ExpertMotion] | None, terrain: str,
             cfg: EvalConfig, record_per_pair: int = 0, progress: bool = True) -> SurvivalResult:
    """Run every ordered skill pair with ``cfg.agents`` agents on ``terrain``."""
    num_skills = len(SKILLS)
    pairs = [(a, b) for a in range(num_skills) for b in range(num_skills)]
    n = cfg.agents
    first = torch.tensor([a for a, _ in pairs]).repeat_interleave(n)
    second = torch.tensor([b for _, b in pairs]).repeat_interleave(n)
    env_cfg = eval_env_config(train_env, len(pairs) * n, terrain, cfg.steps, cfg.switch_step, seed=cfg.seed,
                              same_start=True)
    env = SkillEnv(env_cfg, expert=motions, skill_sampler=PerEnvSkillSampler(first, second))
    if cfg.start == "expert":
        starts = [expert_start(env, s) for s in range(num_skills)]
    else:
        starts = [standing_start(env.robot)] * num_skills
    env.set_state_sampler(FixedStartSampler(starts))
    env.reset()
    record = [k * n + i for k in range(len(pairs)) for i in range(min(record_per_pair, n))]
    ro = run_rollout(env, policy, cfg.steps, record=record,
                     progress=f"survival {terrain} ({len(pairs)} pairs x {n} agents)" if progress else None)
    rate = np.zeros((num_skills, num_skills))
    died1 = np.zeros((num_skills, num_skills), dtype=np.int64)
    died2 = np.zeros_like(died1)
    cens = np.zeros_like(died1)
    causes = np.zeros((num_skills, num_skills, len(TERMINAL_CAUSES)), dtype=np.int64)
    life = np.full((num_skills, num_skills), np.nan)
    upright_share = np.full((num_skills, num_skills, 2), np.nan)
    upright = upright_steps(ro, cfg.upright_min_pitch, cfg.upright_min_front_feet)
    steady = steady_mask(cfg.steps, cfg.switch_step, cfg.settle_steps)
    halves = [steady & (np.arange(cfg.steps) < cfg.switch_step), steady & (np.arange(cfg.steps) >= cfg.switch_step)]
    for k, (a, b) in enumerate(pairs):
        rows = slice(k * n, (k + 1) * n)
        d = ro.death_step[rows]
        rate[a, b] = float((d < 0).mean())
        died1[a, b] = int(((d >= 0) & (d < cfg.switch_step)).sum())
        died2[a, b] = int((d >= cfg.switch_step).sum())
        cens[a, b] = int((ro.censor_step[rows] >= 0).sum())
        causes[a, b] = count_causes(ro.death_cause[rows][d >= 0])
        if (d >= 0).any():
            life[a, b] = float(np.median(d[d >= 0] + 1)) * env.dt
        for h, in_half in enumerate(halves):
            counted = ro.alive[rows] & in_half[None]
            if counted.any():
                upright_share[a, b, h] = float(upright[rows][counted].mean())
    err, count = steady_velocity_error(ro, cfg)
    hc, hv, hs = half_means(ro, cfg)
    rewards = env.cfg.rewards
    gait = gait_statistics(ro, steady,
                           [rewards.biped_gaits if s == BIPED else rewards.quad_gaits for s in range(num_skills)],
                           SKILLS, env.dt, cfg.upright_min_pitch, cfg.upright_min_front_feet)
    return SurvivalResult(terrain, SKILLS, pairs, n, rate, died1, died2, cens, causes, life, upright_share, err, count,
                          hc, hv, hs, gait, ro)


def steady_mask(steps: int, switch_step: int, settle: int) -> np.ndarray:
    """(steps,) bool: steps outside the first ``settle`` after the start and after the switch."""
    t = np.arange(steps)
    return ~((t < settle) | ((t >= switch_step) & (t < switch_step + settle)))


def steady_velocity_error(ro: Rollout, cfg: EvalConfig) -> tuple[dict[str, float], dict[str, int]]:
    """Mean |v - target| per commanded skill over living agents' steady steps."""
    mask = ro.alive & steady_mask(ro.alive.shape[1], cfg.switch_step, cfg.settle_steps)[None]
    err = np.abs(ro.forward_velocity - velocity_target(ro.skill, ro.velocity_command, BIPED))
    out, counts = {}, {}
    for s, name in enumerate(SKILLS):
        m = mask & (ro.skill == s)
        counts[name] = int(m.sum())
        out[name] = float(err[m].mean()) if m.any() else float("nan")
    return out, counts


def tracking_line(target: np.ndarray, velocity: np.ndarray) -> tuple[float, float]:
    """(gain, offset) of the least-squares line velocity = gain x target + offset; NaN for both
    where the targets do not spread (fewer than two distinct values)."""
    target, velocity = np.asarray(target, np.float64), np.asarray(velocity, np.float64)
    if target.size < 2 or np.ptp(target) < 1e-9:
        return float("nan"), float("nan")
    gain, offset = np.polyfit(target, velocity, 1)
    return float(gain), float(offset)


def _finite(v: float, digits: int) -> float | None:
    return round(float(v), digits) if np.isfinite(v) else None


def half_means(ro: Rollout, cfg: EvalConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per agent and half: c_v, mean forward velocity over its steady living steps (NaN if none), skill."""
    steps = ro.alive.shape[1]
    steady = steady_mask(steps, cfg.switch_step, cfg.settle_steps)
    n = ro.alive.shape[0]
    cmd, vel, skill = np.zeros((n, 2)), np.full((n, 2), np.nan), np.zeros((n, 2), dtype=np.int64)
    for h, (lo, hi) in enumerate(((0, cfg.switch_step), (cfg.switch_step, steps))):
        m = ro.alive[:, lo:hi] & steady[None, lo:hi]
        cmd[:, h] = ro.velocity_command[:, lo]
        skill[:, h] = ro.skill[:, lo]
        k = m.sum(1)
        s = np.where(m, ro.forward_velocity[:, lo:hi], 0.0).sum(1)
        vel[k > 0, h] = s[k > 0] / k[k > 0]
    return cmd, vel, skill
