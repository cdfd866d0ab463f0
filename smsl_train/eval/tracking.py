"""Per-command rollouts: the policy's joint trajectories (for DTW) and its velocity tracking.

One command per expert clip: the clip's skill and the base speed its author gave it (clip
metadata ``quality.base_speed_mps``, written by ``smsl-dataset keyframes``; 0 m/s when absent),
clamped to the command range. For the biped the target velocity is -|c_v| (eq. 16) whatever
the sign. Each command's agents start from random frames of its skill's clips (as in training)
and hold the command for ``dtw_steps``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from smsl_train.env import BIPED, QUADRUPED, SKILLS, ExpertMotion, SkillEnv
from smsl_train.env.config import EnvConfig, ObservationNoise
from smsl_train.eval.config import EvalConfig, NoiseCondition
from smsl_train.eval.dtw import resample
from smsl_train.eval.rollout import PerEnvSkillSampler, Policy, run_rollout, velocity_target
from smsl_train.eval.survival import eval_env_config, tracking_line


@dataclass(frozen=True)
class ReferenceClip:
    name: str
    skill: int  # index into SKILLS
    q: np.ndarray  # (T, J) rad at the policy rate
    base_speed: float | None  # m/s, the clip's stated speed (None: not stated)


@dataclass(frozen=True)
class SkillCommand:
    name: str
    skill: int
    velocity: float  # c_v, m/s
    clip: int  # the reference clip it should reproduce


def load_references(paths: Sequence[str | Path], dt: float) -> list[ReferenceClip]:
    """The expert clips as DTW references (joint positions at the policy period dt)."""
    from dataset_tools import load_clip
    from smsl_train.trainer.runner import clip_skill

    out = []
    for p in paths:
        clip = load_clip(p)
        quality = (clip.meta or {}).get("quality") or {}
        speed = quality.get("base_speed_mps") if isinstance(quality, dict) else None
        out.append(ReferenceClip(Path(p).stem, SKILLS.index(clip_skill(clip.skill, p)),
                                 resample(clip.q, clip.fps, dt), None if speed is None else float(speed)))
    return out


def commands_for(references: Sequence[ReferenceClip], velocity_range: tuple[float, float]) -> list[SkillCommand]:
    lo, hi = velocity_range
    out = []
    for k, ref in enumerate(references):
        v = float(np.clip(ref.base_speed if ref.base_speed is not None else 0.0, lo, hi))
        out.append(SkillCommand(f"{SKILLS[ref.skill]} {v:+.2f} m/s ({ref.name})", ref.skill, v, k))
    return out


@dataclass
class CommandRollouts:
    condition: str
    commands: list[SkillCommand]
    agents: int
    window: int  # steps compared with the clips (the last `window` steps of the rollout)
    trajectories: list[list[np.ndarray]]  # per command: (window, J) of the agents alive through it
    survived: list[int]  # per command: agents alive at the end
    velocity_abs_error: list[float]  # per command: mean |v - target| over living steps after settling, m/s
    velocity_mean: list[float]  # per command: mean forward velocity, m/s
    velocity_target: list[float]  # per command: target forward velocity, m/s

    def to_json(self) -> dict:
        def f(v):
            return None if not np.isfinite(v) else round(float(v), 4)

        return {
            "condition": self.condition,
            "agents_per_command": self.agents,
            "window_steps": self.window,
            "commands": [{"name": c.name, "skill": SKILLS[c.skill], "c_v": c.velocity,
                          "survived": s, "velocity_target_mps": f(t), "velocity_mean_mps": f(m),
                          "velocity_abs_error_mps": f(e)}
                         for c, s, t, m, e in zip(self.commands, self.survived, self.velocity_target,
                                                  self.velocity_mean, self.velocity_abs_error, strict=True)],
        }


def window_length(references: Sequence[ReferenceClip], steps: int) -> int:
    """Steps compared: the rollout length or the shortest clip, whichever is shorter."""
    return min([steps, *(len(r.q) for r in references)])


def command_rollouts(policy: Policy, train_env: EnvConfig, motions: Sequence[ExpertMotion] | None,
                     commands: Sequence[SkillCommand], window: int, cfg: EvalConfig, condition: NoiseCondition,
                     progress: bool = True) -> CommandRollouts:
    m = cfg.dtw_agents
    skills = torch.tensor([c.skill for c in commands]).repeat_interleave(m)
    velocity = torch.tensor([c.velocity for c in commands], dtype=torch.float32).repeat_interleave(m)
    noise = ObservationNoise(joint_pos=condition.joint_pos, joint_vel=condition.joint_vel)
    env_cfg = eval_env_config(train_env, len(commands) * m, cfg.dtw_terrain, cfg.dtw_steps, cfg.dtw_steps + 1,
                              noise=noise, seed=cfg.seed)
    env = SkillEnv(env_cfg, expert=motions, skill_sampler=PerEnvSkillSampler(skills))
    env.reset()
    env.set_commands(skills, velocity)
    ro = run_rollout(env, policy, cfg.dtw_steps, record=range(env.num_envs),
                     progress=f"commands, {condition.name} ({len(commands)} x {m} agents)" if progress else None)
    trajs, survived, err, mean_v, target = [], [], [], [], []
    after = np.arange(cfg.dtw_steps) >= min(cfg.settle_steps, cfg.dtw_steps - 1)
    for k, c in enumerate(commands):
        rows = np.arange(k * m, (k + 1) * m)
        full = ro.alive[rows, -1] & (ro.death_step[rows] < 0)
        survived.append(int(full.sum()))
        trajs.append([ro.joint_pos[i, -window:].astype(np.float64) for i in rows[full]])
        mask = ro.alive[rows] & after[None]
        tgt = velocity_target(np.array([c.skill]), np.array([c.velocity]), BIPED)[0]
        v = ro.forward_velocity[rows][mask]
        target.append(float(tgt))
        mean_v.append(float(v.mean()) if v.size else float("nan"))
        err.append(float(np.abs(v - tgt).mean()) if v.size else float("nan"))
    return CommandRollouts(condition.name, list(commands), m, window, trajs, survived, err, mean_v, target)


@dataclass
class VelocitySweep:
    """One skill's velocity sweep: mean forward velocity at evenly spaced c_v, and its line."""

    skill: str
    rollouts: CommandRollouts

    def line(self) -> tuple[float, float]:
        """(gain, offset m/s) of the least-squares line through the commands' mean velocities."""
        target, mean = np.array(self.rollouts.velocity_target), np.array(self.rollouts.velocity_mean)
        alive = np.isfinite(mean)  # a command no agent lived through has no mean
        return tracking_line(target[alive], mean[alive])

    def to_json(self) -> dict:
        gain, offset = self.line()
        ro = self.rollouts
        return {"skill": self.skill, "agents_per_command": ro.agents, "c_v": [c.velocity for c in ro.commands],
                "velocity_target_mps": ro.velocity_target, "velocity_mean_mps": ro.velocity_mean,
                "survived": ro.survived, "gain": gain, "offset_mps": offset}


def sweep_commands(skill: int, count: int, velocity_range: tuple[float, float]) -> list[SkillCommand]:
    """``count`` commands of one skill with c_v evenly over the range, ends included."""
    return [SkillCommand(f"{SKILLS[skill]} {v:+.2f} m/s", skill, float(v), 0)
            for v in np.linspace(*velocity_range, count)]


def velocity_sweep(policy: Policy, train_env: EnvConfig, motions: Sequence[ExpertMotion] | None, cfg: EvalConfig,
                   progress: bool = True) -> list[VelocitySweep]:
    """Per skill (quadruped, then biped), ``cfg.velocity_sweep`` commands over the training range,
    one batch each, on the clean DTW runs' terrain and length."""
    out = []
    for skill in (QUADRUPED, BIPED):
        commands = sweep_commands(skill, cfg.velocity_sweep, train_env.commands.velocity_range)
        ro = command_rollouts(policy, train_env, motions, commands, 2, cfg, NoiseCondition("clean"), progress=progress)
        out.append(VelocitySweep(SKILLS[skill], ro))
    return out
