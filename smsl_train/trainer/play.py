"""Run a trained policy under a command schedule and record it to MP4 (``smsl-train play``).

A schedule is a list of segments ``skill:c_v:seconds``, e.g. "quadruped:0.3:4,biped:0.2:4,
quadruped:-0.3:4" (trot forward, rear up and walk, come down and trot backward). Every
environment gets the same commands; an environment that falls is reset by the env as in training.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import torch

from dataset_tools.files import InputError
from smsl_train.env import SKILLS, FixedSkillSampler, SkillEnv
from smsl_train.env.config import CommandConfig, EnvConfig
from smsl_train.env.render import record


@dataclass(frozen=True)
class Segment:
    skill: int  # index into SKILLS
    velocity: float  # c_v, m/s
    seconds: float


def parse_schedule(text: str) -> list[Segment]:
    segments = []
    for part in text.split(","):
        fields = part.strip().split(":")
        if len(fields) != 3:
            raise InputError(f"schedule segment '{part}' is not skill:velocity:seconds")
        name, v, s = fields
        if name not in SKILLS:
            raise InputError(f"schedule segment '{part}': unknown skill '{name}' (known: {', '.join(SKILLS)})")
        try:
            velocity, seconds = float(v), float(s)
        except ValueError:
            raise InputError(f"schedule segment '{part}': velocity and seconds must be numbers") from None
        if seconds <= 0:
            raise InputError(f"schedule segment '{part}': seconds must be positive")
        segments.append(Segment(SKILLS.index(name), velocity, seconds))
    if not segments:
        raise InputError("empty schedule")
    return segments


def play_env_config(train_env: EnvConfig, num_envs: int, schedule: Sequence[Segment], dt: float) -> EnvConfig:
    """The training env's settings with num_envs, and one episode longer than the schedule (the
    schedule, not the env, switches the commands)."""
    steps = sum(max(1, round(s.seconds / dt)) for s in schedule)
    commands = CommandConfig(episode_steps=steps + 10, switch_step=steps + 5)
    return replace(train_env, num_envs=num_envs, commands=commands,
                   resets=replace(train_env.resets, p_state_sampler=0.0))


def command_steps(schedule: Sequence[Segment], dt: float) -> list[Segment]:
    """The segment in force at each policy step."""
    out = []
    for seg in schedule:
        out += [seg] * max(1, round(seg.seconds / dt))
    return out


def play(actor, env: SkillEnv, schedule: Sequence[Segment], out: str | Path, env_ids: Sequence[int] = (0,),
         width: int = 480, height: int = 360, progress: bool = True, every: int = 1) -> Path:
    """Record the actor (rsl-rl MLPModel) following the schedule (every ``every``-th frame); returns
    the video's path (.mp4 or .gif)."""
    per_step = command_steps(schedule, env.dt)
    env.set_skill_sampler(FixedSkillSampler(per_step[0].skill))
    step = [0]

    def policy(obs):
        # every step: environments the env has reset drew their own command
        seg = per_step[min(step[0], len(per_step) - 1)]
        step[0] += 1
        return actor(env.set_commands(seg.skill, seg.velocity))

    env.reset()
    with torch.inference_mode():
        return record(env, policy, len(per_step), out, env_ids=env_ids, width=width, height=height,
                      progress=progress, every=every)
