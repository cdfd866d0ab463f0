"""The trainer's parts on constructed inputs with known answers: style reward, LSGAN, gradient
penalty, replay ring, expert sampling, STA selection and buffer, ACSM weights, configs."""

import dataclasses
import math

import numpy as np
import pytest
import torch

from dataset_tools.files import InputError
from smsl_train.env.config import BIPED, QUADRUPED, EnvConfig, GoalRewardConfig
from smsl_train.env.resets import ExpertMotion
from smsl_train.trainer.acsm import ACSMSampler, optimal_goal_rewards, skill_weights
from smsl_train.trainer.config import SIZES, SMSL_PRESETS, from_dict, preset, to_dict, with_overrides
from smsl_train.trainer.discriminator import Discriminator, lsgan_loss, style_reward
from smsl_train.trainer.expert_data import ExpertTransitions
from smsl_train.trainer.replay import TransitionReplay
from smsl_train.trainer.sta import FIELDS, RolloutStates, STABuffer, select_good_states


def test_style_reward_at_plus_one_minus_one_and_clamped():
    d = torch.tensor([1.0, -1.0, 0.0, 2.0, 3.0, -3.0, 5.0])
    expected = torch.tensor([1.0, 0.0, 0.75, 0.75, 0.0, 0.0, 0.0])  # max(0, 1 - 0.25 (d - 1)^2)
    torch.testing.assert_close(style_reward(d), expected)
    assert (style_reward(torch.linspace(-10, 10, 101)) >= 0).all()


def test_lsgan_targets_are_plus_one_expert_minus_one_policy():
    ones = torch.ones(5)
    assert lsgan_loss(ones, -ones) == (0.0, 0.0)  # perfect: expert at +1, policy at -1
    e, p = lsgan_loss(-ones, ones)  # swapped: each term (2)^2
    assert e == 4.0 and p == 4.0
    e, p = lsgan_loss(torch.zeros(3), torch.zeros(3))
    assert e == 1.0 and p == 1.0


def test_gradient_penalty_zero_for_constant_discriminator_and_positive_otherwise():
    disc = Discriminator(8, (16, 16), normalize=False)
    x = torch.randn(32, 16)
    with torch.no_grad():
        disc.head.weight.zero_()
        disc.head.bias.fill_(0.7)
    d, gp = disc.output_and_penalty(x)
    torch.testing.assert_close(d, torch.full((32,), 0.7))
    assert gp.item() == 0.0 and disc.gradient_penalty(x).item() == 0.0
    # a linear discriminator w.x has penalty ||w||^2 exactly
    lin = Discriminator(2, (4,), normalize=False)
    lin.mlp = torch.nn.Sequential(torch.nn.Linear(4, 1))
    with torch.no_grad():
        lin.head.weight.copy_(torch.tensor([[1.0, -2.0, 0.5, 3.0]]))
    assert math.isclose(lin.gradient_penalty(torch.randn(10, 4)).item(), 1 + 4 + 0.25 + 9, rel_tol=1e-6)


def test_discriminator_separates_expert_from_random_transitions():
    """Eq. 1 with Adam on a trot-like expert against uniformly random joint transitions."""
    torch.manual_seed(0)
    t = torch.arange(400) * 0.02
    expert = torch.stack([0.3 * torch.sin(2 * math.pi * 2 * t + k) for k in range(8)], -1)
    e_s, e_next = expert[:-1], expert[1:]
    disc = Discriminator(8, (32, 32))
    opt = torch.optim.Adam(disc.parameters(), lr=1e-3)
    disc.update_normalization(torch.cat((expert, torch.rand(400, 8) * 2 - 1)))
    for _ in range(200):
        rows = torch.randint(len(e_s), (64,))
        p_s, p_next = torch.rand(64, 8) * 2 - 1, torch.rand(64, 8) * 2 - 1
        d_e, gp = disc.output_and_penalty(disc.normalize(e_s[rows], e_next[rows]))
        l_e, l_p = lsgan_loss(d_e, disc(p_s, p_next))
        loss = l_e + l_p + 1.0 * gp
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        d_expert = disc(e_s, e_next)
        d_random = disc(torch.rand(500, 8) * 2 - 1, torch.rand(500, 8) * 2 - 1)
    assert d_expert.mean() > 0.5 and d_random.mean() < -0.5
    assert style_reward(d_expert).mean() > 0.8 and style_reward(d_random).mean() < 0.3


def test_skill_conditioned_discriminator_judges_each_skill_against_its_own_clips():
    """Expert: pattern A under skill 0, pattern B under skill 1. Policy: pattern B under skill 0
    (a biped that trots). Only the conditioned discriminator can tell it from the expert."""
    torch.manual_seed(0)
    t = torch.arange(400) * 0.02
    pattern_a = torch.stack([0.3 * torch.sin(2 * math.pi * 2 * t + k) for k in range(8)], -1)
    pattern_b = torch.stack([0.5 * torch.cos(2 * math.pi * 1 * t + 2 * k) for k in range(8)], -1)
    e_s, e_next = torch.cat((pattern_a[:-1], pattern_b[:-1])), torch.cat((pattern_a[1:], pattern_b[1:]))
    e_skill = torch.cat((torch.zeros(399), torch.ones(399))).long()
    p_s, p_next, p_skill = pattern_b[:-1], pattern_b[1:], torch.zeros(399, dtype=torch.long)

    def train(num_skills):
        disc = Discriminator(8, (32, 32), num_skills=num_skills)
        disc.update_normalization(torch.cat((pattern_a, pattern_b)))
        opt = torch.optim.Adam(disc.parameters(), lr=1e-3)
        cond = (lambda k: k) if num_skills else (lambda k: None)
        for _ in range(300):
            e, p = torch.randint(len(e_s), (64,)), torch.randint(len(p_s), (64,))
            d_e, gp = disc.output_and_penalty(disc.normalize(e_s[e], e_next[e], cond(e_skill[e])))
            l_e, l_p = lsgan_loss(d_e, disc(p_s[p], p_next[p], cond(p_skill[p])))
            opt.zero_grad()
            (l_e + l_p + 1.0 * gp).backward()
            opt.step()
        with torch.no_grad():
            return disc(p_s, p_next, cond(p_skill)).mean(), disc(p_s, p_next, cond(torch.ones_like(p_skill))).mean()

    as_biped, as_quadruped = train(num_skills=2)
    assert as_biped < -0.5 and as_quadruped > 0.5  # B is expert-like only under its own skill
    plain, _ = train(num_skills=0)
    # unconditioned, B is half the expert data and all the policy data: LSGAN's optimum
    # d* = (p_e - p_p) / (p_e + p_p) = (0.5 - 1) / 1.5 = -1/3, still a style reward of 0.56
    assert -0.5 < plain < -0.15
    with pytest.raises(ValueError, match="conditioned on the skill"):
        Discriminator(8, (4,), num_skills=2)(p_s, p_next)


def test_gradient_penalty_of_a_conditioned_discriminator_leaves_the_skill_columns_out():
    disc = Discriminator(2, (4,), normalize=False, num_skills=2)
    disc.mlp = torch.nn.Sequential(torch.nn.Linear(6, 1))
    with torch.no_grad():
        disc.head.weight.copy_(torch.tensor([[1.0, -2.0, 0.5, 3.0, 7.0, -7.0]]))
    x = disc.normalize(torch.randn(10, 2), torch.randn(10, 2), torch.tensor([0, 1] * 5))
    assert x.shape == (10, 6) and (x[:, 4:].sum(-1) == 1).all()
    assert math.isclose(disc.gradient_penalty(x).item(), 1 + 4 + 0.25 + 9, rel_tol=1e-6)  # joints only


def test_replay_ring_wraps_around_and_keeps_the_newest():
    ring = TransitionReplay(5, 1)
    ring.insert(torch.tensor([[0.0], [1.0], [2.0]]), torch.tensor([[10.0], [11.0], [12.0]]))
    assert ring.size == 3 and ring.position == 3
    ring.insert(torch.tensor([[3.0], [4.0], [5.0], [6.0]]), torch.tensor([[13.0], [14.0], [15.0], [16.0]]))
    assert ring.size == 5 and ring.position == 2
    assert ring.states[:, 0].tolist() == [5.0, 6.0, 2.0, 3.0, 4.0]  # 0 and 1 overwritten first
    assert (ring.next_states - ring.states == 10).all()
    ring.insert(torch.arange(12.0)[:, None], torch.arange(12.0)[:, None] + 10)  # more than the capacity
    assert sorted(ring.states[:, 0].tolist()) == [7.0, 8.0, 9.0, 10.0, 11.0]
    s, s_next = ring.sample(100, torch.Generator().manual_seed(0))
    assert set(s[:, 0].tolist()) <= {7.0, 8.0, 9.0, 10.0, 11.0} and (s_next - s == 10).all()
    copy = TransitionReplay(5, 1)
    copy.load_state_dict(ring.state_dict())
    assert torch.equal(copy.states, ring.states) and copy.position == ring.position and copy.size == 5
    # each transition keeps its skill through the wrap and the round trip
    ring.insert(torch.arange(3.0)[:, None], torch.arange(3.0)[:, None] + 10, torch.tensor([1, 0, 1]))
    s, s_next, skill = ring.sample_labeled(200, torch.Generator().manual_seed(1))
    assert (skill == 1).any() and torch.equal(skill[s[:, 0] == 0], torch.ones_like(skill[s[:, 0] == 0]))
    assert (skill[s[:, 0] >= 7] == 0).all()  # the older rows, inserted without skills
    copy.load_state_dict(ring.state_dict())
    assert torch.equal(copy.skills, ring.skills)


def test_expert_transitions_are_one_policy_step_apart_at_any_clip_rate():
    dt = 0.02
    # a ramp q = rate * t at 30 fps and 120 fps: s' - s = rate * dt exactly (linear interpolation)
    motions = []
    for fps, rate in ((30.0, 1.0), (120.0, -2.0)):
        t = np.arange(int(2 * fps)) / fps
        motions.append(ExpertMotion(np.tile(rate * t[:, None], (1, 8)), np.tile([0, 0, 0, 1.0], (len(t), 1)), fps, 1))
    data = ExpertTransitions(motions, dt)
    s, s_next = data.sample(2000, torch.Generator().manual_seed(1))
    step = (s_next - s)[:, 0]
    from_first = step > 0
    motions[0] = ExpertMotion(motions[0].q, motions[0].base_quat_xyzw, 30.0, "biped")  # skills by name or index
    s, s_next, skill = ExpertTransitions(motions, dt).sample_labeled(500, torch.Generator().manual_seed(1))
    assert torch.equal(skill, torch.where((s_next - s)[:, 0] > 0, BIPED, QUADRUPED))  # each clip's skill
    torch.testing.assert_close(step[from_first], torch.full((int(from_first.sum()),), dt), atol=1e-5, rtol=0)
    torch.testing.assert_close(step[~from_first], torch.full((int((~from_first).sum()),), -2 * dt), atol=1e-5, rtol=0)
    assert 0.45 < from_first.float().mean() < 0.55  # equal clip weights
    weighted = ExpertTransitions(motions, dt, weights=[3.0, 1.0])
    s, s_next = weighted.sample(4000, torch.Generator().manual_seed(2))
    assert 0.72 < ((s_next - s)[:, 0] > 0).float().mean() < 0.78
    assert s[:, 0].min() >= -2 * 2 and s_next[:, 0].max() <= 2.0  # inside the clips
    with pytest.raises(ValueError, match="shorter than one policy step"):
        ExpertTransitions([ExpertMotion(np.zeros((1, 8)), np.tile([0, 0, 0, 1.0], (1, 1)), 50.0, 1)], dt)


def test_sta_selects_exactly_mu_above_k_mean_and_skips_episode_ends():
    goal = torch.tensor([[1.0, 2.0, 3.0, 10.0], [0.0, 0.0, 4.0, 4.0]])
    values = torch.tensor([[100.0, 100.0, 100.0, 0.0], [0.0, 50.0, 0.0, 0.0]])
    valid = torch.tensor([[True, True, True, False], [True, True, True, True]])
    selected, mu, threshold = select_good_states(goal, values, valid, w_sta=0.01, gamma=0.5, k=1.1)
    expected_mu = goal + 0.01 * 0.5 * values  # eq. 7
    torch.testing.assert_close(mu, expected_mu)
    # eq. 8 over the environments whose transition did not end: row 0 mean of 1.5, 2.5, 3.5
    torch.testing.assert_close(threshold, torch.tensor([1.1 * 2.5, 1.1 * (0 + 0.25 + 4 + 4) / 4]))
    assert selected.tolist() == [[False, False, True, False], [False, False, True, True]]
    # env 3 at step 0 has the highest mu but its episode ended there: never selected


def test_sta_threshold_per_skill_keeps_the_best_states_of_each_skill():
    # One step, six environments: three of a high-paying skill (mu ~10) and three of a low one (~1).
    goal = torch.tensor([[10.0, 11.0, 12.0, 1.0, 1.2, 1.4]])
    values = torch.zeros(1, 6)
    valid = torch.ones(1, 6, dtype=torch.bool)
    skill = torch.tensor([[BIPED, BIPED, BIPED, QUADRUPED, QUADRUPED, QUADRUPED]])
    one, _, _ = select_good_states(goal, values, valid, w_sta=0.01, gamma=0.99, k=1.05)
    assert one.tolist() == [[True, True, True, False, False, False]]  # the mean (6.1) passes only the biped
    per, _, threshold = select_good_states(goal, values, valid, w_sta=0.01, gamma=0.99, k=1.05, groups=skill)
    torch.testing.assert_close(threshold, torch.tensor([[1.05 * 11.0] * 3 + [1.05 * 1.2] * 3]))
    assert per.tolist() == [[False, False, True, False, False, True]]  # the best of each skill
    valid[0, 5] = False  # an ended transition neither counts in its skill's mean nor enters
    per, _, threshold = select_good_states(goal, values, valid, w_sta=0.01, gamma=0.99, k=1.05, groups=skill)
    assert float(threshold[0, 3]) == pytest.approx(1.05 * 1.1) and per[0].tolist()[3:] == [False, True, False]


def test_sta_buffer_fifo_eviction_sampling_and_round_trip():
    buf = STABuffer(capacity=4, num_joints=8)
    rollout = RolloutStates(num_steps=2, num_envs=3, num_joints=8)
    for name in FIELDS:
        rollout.data[name][:] = torch.arange(6.0).view(2, 3, 1)  # row id in every field
    rollout.skill[:] = torch.tensor([[0, 1, 0], [1, 1, 0]])
    selected = torch.tensor([[True, True, False], [True, False, True]])
    mu = torch.arange(6.0).view(2, 3)
    gen = torch.Generator().manual_seed(0)
    assert buf.sample(2, torch.zeros(2, dtype=torch.long), gen) is None  # empty: the env uses the clips
    assert buf.add_selected(rollout, selected, mu, max_insert=10, generator=gen) == 4
    assert buf.data["joint_pos"][:, 0].tolist() == [0.0, 1.0, 3.0, 5.0]
    buf.add_selected(rollout, torch.tensor([[False, False, True], [False, True, False]]), mu, 10, gen)
    assert buf.data["joint_pos"][:, 0].tolist() == [2.0, 4.0, 3.0, 5.0]  # the oldest two went first
    assert len(buf) == 4 and buf.position == 2
    assert buf.add_selected(rollout, torch.ones(2, 3, dtype=torch.bool), mu, max_insert=2, generator=gen) == 2
    states = buf.sample(50, torch.zeros(50, dtype=torch.long), gen)
    assert set(states.joint_pos[:, 0].tolist()) <= set(buf.data["joint_pos"][:, 0].tolist())
    assert states.base_quat.shape == (50, 4) and buf.draws == 50
    same = STABuffer(capacity=4, num_joints=8, match_skill=True)
    same.load_state_dict(buf.state_dict())
    for k in buf.data:
        assert torch.equal(same.data[k], buf.data[k])
    assert torch.equal(same.skill, buf.skill) and same.position == buf.position
    skills = torch.ones(30, dtype=torch.long)
    drawn = same.sample(30, skills, gen).joint_pos[:, 0]
    stored_skill = {float(same.data["joint_pos"][i, 0]): int(same.skill[i]) for i in range(4)}
    assert all(stored_skill[float(v)] == 1 for v in drawn)


def test_optimal_goal_rewards_from_the_reward_definitions():
    cfg = GoalRewardConfig()
    opt = optimal_goal_rewards(cfg, dt=0.02)
    stance = math.exp(-0.03 / 0.025)  # two stance feet of a trot at h = 0, two swing feet at h*
    assert math.isclose(opt[QUADRUPED].item(), 5.0 * 0.02 + (2 * stance + 2) / 4 + 1.0, rel_tol=1e-6)
    assert math.isclose(opt[BIPED].item(), 4.0 * (0.02 + 0.1 + 0.3 + 0.6 + 1.0) + 1.0 + 1.0, rel_tol=1e-6)
    heavy = optimal_goal_rewards(GoalRewardConfig(w_biped_velocity=4.0), dt=0.02)
    assert math.isclose(heavy[BIPED].item() - opt[BIPED].item(), 3.0, rel_tol=1e-6)
    assert heavy[QUADRUPED].item() == opt[QUADRUPED].item()


def test_acsm_weights_respect_the_floor_and_favour_the_weaker_skill():
    optimal = torch.tensor([10.0, 2.0])  # (biped, quadruped)
    acsm = ACSMSampler(optimal, floor=0.5)
    assert torch.allclose(acsm.probs, torch.tensor([0.5, 0.5]))
    skill = torch.tensor([BIPED] * 4 + [QUADRUPED] * 4)
    for _ in range(3):  # biped at 10% of its optimum, quadruped at 90%
        acsm.record(torch.tensor([1.0] * 4 + [1.8] * 4), skill)
    acsm.update()
    torch.testing.assert_close(acsm.score, torch.tensor([0.1, 0.9]))
    torch.testing.assert_close(acsm.weights, torch.tensor([0.9, 0.5]))  # 1 - 0.9 = 0.1 -> floor 0.5
    assert acsm.probs[BIPED] > acsm.probs[QUADRUPED]
    torch.testing.assert_close(acsm.probs, torch.tensor([0.9 / 1.4, 0.5 / 1.4]))
    draws = acsm.sample(torch.arange(20000), None, torch.Generator().manual_seed(0))
    assert abs((draws == BIPED).float().mean() - 0.9 / 1.4) < 0.015
    # the biped catches up and overtakes: the weights move back to the quadruped
    acsm.record(torch.tensor([9.5] * 4 + [0.4] * 4), skill)
    acsm.update()
    assert acsm.probs[QUADRUPED] > acsm.probs[BIPED]
    assert (skill_weights(torch.tensor([-1.0, 0.0, 0.7, 1.0, 2.0]), 0.3) == torch.tensor([1.0, 1.0, 0.3, 0.3, 0.3])).all()
    other = ACSMSampler(optimal)
    other.load_state_dict(acsm.state_dict())
    assert torch.equal(other.probs, acsm.probs) and torch.equal(other.mean_goal, acsm.mean_goal)


def test_acsm_keeps_a_skill_without_steps_at_its_last_estimate():
    acsm = ACSMSampler(torch.tensor([1.0, 1.0]), floor=0.2)
    acsm.record(torch.tensor([0.5, 0.5]), torch.tensor([QUADRUPED, QUADRUPED]))
    acsm.update()
    assert acsm.score.tolist() == [0.0, 0.5]  # biped unseen: score 0, weight 1
    acsm.record(torch.tensor([0.9]), torch.tensor([BIPED]))
    acsm.update()
    assert acsm.score.tolist() == pytest.approx([0.9, 0.5])


def _step_shares(step_share: bool, half_length: dict[int, int], rollouts: int = 60,
                 acsm: ACSMSampler | None = None) -> tuple[torch.Tensor, ACSMSampler]:
    """Share of simulated steps per skill when halves of each skill last a fixed number of steps,
    with the env's call order: a step ends halves and draws new ones, then the trainer records it."""
    acsm = acsm or ACSMSampler(torch.tensor([1.0, 1.0]), floor=0.5, step_share=step_share)
    gen = torch.Generator().manual_seed(0)
    n = 512
    skill = acsm.sample(torch.arange(n), None, gen)
    left = torch.tensor([half_length[int(s)] for s in skill])
    steps = torch.zeros(2)
    for r in range(rollouts):
        for _ in range(24):
            left -= 1  # env.step: halves that end draw their successor ...
            done = torch.nonzero(left == 0).flatten()
            stepped = skill.clone()  # ... and the step is reported with the ended half's skill
            if len(done):
                skill[done] = acsm.sample(done, None, gen)
                left[done] = torch.tensor([half_length[int(s)] for s in skill[done]])
            acsm.record(torch.full((n,), 0.5), stepped)  # equal scores: equal weights
            if r >= rollouts // 2:
                steps += torch.bincount(stepped, minlength=2).float()
        acsm.update()
    return steps / steps.sum(), acsm


def test_acsm_step_share_gives_short_halves_their_share_of_steps():
    lengths = {BIPED: 10, QUADRUPED: 100}  # a biped that falls fast, a quadruped that walks on
    by_draws, _ = _step_shares(False, lengths)
    assert abs(by_draws[BIPED] - 10 / 110) < 0.02  # the paper's sampling: equal draws, few biped steps
    by_steps, acsm = _step_shares(True, lengths)
    assert abs(by_steps[BIPED] - 0.5) < 0.05  # equal weights now mean equal steps
    torch.testing.assert_close(acsm.half_length, torch.tensor([10.0, 100.0]))  # the true half lengths
    fresh = ACSMSampler(torch.tensor([1.0, 1.0]), step_share=True)
    assert torch.equal(fresh.probs, torch.tensor([0.5, 0.5]))  # uniform until both lengths are measured
    # a resumed sampler keeps its lengths: the halves running when it is attached are not measured
    resumed = ACSMSampler(torch.tensor([1.0, 1.0]), step_share=True)
    resumed.load_state_dict({"half_length": torch.tensor([10.0, 100.0])})
    _, resumed = _step_shares(True, lengths, rollouts=1, acsm=resumed)
    torch.testing.assert_close(resumed.half_length, torch.tensor([10.0, 100.0]))


@pytest.mark.parametrize("name", SMSL_PRESETS)
@pytest.mark.parametrize("size", SIZES)
def test_presets_and_config_round_trip(name, size):
    cfg = preset(name, size)
    assert from_dict(to_dict(cfg)) == cfg
    assert cfg.env.num_envs == (4096 if size == "paper" else 1024)
    assert cfg.sta.enabled == (name in ("smsl", "no-acsm"))
    assert cfg.acsm.enabled == (name in ("smsl", "no-sta"))
    if name == "amp":
        assert cfg.env.resets.p_random == 0.15 and cfg.env.resets.p_state_sampler == 0.0
    else:
        assert cfg.env.resets.p_state_sampler == 0.3  # Table 2
    assert cfg.amp.w_style == 0.02 and cfg.sta.w_sta == 0.01  # Table 2
    # presets stop at an iteration count, never on the clock: the same policy on any machine
    assert cfg.time_limit_min is None and cfg.max_iterations == (5000 if size == "paper" else 1700)
    assert cfg.max_iterations % cfg.save_interval == 0  # the last iteration is a checkpoint
    # the paper size keeps the paper's values; the cpu size adds its environment options (docs/trainer.md)
    env, smsl_env = cfg.env, preset("smsl", size).env
    rewards, ends = env.rewards, env.terminations
    if size == "paper":
        assert env == dataclasses.replace(EnvConfig(num_envs=4096), resets=env.resets)
        assert not cfg.acsm.step_share
    else:
        assert env.policy_base_ang_vel and cfg.acsm.step_share
        assert (rewards.w_biped_velocity, rewards.biped_velocity_upright_only, rewards.scale_to_optimum) == (4.0, True, True)
        assert ends.biped_front_feet_end_after_standing and ends.contact_grace_s == (1.0, 1.0)
        assert ends.contact_grace_penalty == 1.0
    # the paper's Table 2 weights are untouched in both sizes
    assert (rewards.w_goal, rewards.w_quad_gait, rewards.w_biped_gait, rewards.w_velocity) == (1.0, 5.0, 4.0, 1.0)
    # the four presets of a size share one environment (the amp baseline differs in its resets only)
    assert dataclasses.replace(env, resets=smsl_env.resets) == smsl_env
    with pytest.raises(InputError, match="unknown preset"):
        preset("nope")


def test_config_overrides_by_dotted_path():
    base = preset("smsl", "cpu")
    cfg = with_overrides(
        base, ["env.rewards.w_biped_velocity=4", "ppo.actor_hidden_dims=[256, 256]", "time_limit_min=null", "name=x"]
    )
    assert cfg.env.rewards.w_biped_velocity == 4 and cfg.ppo.actor_hidden_dims == (256, 256)
    assert cfg.time_limit_min is None and cfg.name == "x"
    assert cfg.env.rewards.w_velocity == base.env.rewards.w_velocity and cfg.amp == base.amp
    assert with_overrides(base, []) == base
    for bad, message in [
        ("env.rewards.w_bogus=1", "unknown key 'w_bogus'"),
        ("env.rewards=1", "is a section"),
        ("envx.num_envs=3", "'envx' is not a config section"),
        ("seed", "not KEY=VALUE"),
    ]:
        with pytest.raises(InputError, match=message):
            with_overrides(base, [bad])


def test_bf16_update_only_where_the_cpu_computes_bf16(monkeypatch, capsys):
    from smsl_train.trainer import runner

    assert not preset("smsl", "cpu").ppo.use_mixed_precision  # the preset trains in float32
    cfg = with_overrides(preset("smsl", "cpu"), ["ppo.use_mixed_precision=true"])
    for amx, avx512_bf16, kept in [(False, False, False), (True, False, True), (False, True, True)]:
        monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda v=amx: v)
        monkeypatch.setattr(torch.cpu, "_is_avx512_bf16_supported", lambda v=avx512_bf16: v)
        out = runner.with_native_precision(cfg)
        assert out.ppo.use_mixed_precision is kept
        assert out.ppo.num_learning_epochs == cfg.ppo.num_learning_epochs and out.env == cfg.env
        assert ("runs in float32" in capsys.readouterr().err) is not kept
    gpu = with_overrides(cfg, ["device=cuda"])
    assert runner.with_native_precision(gpu).ppo.use_mixed_precision  # accelerators keep it
    off = with_overrides(cfg, ["ppo.use_mixed_precision=false"])
    assert runner.with_native_precision(off) == off


def test_export_layout_follows_the_policy_inputs():
    from smsl_train.env.config import EnvConfig
    from smsl_train.trainer.export import observation_layout

    paper = observation_layout(EnvConfig())
    gyro = observation_layout(EnvConfig(policy_base_ang_vel=True))
    assert paper[-1]["name"] == "command" and paper[-1]["stop"] == 32
    assert gyro[:-1] == paper
    assert gyro[-1]["name"] == "base_ang_vel" and (gyro[-1]["start"], gyro[-1]["stop"]) == (32, 35)
    assert gyro[-1]["scale"] == 0.25 and gyro[-1]["unit"] == "rad/s"
    clock_cfg = EnvConfig(policy_base_ang_vel=True, gait_clock_hz=1.67)
    clock = observation_layout(clock_cfg)
    assert clock[:-1] == gyro and clock[-1]["name"] == "gait_clock" and (clock[-1]["start"], clock[-1]["stop"]) == (35, 37)
    from smsl_train.trainer.export import policy_metadata

    robot = type("R", (), {"name": "solo8", "joint_names": ["j"], "default_pose": [0.0],
                           "control": type("C", (), {"action_scale": 0.3, "policy_dt": 0.02})})
    assert policy_metadata(robot, clock_cfg, 37)["gait_clock_hz"] == 1.67
    assert "gait_clock_hz" not in policy_metadata(robot, EnvConfig(), 32)
    assert "gait_clock_restarts_at_switch" not in policy_metadata(robot, clock_cfg, 37)
    restarting = EnvConfig(gait_clock_hz=1.67, gait_clock_restarts_at_switch=True)
    assert policy_metadata(robot, restarting, 34)["gait_clock_restarts_at_switch"] is True
    assert "since the last skill switch" in observation_layout(restarting)[-1]["description"]
    assert "since the episode start" in clock[-1]["description"]


def test_style_weight_is_raised_once_after_the_scores_hold_for_the_patience():
    from smsl_train.trainer.config import AmpConfig
    from smsl_train.trainer.style_schedule import StyleWeightSchedule

    cfg = AmpConfig(w_style=0.02, w_style_raised=0.2, style_raise_scores=(0.75, 0.5), style_raise_patience=3)
    schedule = StyleWeightSchedule(cfg)
    scores = [(0.8, 0.6), (0.8, 0.6), (0.7, 0.9),  # the biped dips below 0.75: the streak starts over
              (0.76, 0.5), (0.9, 0.55), (0.75, 0.5),  # three in a row, thresholds included
              (0.1, 0.1)]  # raised for good
    weights = [schedule.update(torch.tensor(s)) for s in scores]
    assert weights == [0.02] * 5 + [0.2, 0.2]
    saved = schedule.state_dict()
    again = StyleWeightSchedule(cfg)
    again.load_state_dict(saved)
    assert again.weight == 0.2 and again.raised and again.update(torch.tensor([0.0, 0.0])) == 0.2
    # off (None): the configured weight throughout, whatever the scores
    off = StyleWeightSchedule(AmpConfig(w_style=0.05))
    assert {off.update(torch.tensor([1.0, 1.0])) for _ in range(30)} == {0.05}
    # an unraised state resumed under another w_style (a stage run's --set) takes the new one
    half = StyleWeightSchedule(cfg)
    half.update(torch.tensor([0.9, 0.9]))
    staged = StyleWeightSchedule(AmpConfig(w_style=0.2))
    staged.load_state_dict(half.state_dict())
    assert staged.weight == 0.2 and staged.streak == 1
    with pytest.raises(InputError, match="one entry per skill"):
        StyleWeightSchedule(AmpConfig(w_style_raised=0.2, style_raise_scores=(0.5,)))
