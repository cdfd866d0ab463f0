"""Batched evaluation rollouts: every agent's life (until its first episode ends) recorded per step.

A policy is any ``policy(obs: TensorDict) -> actions (N, 8)``: a trained actor (deterministic mean
action) or a scripted one (tests). The env resets an agent whose episode ends; from then on the
agent is out of the evaluation (its later episodes are not recorded).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from smsl_train.env import SkillEnv
from smsl_train.env.resets import ResetStates

Policy = Callable[[object], torch.Tensor]


class PerEnvSkillSampler:
    """SkillSampler with a fixed skill per environment in each half: ``first[i]`` at the episode
    start and ``second[i]`` at the switch (the ordered skill pairs of the survival test)."""

    def __init__(self, first: Sequence[int] | torch.Tensor, second: Sequence[int] | torch.Tensor | None = None):
        self.first = torch.as_tensor(first, dtype=torch.long)
        self.second = self.first.clone() if second is None else torch.as_tensor(second, dtype=torch.long)
        if self.first.shape != self.second.shape:
            raise ValueError("first and second skills need one entry per environment")

    def sample(self, env_ids: torch.Tensor, previous: torch.Tensor | None, generator: torch.Generator) -> torch.Tensor:
        table = self.first if previous is None else self.second
        return table[env_ids.cpu()].to(env_ids.device)


class FixedStartSampler:
    """StateSampler (the env's STA hook, used here with p = 1) that starts every environment of a
    skill from one state: ``starts[skill]`` (a ResetStates of one row)."""

    def __init__(self, starts: Sequence[ResetStates]):
        self.starts = list(starts)

    def sample(self, n: int, skills: torch.Tensor, generator: torch.Generator) -> ResetStates:
        skills = skills.cpu()
        return ResetStates.merge(
            n,
            [
                (rows, _repeat(self.starts[s], len(rows)))
                for s in range(len(self.starts))
                if len(rows := torch.nonzero(skills == s).flatten())
            ],
        )


def _repeat(state: ResetStates, n: int) -> ResetStates:
    return ResetStates(*(t.expand(n, *t.shape[1:]).clone() for t in
                         (state.joint_pos, state.base_quat, state.joint_vel, state.base_lin_vel, state.base_ang_vel)))


def standing_start(robot) -> ResetStates:
    """The default pose, level base, at rest (one row)."""
    q = torch.as_tensor(robot.default_pose, dtype=torch.float32)[None]
    quat = torch.tensor([[1.0, 0.0, 0.0, 0.0]])
    n = q.shape[1]
    return ResetStates(q, quat, torch.zeros(1, n), torch.zeros(1, 3), torch.zeros(1, 3))


def expert_start(env: SkillEnv, skill: int) -> ResetStates:
    """Frame 0 of the first clip of ``skill`` among the env's expert clips (one row)."""
    src = env.resets.expert
    if src is None:
        raise ValueError("an expert start needs expert clips")
    pool = src.frames_of_skill[skill]
    if len(pool) == 0:
        raise ValueError(f"no expert clip of skill index {skill}")
    f = pool[:1]
    return ResetStates(src.joint_pos[f], src.base_quat[f], src.joint_vel[f], src.base_lin_vel[f], src.base_ang_vel[f])


@dataclass
class Rollout:
    """What happened to N agents over T steps (step t = the t-th env.step, 0-based)."""

    death_step: np.ndarray  # (N,) int: step whose state ended the agent's episode by a termination, -1 never
    death_cause: np.ndarray  # (N,) int: index into env.terminations.TERMINAL_CAUSES of that end, -1 never
    censor_step: np.ndarray  # (N,) int: step of a time-out before the last step (terrain edge), -1 never
    alive: np.ndarray  # (N, T) bool: the agent's first episode is still running at step t (state reached)
    skill: np.ndarray  # (N, T) int8: commanded skill of step t
    velocity_command: np.ndarray  # (N, T) float32 m/s: c_v of step t
    forward_velocity: np.ndarray  # (N, T) float32 m/s: base velocity along the heading after step t
    foot_contact: np.ndarray  # (N, T, 4) bool: feet [FL, FR, HL, HR] touching the ground after step t
    foot_height: np.ndarray  # (N, T, 4) float32 m: foot sphere bottoms above the ground after step t
    pitch: np.ndarray  # (N, T) float32 rad: nose-up pitch after step t (0 level, pi/2 upright)
    joint_pos: np.ndarray | None  # (R, T, J) float32 rad of the recorded agents after step t, NaN once out
    recorded: np.ndarray  # (R,) int: indices of the recorded agents

    @property
    def died(self) -> np.ndarray:
        return self.death_step >= 0


def run_rollout(env: SkillEnv, policy: Policy, steps: int, record: Sequence[int] = (),
                progress: str | None = None) -> Rollout:
    """Step the env ``steps`` times from its current observations under ``policy``; record every
    agent's termination and, for the ``record`` agents, the joint positions of each state reached."""
    from tqdm import tqdm

    n, joints = env.num_envs, env.num_actions
    record = np.asarray(record, dtype=np.int64)
    death = np.full(n, -1, dtype=np.int64)
    cause = np.full(n, -1, dtype=np.int64)
    censor = np.full(n, -1, dtype=np.int64)
    alive = np.zeros((n, steps), dtype=bool)
    skill = np.zeros((n, steps), dtype=np.int8)
    command = np.zeros((n, steps), dtype=np.float32)
    velocity = np.zeros((n, steps), dtype=np.float32)
    contact = np.zeros((n, steps, 4), dtype=bool)
    foot_height = np.zeros((n, steps, 4), dtype=np.float32)
    pitch = np.zeros((n, steps), dtype=np.float32)
    joint_pos = np.full((len(record), steps, joints), np.nan, dtype=np.float32) if len(record) else None
    active = torch.ones(n, dtype=torch.bool)
    obs = env.get_observations()
    previous_threads = torch.get_num_threads()
    torch.set_num_threads(1)  # the policy is small; MuJoCo's threads need the cores (docs/benchmarks.md)
    try:
        with torch.inference_mode():
            for t in tqdm(range(steps), desc=progress or "rollout", disable=progress is None, leave=False):
                obs, _, dones, extras = env.step(policy(obs))
                act = active.numpy()
                alive[:, t] = act
                skill[:, t] = extras["skill"].numpy()
                command[:, t] = extras["velocity_command"].numpy()
                velocity[:, t] = extras["forward_velocity"].numpy()
                contact[:, t] = extras["foot_contact"].numpy()
                foot_height[:, t] = extras["foot_height"].numpy()
                pitch[:, t] = extras["pitch"].numpy()
                if joint_pos is not None:
                    rows = act[record]
                    joint_pos[rows, t] = extras["state"].joint_pos[torch.as_tensor(record[rows])].numpy()
                terminated = dones & ~extras["time_outs"] & active
                timed_out = extras["time_outs"] & active
                death[terminated.numpy()] = t
                cause[terminated.numpy()] = extras["termination_cause"][terminated].numpy()
                if t < steps - 1:
                    censor[timed_out.numpy()] = t
                active &= ~dones
    finally:
        torch.set_num_threads(previous_threads)
    return Rollout(death, cause, censor, alive, skill, command, velocity, contact, foot_height, pitch, joint_pos, record)


def velocity_target(skill: np.ndarray, command: np.ndarray, biped: int) -> np.ndarray:
    """The forward velocity each step asks for: c_v for the quadruped (eq. 11), -|c_v| for the
    biped (eq. 16)."""
    return np.where(skill == biped, -np.abs(command), command)
