"""The smoothness penalties (GoalRewardConfig.w_action_rate, w_joint_acceleration): zero at weight
0, and the env reward less the hand-computed sums on a known action sequence."""

import dataclasses
import math

import pytest
import torch
from env_helpers import biped_motion, trot_motion

from smsl_train.env import EnvConfig, SkillEnv
from smsl_train.env.config import CommandConfig, GoalRewardConfig
from smsl_train.env.rewards import action_rate_penalty, joint_acceleration_penalty
from smsl_train.trainer.config import preset, with_overrides


def test_penalties_by_hand_and_zero_at_zero_weight():
    a1 = torch.tensor([[0.5, -0.5, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0]])
    a2 = torch.tensor([[0.2, -0.1, 0.4, 0.0, 0.1, 0.0, 0.0, 0.0]])
    # (0.2 - 0.5)^2 + (-0.1 + 0.5)^2 + 0.4^2 = 0.09 + 0.16 + 0.16
    assert math.isclose(action_rate_penalty(a2, a1, 0.01).item(), 0.01 * 0.41, rel_tol=1e-6)
    assert action_rate_penalty(a2, a1, 0.0).item() == 0.0
    v1 = torch.zeros(1, 8)
    v2 = torch.tensor([[1.0, 0.0, -2.0, 0.0, 0.0, 0.0, 0.0, 0.5]])
    # ((1 / 0.02)^2 + (2 / 0.02)^2 + (0.5 / 0.02)^2) = 2500 + 10000 + 625
    assert math.isclose(joint_acceleration_penalty(v2, v1, 0.02, 2.5e-7).item(), 2.5e-7 * 13125, rel_tol=1e-6)
    assert joint_acceleration_penalty(v2, v1, 0.02, 0.0).item() == 0.0


ACTIONS = [0.2 * torch.ones(2, 8), torch.tensor([[0.5, -0.3, 0.1, 0.0, 0.2, 0.2, -0.1, 0.4]] * 2), torch.zeros(2, 8)]


def _env(solo8, **weights) -> SkillEnv:
    cfg = EnvConfig(num_envs=2, seed=5, commands=CommandConfig(episode_steps=50, switch_step=25),
                    rewards=GoalRewardConfig(**weights))
    return SkillEnv(cfg, expert=[trot_motion(solo8.default_pose), biped_motion()])


def test_penalties_only_under_the_skills_named(solo8):
    from dataset_tools.files import InputError
    from smsl_train.env import BIPED, QUADRUPED

    weights = {"w_action_rate": 0.01, "w_joint_acceleration": 2.5e-7}
    rewards = []
    for changes in ({}, weights, {**weights, "smoothness_skills": ("quadruped",)}):
        env = _env(solo8, **changes)
        env.set_commands(torch.tensor([BIPED, QUADRUPED]), torch.tensor([0.0, 0.3]))
        rewards.append(torch.stack([r for _, r, _, _ in _steps(env)]))
    plain, both, quad_only = rewards
    assert (both < plain).all()  # every step of both rows pays
    assert torch.equal(quad_only[:, 0], plain[:, 0]) and torch.equal(quad_only[:, 1], both[:, 1])
    with pytest.raises(InputError, match="unknown skill 'trot'"):
        GoalRewardConfig(smoothness_skills=("trot",))


def _steps(env):
    out = []
    with torch.inference_mode():
        for a in ACTIONS:
            out.append(env.step(a))
    return out


def test_the_env_reward_is_less_the_penalties_on_a_known_action_sequence(solo8):
    plain = _env(solo8)
    start_vel = plain.robot_state().joint_vel.clone()
    base = _steps(plain)
    for _, reward, _, extras in base:  # weight 0: the reward is w^G r^G as paid, nothing taken
        assert torch.equal(reward, plain.cfg.rewards.w_goal * extras["goal_paid"])
        assert not any(k.startswith("/penalty/") for k in extras["log"])
    w_rate, w_acc = 0.01, 2.5e-7
    penalised = _env(solo8, w_action_rate=w_rate, w_joint_acceleration=w_acc)
    steps = _steps(penalised)
    previous_action, previous_vel = torch.zeros(2, 8), start_vel
    for a, (_, r0, d0, e0), (_, r1, d1, e1) in zip(ACTIONS, base, steps, strict=True):
        assert torch.equal(d0, d1) and not d0.any()  # same physics, no episode ended
        vel = e1["state"].joint_vel
        assert torch.equal(vel, e0["state"].joint_vel)
        rate = w_rate * ((a - previous_action) ** 2).sum(-1)
        acc = w_acc * (((vel - previous_vel) / penalised.dt) ** 2).sum(-1)
        torch.testing.assert_close(r0 - r1, rate + acc, rtol=1e-5, atol=1e-6)
        torch.testing.assert_close(e1["log"]["/penalty/action_rate"], rate.mean())
        torch.testing.assert_close(e1["log"]["/penalty/joint_acceleration"], acc.mean())
        assert (rate > 0).all() and (acc > 0).all()
        previous_action, previous_vel = a, vel


def test_penalties_are_set_from_the_command_line():
    cfg = with_overrides(preset(), ["env.rewards.w_action_rate=0.01", "env.rewards.w_joint_acceleration=2.5e-7"])
    assert cfg.env.rewards.w_action_rate == 0.01 and cfg.env.rewards.w_joint_acceleration == 2.5e-7
    assert preset().env.rewards == dataclasses.replace(cfg.env.rewards, w_action_rate=0.0, w_joint_acceleration=0.0)


def test_reward_options_set_mid_run_pay_as_if_built_with_them(solo8):
    weights = {"w_action_rate": 0.01, "w_joint_acceleration": 2.5e-7, "smoothness_skills": ("quadruped",)}
    built = _env(solo8, **weights)
    late = _env(solo8)
    late.set_reward_options(**weights)  # what the trainer does at the style raise
    for (_, r0, _, e0), (_, r1, _, e1) in zip(_steps(built), _steps(late), strict=True):
        assert torch.equal(r0, r1) and e0["log"].keys() == e1["log"].keys()
    late.set_reward_options(gait_ramp=(False, True))
    assert late.goal_rewards.cfg is late.cfg.rewards and late.cfg.rewards.gait_ramp == (False, True)
    with pytest.raises(ValueError, match="optimum"):  # r*_x (ACSM's scale) stays fixed in a run
        late.set_reward_options(w_velocity=2.0)
    assert late.cfg.rewards.w_velocity == GoalRewardConfig().w_velocity
