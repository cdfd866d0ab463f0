"""The Cassi baseline (smsl_train/cassi): its skill reward and bonus, the skill classifier, the
skill variable z in the env, the discriminator's features, and a short training of each preset."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch
from conftest import REPO

from dataset_tools.files import InputError
from smsl_train.cassi.config import CassiConfig
from smsl_train.cassi.env import CassiEnv
from smsl_train.cassi.features import feature_columns
from smsl_train.cassi.presets import CASSI_PRESETS
from smsl_train.cassi.skills import (
    SkillClassifierEnsemble,
    SkillWindowBuffers,
    disdain_bonus,
    fit_classifiers,
    skill_reward,
)
from smsl_train.env.commands import FixedSkillSampler
from smsl_train.env.config import QUADRUPED
from smsl_train.trainer.config import preset
from smsl_train.trainer.runner import build_runner, find_motions, load_motions, train

CASSI_MOTIONS = REPO / "motions" / "cassi"


def _fixed_output_ensemble(probs: list[list[float]], input_dim: int = 6) -> SkillClassifierEnsemble:
    """An ensemble whose member m outputs probs[m] for every input: last layer weights 0, bias log p."""
    ens = SkillClassifierEnsemble(input_dim, len(probs[0]), members=len(probs), hidden_dims=(4,))
    with torch.no_grad():
        for member, p in zip(ens.members, probs, strict=True):
            member[-1].weight.zero_()
            member[-1].bias.copy_(torch.log(torch.tensor(p)))
    return ens


def test_skill_reward_and_disdain_bonus_equal_a_hand_computation():
    # Two members, K = 3. Sample 1 (z = 0): q_1 = (0.7, 0.2, 0.1), q_2 = (0.5, 0.3, 0.2): mean
    # q(z) = 0.6, r^S = log 0.6 - log(1/3) = log 1.8. Bonus: H(0.6, 0.25, 0.15) = 0.937637,
    # H(q_1) = 0.801819, H(q_2) = 1.029653, so 0.937637 - 0.915736 = 0.021901.
    ens = _fixed_output_ensemble([[0.7, 0.2, 0.1], [0.5, 0.3, 0.2]])
    probs = ens.probabilities(torch.randn(5, 6))
    assert probs.shape == (2, 5, 3)
    z = torch.zeros(5, dtype=torch.long)
    assert skill_reward(probs, z) == pytest.approx(torch.full((5,), math.log(1.8)), abs=1e-6)
    assert disdain_bonus(probs) == pytest.approx(torch.full((5,), 0.021901), abs=1e-6)
    # Sample 2 (z = 0): q_1 = (0.1, 0.1, 0.8), q_2 = (0.3, 0.5, 0.2): mean q(z) = 0.2 < 1/K, so r^S
    # is clipped to 0; the members disagree more: H(0.2, 0.3, 0.5) - mean H = 0.195311.
    ens = _fixed_output_ensemble([[0.1, 0.1, 0.8], [0.3, 0.5, 0.2]])
    probs = ens.probabilities(torch.randn(3, 6))
    assert skill_reward(probs, torch.zeros(3, dtype=torch.long)).abs().max() == 0.0
    assert disdain_bonus(probs) == pytest.approx(torch.full((3,), 0.195311), abs=1e-6)
    # z = 2 on the same outputs: mean q(z) = 0.5, r^S = log 1.5
    assert skill_reward(probs, torch.full((3,), 2)) == pytest.approx(torch.full((3,), math.log(1.5)), abs=1e-6)


def _synthetic_windows(gait: int, n: int, gen: torch.Generator, window: int = 8, dim: int = 12) -> torch.Tensor:
    """Windows of two synthetic gaits of 8 joints + 4 quaternion columns at 50 Hz: gait 0 a 2 Hz
    trot-like pattern (diagonal legs in phase), gait 1 a 1.25 Hz pattern with the legs a
    quarter cycle apart; random start phase, amplitude 0.3 rad, noise 0.05 rad."""
    t = torch.arange(window) / 50.0
    freq = (2.0, 1.25)[gait]
    legs = torch.tensor([[0.0, 0.5, 0.5, 0.0], [0.0, 0.25, 0.5, 0.75]][gait])
    start = torch.rand(n, 1, 1, generator=gen)
    phase = 2 * torch.pi * (freq * t[None, :, None] + legs[None, None, :] + start)  # (n, W, 4)
    hfe = 0.8 + 0.3 * torch.sin(phase)
    kfe = -1.6 + 0.3 * torch.sin(phase + 1.0)
    joints = torch.stack((hfe, kfe), dim=-1).flatten(2)  # (n, W, 8)
    quat = torch.tensor([0.0, 0.0, 0.0, 1.0]).expand(n, window, 4)
    x = torch.cat((joints, quat), dim=-1) + 0.05 * torch.randn(n, window, dim, generator=gen)
    return x.flatten(1)


@pytest.fixture
def one_torch_thread():
    """Small networks on a shared 2-core machine: one thread (two spinning OpenMP workers made
    this test's training ~25x slower while other processes ran)."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


def test_classifier_ensemble_separates_two_synthetic_gaits(one_torch_thread):
    gen = torch.Generator().manual_seed(0)
    torch.manual_seed(0)
    c = CassiConfig(num_skills=2)
    ens = SkillClassifierEnsemble(8 * 12, 2, c.ensemble_size, c.classifier_hidden_dims)
    optimizers = [torch.optim.Adam(m.parameters(), lr=1e-3, weight_decay=c.classifier_weight_decay)
                  for m in ens.members]
    buffers = SkillWindowBuffers(2, 5000, 8 * 12)
    for gait in (0, 1):
        buffers.insert(_synthetic_windows(gait, 4000, gen), torch.full((4000,), gait))
    before = [len(buffers)]
    fit_classifiers(ens, optimizers, buffers, steps=60, batch=256, generator=gen)
    test = torch.cat([_synthetic_windows(g, 500, gen) for g in (0, 1)])
    labels = torch.cat([torch.full((500,), g) for g in (0, 1)])
    probs = ens.probabilities(test)
    accuracy = (probs.mean(0).argmax(-1) == labels).float().mean().item()
    assert before == [8000] and accuracy > 0.95
    member_accuracy = (probs.argmax(-1) == labels).float().mean(1)
    assert (member_accuracy > 0.9).all()
    # a skill the classifier recognises earns the skill reward; the other gait's z does not
    r = skill_reward(probs, labels)
    assert r.mean() > 0.5 * math.log(2) and skill_reward(probs, 1 - labels).mean() < 0.05


def test_class_balanced_batches_draw_every_skill_equally():
    buffers = SkillWindowBuffers(3, capacity=100, window_dim=2)
    buffers.insert(torch.zeros(250, 2), torch.zeros(250, dtype=torch.long))  # ring: keeps the last 100
    buffers.insert(torch.ones(5, 2), torch.full((5,), 2))
    assert buffers.size == [100, 0, 5]
    x, y = buffers.sample_balanced(60, torch.Generator().manual_seed(1))
    assert (y == 0).sum() == 30 and (y == 2).sum() == 30 and (x[y == 2] == 1).all()


@pytest.mark.parametrize("size", ("cpu", "paper"))
@pytest.mark.parametrize("name", CASSI_PRESETS)
def test_cassi_presets_and_config_round_trip(name, size):
    from smsl_train.trainer.config import from_dict, to_dict, with_overrides

    cfg = preset(name, size)
    assert from_dict(to_dict(cfg)) == cfg and cfg.cassi.enabled and cfg.name == name
    assert cfg.env.num_envs == (4096 if size == "paper" else 1024)
    assert cfg.sta.enabled == (name == "cassi-sta") and not cfg.acsm.enabled
    resets = cfg.env.resets
    assert resets.p_random == 0.15 and resets.p_state_sampler == (0.15 if name == "cassi-sta" else 0.0)
    assert cfg.amp.w_style == 0.02 and cfg.env.rewards.w_goal == 0.02  # 1 x Cassi's 0.02 reward scale
    assert cfg.env.rewards.w_quad_gait == 0 and cfg.env.rewards.w_foot_lift == 0  # v_x tracking only
    assert cfg.cassi.num_skills == 6 and cfg.cassi.window == 8 and cfg.cassi.ensemble_size == 5
    assert (cfg.cassi.w_skill, cfg.cassi.w_disdain) == (1.0, 10.0)
    assert cfg.env.commands.velocity_range == (0.0, 1.0)
    if size == "paper":
        assert cfg.amp.hidden_dims == (512, 256) and cfg.cassi.classifier_mini_batches == 80
        assert cfg.ppo.activation == "elu" and cfg.time_limit_min is None
    assert with_overrides(cfg, ["cassi.w_disdain=5"]).cassi.w_disdain == 5
    with pytest.raises(InputError, match="cassi.features must be one of"):  # one line, exit 2 in the CLI
        with_overrides(cfg, ["cassi.features=vel"])


@pytest.fixture(scope="module")
def cassi_motions():
    return load_motions(find_motions(CASSI_MOTIONS), unlabelled=True)


def test_z_is_held_through_an_episode_and_drawn_again_at_reset(cassi_motions):
    cfg = preset("cassi", "cpu").env
    cfg = dataclasses.replace(cfg, num_envs=32, commands=dataclasses.replace(cfg.commands, episode_steps=25))
    env = CassiEnv(cfg, CassiConfig(enabled=True), expert=cassi_motions)
    assert isinstance(env.commands.sampler, FixedSkillSampler)
    gen = torch.Generator().manual_seed(0)
    obs = env.get_observations()
    z_prev = env.latent.clone()
    assert torch.equal(obs["policy"][:, -6:].argmax(-1), z_prev) and torch.equal(obs["policy"][:, -6:].sum(-1),
                                                                                  torch.ones(32))
    resets, changed = 0, 0
    for _ in range(80):
        obs, _, dones, extras = env.step(0.3 * torch.randn(32, env.num_actions, generator=gen))
        assert torch.equal(extras["latent"], z_prev)  # the step's z: the episode's
        assert (extras["skill"] == QUADRUPED).all()
        held = ~dones.bool()
        assert torch.equal(env.latent[held], z_prev[held])  # no change inside an episode
        resets += int(dones.sum())
        changed += int((env.latent[~held] != z_prev[~held]).sum())
        assert torch.equal(obs["policy"][:, -6:].argmax(-1), env.latent)  # the observation shows the new z
        assert torch.equal(obs["critic"][:, -6:].argmax(-1), env.latent)
        z_prev = env.latent.clone()
    assert resets >= 64  # every env reset at least twice (25-step episodes)
    assert changed / resets == pytest.approx(5 / 6, abs=0.12)  # uniform over K = 6 at each reset
    v = env.commands.velocity
    assert ((v == 0) | (v >= 0.2)).all() and (v <= 1.0).all()  # Cassi's command deadzone


@pytest.mark.parametrize("name", CASSI_PRESETS)
def test_discriminator_features_by_preset(name, cassi_motions):
    cfg = preset(name, "cpu")
    columns = feature_columns(cfg.cassi.features)
    env = CassiEnv(dataclasses.replace(cfg.env, num_envs=4), cfg.cassi, expert=cassi_motions)
    phi = env.get_observations()["amp"]
    assert phi.shape == (4, len(columns))
    state = env.robot_state()
    col = {n: i for i, n in enumerate(columns)}
    joint_cols = [col[f"joint_pos_{j}"] for j in env.robot.joint_names]
    assert torch.allclose(phi[:, joint_cols], state.joint_pos)
    if name == "cassi":
        assert cfg.cassi.features == "full" and len(columns) == 26
        assert torch.allclose(phi[:, [col[f"joint_vel_{j}"] for j in env.robot.joint_names]], state.joint_vel)
        assert torch.allclose(phi[:, col["base_height"]], state.base_height)
        assert any("vel" in c for c in columns)
    else:
        assert cfg.cassi.features == "pos" and not cfg.cassi.expert_velocities
        assert not any("vel" in c or "height" in c for c in columns)  # no velocity columns, by name
        assert columns[-4:] == ("base_quat_x", "base_quat_y", "base_quat_z", "base_quat_w")
        quat = phi[:, -4:]
        assert torch.allclose(quat.norm(dim=-1), torch.ones(4), atol=1e-5) and (quat[:, 3] >= 0).all()
        # the heading is removed: roll and pitch only (no z component of a level-start body's yaw)
        assert quat[:, 2].abs().max() < 0.1
        # the pos dataset has no velocities: expert resets start at rest
        src = env.resets.expert
        assert src.joint_vel.abs().max() == 0 and src.base_lin_vel.abs().max() == 0


def test_full_expert_resets_carry_the_playback_velocities(cassi_motions):
    cfg = preset("cassi", "cpu")
    env = CassiEnv(dataclasses.replace(cfg.env, num_envs=2), cfg.cassi, expert=cassi_motions)
    src = env.resets.expert
    assert src.joint_vel.abs().max() > 1.0 and src.base_lin_vel[:, 0].mean() > 0.1  # the gaits walk forward


@pytest.mark.parametrize("name", CASSI_PRESETS)
def test_two_iterations_of_each_variant_write_a_checkpoint(name, cassi_motions, tmp_path):
    cfg = preset(name, "cpu")
    env = dataclasses.replace(cfg.env, num_envs=8)
    cfg = dataclasses.replace(
        cfg, env=env, save_interval=1, update_threads=1,
        ppo=dataclasses.replace(cfg.ppo, num_steps_per_env=12),
        amp=dataclasses.replace(cfg.amp, mini_batch_size=128, num_mini_batches=2, replay_size=2048),
        cassi=dataclasses.replace(cfg.cassi, classifier_mini_batches=2, classifier_batch_size=60,
                                  buffer_size_per_skill=500),
    )
    paths = find_motions(CASSI_MOTIONS)
    runner = build_runner(cfg, cassi_motions, log_dir=tmp_path, motion_paths=paths)
    last = train(runner, 2)
    assert last == tmp_path / "model_1.pt" and last.is_file()
    data = torch.load(last, weights_only=False)
    assert "skill_classifier_state_dict" in data and "discriminator_state_dict" in data
    stats = runner.alg.iteration_stats
    assert 0 <= stats["Cassi/classifier_accuracy"] <= 1 and np.isfinite(stats["Cassi/skill_reward"])
    assert ("sta_buffer" in data) == (name == "cassi-sta")
    # the discriminator compares the preset's phi
    assert runner.alg.discriminator.state_dim == len(feature_columns(cfg.cassi.features))
    # resume: a new runner loads the checkpoint
    again = build_runner(cfg, cassi_motions)
    again.load(str(last))
    assert again.current_learning_iteration == 2


def test_best_command_skips_commands_without_trajectories():
    """A z whose agents all fell has no DTW (NaN row): the nearest command of a clip is another z."""
    from smsl_train.eval.dtw import correspondence

    a, b = np.zeros((5, 2)), np.ones((5, 2))
    corr = correspondence([[], [a + 0.1], [b]], [a, b], ["z=0", "z=1", "z=2"], ["A", "B"])
    assert corr.best_command == [1, 2] and corr.best_clip == [-1, 0, 1]


def test_experiment_sta_writes_the_report_at_a_tiny_size(tmp_path):
    from smsl_train.cli import main

    out = tmp_path / "sta"
    rc = main(["experiment", "sta", "--out", str(out), "--presets", "cassi-pos", "cassi-sta", "--iterations", "1",
               "--num-envs", "4", "--agents", "1", "--steps", "12", "--dtw-agents", "1", "--dtw-steps", "6",
               "--terrains", "flat"])
    assert rc == 0
    import json

    report = json.loads((out / "report.json").read_text())
    assert set(report["presets"]) == {"cassi-pos", "cassi-sta"}
    surv = np.array(report["presets"]["cassi-sta"]["survival_flat"]["mean"])
    assert surv.shape == (6, 6) and ((surv >= 0) & (surv <= 1)).all()
    dtw = np.array(report["presets"]["cassi-pos"]["correspondence"]["mean_dtw"], dtype=float)
    assert dtw.shape == (6, 6)
    assert set(report["presets"]["cassi-pos"]["noise_dtw"]) == {"clean", "joint_pos_0.3", "joint_vel_0.5", "both"}
    text = (out / "report.md").read_text()
    assert "## Survival on flat (Figure 5)" in text and "STA raises cassi-pos survival" in text
    for name in ("survival_flat.png", "correspondence.png", "training_curves.png"):
        assert (out / "figures" / name).stat().st_size > 5_000
    assert "## Training curves" in text and "1 iterations each, 4 environments" in text.splitlines()[2]
    assert report["iterations"] == {"cassi-pos": [1], "cassi-sta": [1]}
    logs = json.loads((out / "runs" / "cassi-pos-seed0" / "cassi_eval.json").read_text())["training_logs"]
    assert logs["Train/mean_episode_length"]["iterations"] == [0] and "Cassi/classifier_accuracy" in logs
    for preset_name in ("cassi-pos", "cassi-sta"):
        assert (out / "runs" / f"{preset_name}-seed0" / "model_0.pt").is_file()
        assert json.loads((out / "runs" / f"{preset_name}-seed0" / "cassi_eval.json").read_text())["preset"] == preset_name
    # a trained run evaluated on its own (--runs), and the SMSL evaluation refusing it in one line
    again = tmp_path / "again"
    rc = main(["experiment", "sta", "--out", str(again), "--runs", str(out / "runs" / "cassi-sta-seed0"), "--agents", "1",
               "--steps", "12", "--dtw-agents", "1", "--dtw-steps", "6", "--terrains", "flat"])
    assert rc == 0 and set(json.loads((again / "report.json").read_text())["presets"]) == {"cassi-sta"}
    assert main(["eval", str(out / "runs" / "cassi-sta-seed0")]) == 2


def test_experiment_sta_reuses_an_evaluation_of_the_same_checkpoint_and_settings(tmp_path, monkeypatch):
    import json

    import smsl_train.cassi.experiment as experiment
    from smsl_train.cassi.config import CassiEvalConfig
    from smsl_train.cli import main

    run = tmp_path / "run"
    assert main(["train", "--preset", "cassi-pos", "--iterations", "1", "--num-envs", "4", "--out", str(run)]) == 0
    small = ["--agents", "1", "--steps", "12", "--dtw-agents", "1", "--dtw-steps", "6", "--terrains", "flat"]
    assert main(["experiment", "sta", "--out", str(tmp_path / "a"), "--runs", str(run), *small]) == 0
    first = json.loads((run / "cassi_eval.json").read_text())
    assert first["evaluation"]["agents"] == 1 and len(first["checkpoint_sha256"]) == 64

    def evaluated(*args, **kwargs):
        raise AssertionError("evaluated again")

    monkeypatch.setattr(experiment, "evaluate_cassi", evaluated)
    assert main(["experiment", "sta", "--out", str(tmp_path / "b"), "--runs", str(run), "--reuse", *small]) == 0
    assert (tmp_path / "b" / "report.md").read_text().splitlines()[2] == (tmp_path / "a" / "report.md").read_text().splitlines()[2]
    cfg = CassiEvalConfig(agents=2, steps=12, switch_step=6, dtw_agents=1, dtw_steps=6, terrains=("flat",))
    with pytest.raises(AssertionError, match="evaluated again"):  # other settings: evaluated afresh
        experiment.evaluate_run(run, cfg, reuse=True)


def test_heading_free_quaternion_forgets_the_yaw_and_keeps_roll_and_pitch():
    from smsl_train.cassi.features import heading_free_quat
    from smsl_train.env.rotations import quat_mul, yaw_quat

    gen = torch.Generator().manual_seed(3)
    half = 0.5 * (torch.rand(64, 2, generator=gen) - 0.5)  # roll, pitch up to +-0.25 rad
    roll = torch.stack((torch.cos(half[:, 0]), torch.sin(half[:, 0]), torch.zeros(64), torch.zeros(64)), -1)
    pitch = torch.stack((torch.cos(half[:, 1]), torch.zeros(64), torch.sin(half[:, 1]), torch.zeros(64)), -1)
    level_heading = quat_mul(roll, pitch)  # wxyz: the base y axis has no x part, heading +x
    yawed = quat_mul(yaw_quat(2 * torch.pi * torch.rand(64, generator=gen)), level_heading)
    assert torch.allclose(heading_free_quat(yawed), heading_free_quat(level_heading), atol=1e-5)
    assert torch.allclose(heading_free_quat(level_heading), level_heading * torch.sign(level_heading[:, :1]), atol=1e-5)
