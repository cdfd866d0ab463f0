"""AmpConfig.history: the discriminator on windows of H + 1 joint-position frames. H = 1 must be
the paper's pair (s, s') exactly as before; H > 1 cuts expert windows from the clips at the policy
rate and policy windows from each episode's last states."""

import dataclasses

import numpy as np
import pytest
import torch
from train_helpers import synthetic_motions

from dataset_tools.files import InputError
from smsl_train.env.config import CommandConfig
from smsl_train.env.resets import ExpertMotion
from smsl_train.trainer.config import preset, with_overrides
from smsl_train.trainer.discriminator import Discriminator
from smsl_train.trainer.expert_data import ExpertTransitions
from smsl_train.trainer.replay import TransitionReplay
from smsl_train.trainer.runner import build_runner


def _ramp_clip(fps: float, seconds: float = 2.0, rate: float = 1.0, name: str = "ramp") -> ExpertMotion:
    """Joint positions rising linearly at ``rate`` rad/s: a window's frames differ by rate x dt."""
    t = np.arange(int(seconds * fps) + 1) / fps
    q = np.tile(t[:, None] * rate, (1, 8)) + np.arange(8) * 0.1
    return ExpertMotion(q, np.tile([0, 0, 0, 1.0], (len(t), 1)), fps, "quadruped", name)


def _pair_reference(data: ExpertTransitions, n: int, generator: torch.Generator):
    """The pair sampler as it was before windows existed (clip by weight, t uniform in
    [0, duration - dt], q(t) and q(t + dt) interpolated), to hold history 1 to it."""
    clips = torch.multinomial(data.weights, n, replacement=True, generator=generator)
    u = torch.rand(n, generator=generator)
    s, s_next = torch.empty(n, data.state_dim), torch.empty(n, data.state_dim)
    for c in torch.unique(clips).tolist():
        rows = torch.nonzero(clips == c).flatten()
        t = u[rows] * (data.durations[c] - data.dt)
        s[rows] = data._at(c, t)
        s_next[rows] = data._at(c, t + data.dt)
    return s, s_next, data.skills[clips]


def test_history_one_samples_the_expert_pairs_bit_for_bit():
    motions = [_ramp_clip(30.0, rate=0.7), _ramp_clip(120.0, rate=-1.3, name="other")]
    data = ExpertTransitions(motions, 0.02, weights=[2.0, 1.0])
    s, s_next, skill = data.sample_labeled(1000, torch.Generator().manual_seed(3))
    r_s, r_next, r_skill = _pair_reference(data, 1000, torch.Generator().manual_seed(3))
    assert torch.equal(s, r_s) and torch.equal(s_next, r_next) and torch.equal(skill, r_skill)


def test_history_one_builds_the_pair_input_bit_for_bit():
    disc = Discriminator(8, (16,), frames=2)
    disc.normalizer.train()
    disc.update_normalization(torch.randn(500, 8) * 0.4 + 0.2)
    s, s_next = torch.randn(64, 8), torch.randn(64, 8)
    x = disc.normalize(s, s_next)
    assert torch.equal(x, torch.cat([disc.normalizer(s), disc.normalizer(s_next)], dim=-1))
    torch.manual_seed(5)
    default = Discriminator(8, (16,))
    torch.manual_seed(5)
    explicit = Discriminator(8, (16,), frames=2)
    for a, b in zip(default.state_dict().values(), explicit.state_dict().values(), strict=True):
        assert torch.equal(a, b)  # same network: H = 1 is the default's input width


def test_expert_windows_are_consecutive_policy_steps_at_any_clip_rate():
    dt, h = 0.02, 4
    for fps in (30.0, 50.0, 200.0):
        data = ExpertTransitions([_ramp_clip(fps, rate=1.5)], dt, history=h)
        s, s_next, _ = data.sample_labeled(300, torch.Generator().manual_seed(0))
        assert s.shape == (300, h * 8) and s_next.shape == (300, 8)
        frames = torch.cat([s, s_next], dim=-1).view(300, h + 1, 8)
        steps = frames[:, 1:] - frames[:, :-1]
        assert torch.allclose(steps, torch.full_like(steps, 1.5 * dt), atol=1e-5)
    with pytest.raises(ValueError, match="shorter than 4 policy steps"):
        ExpertTransitions([_ramp_clip(50.0, seconds=0.08)], dt, history=4)


def test_gradient_penalty_covers_every_frame_and_leaves_the_skill_out():
    disc = Discriminator(2, (4,), normalize=False, num_skills=2, frames=3)
    disc.mlp = torch.nn.Sequential(torch.nn.Linear(8, 1))
    weights = [1.0, -2.0, 0.5, 3.0, -1.5, 2.5, 7.0, -7.0]
    with torch.no_grad():
        disc.head.weight.copy_(torch.tensor([weights]))
    x = disc.normalize(torch.randn(10, 4), torch.randn(10, 2), torch.tensor([0, 1] * 5))
    assert x.shape == (10, 8)
    expected = sum(w * w for w in weights[:6])
    assert abs(disc.gradient_penalty(x).item() - expected) < 1e-4


def test_replay_keeps_windows_and_refuses_another_history():
    ring = TransitionReplay(4, 2, history=3)
    ring.insert(torch.arange(12.0).view(2, 6), torch.ones(2, 2))
    s, s_next = ring.sample(5, torch.Generator().manual_seed(0))
    assert s.shape == (5, 6) and s_next.shape == (5, 2)
    with pytest.raises(InputError, match="amp.history differs"):
        TransitionReplay(4, 2, history=1).load_state_dict(ring.state_dict())


def test_history_is_set_from_the_command_line_and_checked():
    assert with_overrides(preset(), ["amp.history=3"]).amp.history == 3
    assert preset().amp.history == 1 and preset("smsl", "paper").amp.history == 1
    with pytest.raises(InputError, match=r"--set amp.history=0: amp.history must be an integer >= 1"):
        with_overrides(preset(), ["amp.history=0"])


@pytest.fixture(scope="module")
def motions(tmp_path_factory):
    return synthetic_motions(tmp_path_factory.mktemp("clips"))


def _runner(motions, history: int):
    cfg = preset("smsl", "cpu")
    # 6-step episodes: every environment restarts inside the rollout below
    env = dataclasses.replace(cfg.env, num_envs=4, commands=CommandConfig(episode_steps=6, switch_step=3))
    amp = dataclasses.replace(cfg.amp, mini_batch_size=32, replay_size=256, history=history)
    return build_runner(dataclasses.replace(cfg, env=env, amp=amp), motions)


def _rollout(runner, steps: int):
    """Steps the algorithm as OnPolicyRunner does; returns the discriminator's (s, s') per step,
    each step's observed s, s' and dones."""
    alg, env = runner.alg, runner.env
    seen, record = [], []
    forward = alg.discriminator.forward

    def spy(s, s_next, skill=None):
        seen.append((s.clone(), s_next.clone()))
        return forward(s, s_next, skill)

    alg.discriminator.forward = spy
    obs = env.get_observations()
    with torch.inference_mode():
        for _ in range(steps):
            actions = alg.act(obs)
            s = alg.transition.observations["amp"].clone()
            obs, rewards, dones, extras = env.step(actions)
            record.append((s, extras["next_obs"]["amp"].clone(), dones.bool().clone()))
            alg.process_env_step(obs, rewards, dones, extras)
    alg.discriminator.forward = forward
    return seen, record


def test_history_one_scores_the_observed_pair(motions):
    runner = _runner(motions, 1)
    seen, record = _rollout(runner, 8)
    for (s_in, next_in), (s, s_next, _) in zip(seen, record, strict=True):
        assert torch.equal(s_in, s) and torch.equal(next_in, s_next)
    assert runner.alg.replay.size == 8 * 4  # every transition


def test_policy_windows_hold_the_episode_s_last_frames(motions):
    h = 3
    runner = _runner(motions, h)
    seen, record = _rollout(runner, 14)
    frames = [[] for _ in range(4)]  # per env: this episode's frames so far
    full = 0
    for (s_in, next_in), (s, s_next, dones) in zip(seen, record, strict=True):
        assert s_in.shape == (4, h * 8) and torch.equal(next_in, s_next)
        for i in range(4):
            if not frames[i]:
                frames[i] = [s[i]]
            past = frames[i][-h:]
            past = [past[0]] * (h - len(past)) + past  # a young episode repeats its first frame
            assert torch.equal(s_in[i], torch.cat(past)), (i, len(frames[i]))
            frames[i].append(s_next[i])
            full += len(frames[i]) >= h + 1
            if dones[i]:
                frames[i] = []
    assert runner.alg.replay.size == full > 0  # only windows of real frames are replayed
    assert full < 14 * 4  # and the young ones were left out
    stats = runner.alg.update_discriminator(runner.alg.storage.observations["amp"].flatten(0, 1)[:56])
    assert np.isfinite(stats["discriminator"]) and np.isfinite(stats["grad_penalty"])


def test_the_cassi_baseline_refuses_windows(motions):
    cfg = preset("cassi-pos", "cpu")
    cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, num_envs=2),
                              amp=dataclasses.replace(cfg.amp, history=2))
    with pytest.raises(InputError, match="amp.history must be 1"):
        build_runner(cfg, motions)


def test_a_checkpoint_of_another_history_is_refused_by_name(motions):
    saved = _runner(motions, 1).alg.save()
    other = _runner(motions, 2).alg
    with pytest.raises(InputError, match="amp.history"):
        other.load(saved, None, strict=True)
    same = _runner(motions, 2).alg
    same.load(other.save(), None, strict=True)  # the same history loads
