"""The gait clock's contact schedule (GoalRewardConfig.w_gait_schedule): its defaults are the shipped
trot clips' stance schedule, the clips' own feet agree with it and a fast shuffle does not, and
the env pays w x the agreement on the quadruped rows only."""

from pathlib import Path

import numpy as np
import pytest
import torch
from env_helpers import biped_motion, trot_motion

from dataset_tools.clips.mcap_io import load_clip
from dataset_tools.files import InputError
from smsl_train.cassi.expert import stance_schedule
from smsl_train.env import BIPED, QUADRUPED, EnvConfig, FixedSkillSampler, SkillEnv
from smsl_train.env.config import CommandConfig, GoalRewardConfig
from smsl_train.env.resets import ExpertMotion
from smsl_train.env.rewards import gait_schedule_agreement, scheduled_stance
from smsl_train.trainer.config import preset, with_overrides

MOTIONS = Path(__file__).parents[3] / "motions"
FEET = ("FL", "FR", "HL", "HR")  # GoalRewardConfig's foot order


def _trot_clips():
    return [ExpertMotion.from_clip(load_clip(MOTIONS / f"{name}.mcap")) for name in ("trot_forward", "trot_backward")]


def test_the_defaults_are_the_trot_clips_schedule():
    cfg = GoalRewardConfig()
    for motion in _trot_clips():
        gait = motion.gait
        stance = [gait["stance"][foot] for foot in FEET]
        assert tuple(td for td, _ in stance) == cfg.gait_schedule_offsets
        assert {duty for _, duty in stance} == {cfg.gait_schedule_duty}
        assert round(1.0 / gait["period_s"], 2) == 1.67  # the gait clock the schedule runs on


def test_the_clips_feet_agree_with_the_schedule_and_a_shuffle_does_not():
    cfg = GoalRewardConfig(w_gait_schedule=1.0)
    for motion in _trot_clips():
        period = motion.gait["period_s"]
        frames = len(motion.q)
        seconds = torch.arange(frames, dtype=torch.float64) / motion.fps
        stance = scheduled_stance(seconds, 1.0 / period, cfg)
        # the clip's stance at each frame as the keyframe converter planted it
        planted = torch.from_numpy(stance_schedule(motion, frames, FEET))
        on_schedule = gait_schedule_agreement(planted, stance).mean().item()
        half_stride_late = gait_schedule_agreement(planted, scheduled_stance(seconds + period / 2, 1.0 / period,
                                                                             cfg)).mean().item()
        # the 1-hour policies' quadruped: diagonal pairs at 12.5 touchdowns per foot per second
        shuffle_phase = np.mod(seconds.numpy() * 12.5 + np.array(cfg.gait_schedule_offsets)[:, None], 1.0).T
        shuffle = gait_schedule_agreement(torch.from_numpy(shuffle_phase < 0.5), stance).mean().item()
        # on the schedule, contacts lose only at the blurred edges: per edge the integral of
        # |step - Phi(x / b)|, 2 b / sqrt(2 pi) strides, two edges per stride
        ceiling = 1.0 - 4.0 * cfg.gait_schedule_blend / np.sqrt(2.0 * np.pi)
        assert abs(on_schedule - ceiling) < 0.01, (on_schedule, ceiling)
        assert abs(half_stride_late - (1.0 - ceiling)) < 0.01, half_stride_late  # the other diagonal pair down
        assert 0.4 < shuffle < 0.6, shuffle  # unrelated to the clock: 0.5 on average
    # the blur: at a touchdown the wanted stance is one half, and a stride's mean stance is the duty
    edge = scheduled_stance(torch.zeros(1, dtype=torch.float64), 1.0 / 0.6, cfg)
    torch.testing.assert_close(edge, torch.full((1, 4), 0.5), atol=1e-6, rtol=0)
    grid = scheduled_stance(torch.linspace(0, 0.6, 601, dtype=torch.float64)[:-1], 1.0 / 0.6, cfg)
    torch.testing.assert_close(grid.mean(0), torch.full((4,), 0.5), atol=1e-3, rtol=0)


def _env(solo8, w_gait_schedule: float, restarts: bool, **rewards) -> SkillEnv:
    cfg = EnvConfig(num_envs=2, seed=5, gait_clock_hz=1.67, commands=CommandConfig(episode_steps=60, switch_step=24),
                    # all feet in phase: unlike the trot's, this schedule's mean stance moves with the
                    # clock, so the pay shows the clock's phase even where all four feet are down
                    rewards=GoalRewardConfig(w_gait_schedule=w_gait_schedule, gait_schedule_offsets=(0.0,) * 4,
                                             **rewards),
                    gait_clock_restarts_at_switch=restarts)
    return SkillEnv(cfg, expert=[trot_motion(solo8.default_pose), biped_motion()],
                    skill_sampler=FixedSkillSampler(QUADRUPED, BIPED))


@pytest.mark.parametrize("restarts", [False, True], ids=["episode-clock", "clock-restarts-at-switch"])
def test_the_env_pays_the_agreement_on_quadruped_rows_only(solo8, restarts):
    w = 0.5
    envs = [_env(solo8, 0.0, restarts), _env(solo8, w, restarts)]
    for env in envs:
        env.set_commands(torch.tensor([BIPED, QUADRUPED]), torch.tensor([-0.2, 0.3]))
    gen = torch.Generator().manual_seed(1)
    actions = [0.3 * torch.randn(2, 8, generator=gen) for _ in range(40)]
    paid = {BIPED: 0.0, QUADRUPED: 0.0}
    clock_steps = torch.zeros(2)  # policy steps since each row's episode started (or its skill changed)
    restarted = 0
    with torch.inference_mode():
        for a in actions:
            (_, r0, d0, e0), (_, r1, d1, e1) = (env.step(a) for env in envs)
            assert torch.equal(d0, d1) and torch.equal(e0["skill"], e1["skill"])
            assert torch.equal(e0["foot_contact"], e1["foot_contact"])  # the schedule moves no physics
            clock_steps += 1
            stance = scheduled_stance(clock_steps * envs[1].dt, 1.67, envs[1].cfg.rewards)
            c = e1["foot_contact"].float()
            agreement = (c * stance + (1 - c) * (1 - stance)).mean(-1)
            quad = (e1["skill"] == QUADRUPED).float()
            torch.testing.assert_close(r1 - r0, w * agreement * quad, rtol=1e-5, atol=1e-6)
            if quad.any():
                torch.testing.assert_close(e1["log"]["/gait_schedule/agreement"], agreement[quad > 0].mean())
            assert "/reward/gait_schedule" not in e0["log"]
            for row, skill in enumerate(e1["skill"].tolist()):
                paid[skill] += (r1 - r0)[row].item()
            clock_steps[d1] = 0  # a new episode: its clock starts over
            if restarts:  # a new skill: its clock starts over, after the step it ended was paid on the old clock
                changed = (e1["skill"] != envs[1].commands.skill) & ~d1
                restarted_clock = scheduled_stance(torch.zeros(2), 1.67, envs[1].cfg.rewards)
                on_new_clock = (c * restarted_clock + (1 - c) * (1 - restarted_clock)).mean(-1)
                assert ((on_new_clock - agreement).abs()[changed] > 0.1).all()  # the check can tell them apart
                clock_steps[changed] = 0
                restarted += int(changed.sum())
    assert paid[BIPED] == 0.0 and paid[QUADRUPED] > 0
    assert restarted == (1 if restarts else 0)  # the switch to biped changes the quadruped row's skill


@pytest.mark.parametrize("option", ["gait_schedule_tracks_velocity", "w_quad_velocity_extra"])
def test_the_quadruped_velocity_pays_outside_the_goal_reward(solo8, option):
    """The schedule times eq. 11's kernel, or a second eq. 11 term: on quadruped rows only, with
    r^G (what ACSM and STA see) and the physics unchanged."""
    w = 0.5
    extra = {"gait_schedule_tracks_velocity": True} if option.startswith("gait") else {"w_quad_velocity_extra": 0.7}
    # no schedule, the schedule, the schedule with the option
    envs = [_env(solo8, 0.0, False), _env(solo8, w, False), _env(solo8, w, False, **extra)]
    for env in envs:
        env.set_commands(torch.tensor([BIPED, QUADRUPED]), torch.tensor([-0.2, 0.3]))
    gen = torch.Generator().manual_seed(2)
    actions = [0.3 * torch.randn(2, 8, generator=gen) for _ in range(30)]
    kernels = []
    with torch.inference_mode():
        for a in actions:
            (_, r_none, _, _), (_, r0, d0, e0), (_, r1, d1, e1) = (env.step(a) for env in envs)
            assert torch.equal(d0, d1) and torch.equal(e0["foot_contact"], e1["foot_contact"])
            assert torch.equal(e0["goal"], e1["goal"]) and torch.equal(e0["goal_paid"], e1["goal_paid"])
            quad = (e1["skill"] == QUADRUPED).float()
            kernel = torch.exp(-(e1["velocity_command"] - e1["forward_velocity"]).abs() / 0.25)
            schedule = r0 - r_none  # each row's schedule pay
            if option.startswith("gait"):  # the schedule's pay x the kernel
                torch.testing.assert_close(r1 - r0, schedule * (kernel - 1.0) * quad, rtol=1e-4, atol=1e-6)
            else:
                torch.testing.assert_close(r1 - r0, 0.7 * kernel * quad, rtol=1e-5, atol=1e-6)
                torch.testing.assert_close(e1["log"]["/reward/quad_velocity_extra"], (0.7 * kernel * quad).mean())
            kernels += kernel[quad > 0].tolist()
    assert max(kernels) < 1.0 and max(kernels) - min(kernels) > 0.2  # the kernel varies: the check tells it from 1


def test_the_schedule_needs_the_clock_and_sane_values():
    unscheduled = with_overrides(preset(), ["amp.gait_schedule_raised=null"])  # the preset pays it from the raise
    cfg = with_overrides(unscheduled, ["env.rewards.w_gait_schedule=0.5", "env.gait_clock_hz=1.67"])
    assert cfg.env.rewards.w_gait_schedule == 0.5 and cfg.env.gait_clock_hz == 1.67
    with pytest.raises(InputError, match="needs the gait clock"):
        with_overrides(unscheduled, ["env.gait_clock_hz=0", "env.rewards.w_gait_schedule=0.5"])
    with pytest.raises(InputError, match=r"=1.0: rewards: gait_schedule_duty 1.0 must be in \(0, 1\)$"):
        with_overrides(preset(), ["env.rewards.gait_schedule_duty=1.0"])
    with pytest.raises(InputError, match=r"^rewards: w_gait_schedule -1.0 must be >= 0; gait_schedule_blend 0.0 "):
        GoalRewardConfig(w_gait_schedule=-1.0, gait_schedule_blend=0.0)
    with pytest.raises(InputError, match="gait_clock_hz"):
        EnvConfig(gait_clock_hz=-1.0)
    with pytest.raises(InputError, match=r"^rewards: w_quad_velocity_extra -0.5 must be >= 0$"):
        GoalRewardConfig(w_quad_velocity_extra=-0.5)
