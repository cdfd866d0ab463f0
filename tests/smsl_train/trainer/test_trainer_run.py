"""The trainer on the real env with generated clips: end-to-end CLI, checkpoints, terminal
transitions, STA resets, Ctrl-C, learning, and the benchmark's output format."""

import contextlib
import dataclasses
import io
import json
import os
import re
import signal
import statistics
import subprocess
import sys

import cv2
import numpy as np
import pytest
import torch
from conftest import REPO
from train_helpers import MemoryWriter

from dataset_tools.files import InputError
from smsl_train.cli import main as cli_main
from smsl_train.env import BIPED, SKILLS
from smsl_train.env.config import CommandConfig
from smsl_train.env.observations import gait_clock
from smsl_train.env.resets import SOURCE_STATE_SAMPLER
from smsl_train.trainer.checkpoint_file import read_checkpoint
from smsl_train.trainer.config import AmpConfig, preset, with_overrides
from smsl_train.trainer.discriminator import style_reward
from smsl_train.trainer.runner import build_runner, load_actor, load_motions, read_run_config, train
from smsl_train.trainer.synthetic_clips import write_synthetic_clips

LINE = re.compile(r"^[\w.-]+: [\d,.]+ [\w/%]+ \(reference: .+\)$")


@pytest.fixture(scope="module")
def clip_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("clips")
    write_synthetic_clips(folder)
    return folder


@pytest.fixture(scope="module")
def motions(clip_dir):
    return load_motions(sorted(clip_dir.glob("*.mcap")))


def small_cfg(name="smsl", num_envs=16, steps=8, episode=40, **changes):
    cfg = preset(name, "cpu")
    env = dataclasses.replace(cfg.env, num_envs=num_envs,
                              commands=CommandConfig(episode_steps=episode, switch_step=episode // 2))
    amp = dataclasses.replace(cfg.amp, mini_batch_size=256, replay_size=4096)
    return dataclasses.replace(cfg, env=env, amp=amp, ppo=dataclasses.replace(cfg.ppo, num_steps_per_env=steps),
                               save_interval=1, **changes)


def quiet_learn(runner, iterations):
    runner.cfg["logger"] = {"class_name": MemoryWriter}
    with contextlib.redirect_stdout(io.StringIO()):
        runner.learn(iterations)
    return MemoryWriter.scalars


def test_cli_train_resume_export_play_end_to_end(tmp_path, clip_dir):
    run = tmp_path / "run"
    with contextlib.redirect_stdout(io.StringIO()):
        rc = cli_main(["train", "--motions", str(clip_dir), "--num-envs", "16", "--iterations", "2",
                       "--out", str(run), "--save-interval", "1", "--set", "env.rewards.w_biped_velocity=2.5"])
    assert rc == 0
    assert (run / "model_0.pt").is_file() and (run / "model_1.pt").is_file()
    assert list(run.glob("events.out.tfevents.*"))  # TensorBoard
    cfg, paths = read_run_config(run)
    assert cfg.name == "smsl" and cfg.env.num_envs == 16 and len(paths) == 2
    assert cfg.env.rewards.w_biped_velocity == 2.5  # --set reaches the run's config.json

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert cli_main(["resume", str(run), "--iterations", "1"]) == 0
    # a new stage with a changed config goes to its own folder; the run's config.json is kept
    stage = tmp_path / "stage"
    with contextlib.redirect_stdout(io.StringIO()):
        assert cli_main(["resume", str(run), "--checkpoint", str(run / "model_1.pt"), "--iterations", "1", "--set",
                         "env.terminations.contact_grace_penalty=0.5", "--out", str(stage)]) == 0
    staged, _ = read_run_config(stage)
    assert staged.env.terminations.contact_grace_penalty == 0.5 and (stage / "model_2.pt").is_file()
    assert json.loads((stage / "config.json").read_text())["parent_checkpoint"] == str((run / "model_1.pt").resolve())
    assert read_run_config(run)[0].env.terminations.contact_grace_penalty == 1.0  # the preset's, kept
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert cli_main(["resume", str(run), "--iterations", "1", "--set", "seed=1"]) == 2  # --set needs --out
    assert "give --out" in err.getvalue() and len(err.getvalue().strip().splitlines()) == 1
    assert "continuing at iteration 2" in out.getvalue() and (run / "model_2.pt").is_file()
    assert read_checkpoint(run / "model_2.pt")["iter"] == 2  # weights_only=True reads what train() wrote

    with contextlib.redirect_stdout(io.StringIO()):
        assert cli_main(["export", str(run), "--out", str(tmp_path / "exp")]) == 0
    exp = tmp_path / "exp"
    assert {p.name for p in exp.iterdir()} == {"policy.pt", "policy.onnx", "policy.json"}
    # the exported models reproduce the in-Python actor on real observations
    import onnxruntime as ort
    from tensordict import TensorDict

    from smsl_train.env import SkillEnv
    from smsl_train.trainer.export import load_metadata

    env = SkillEnv(dataclasses.replace(cfg.env, num_envs=32, seed=5))
    actor = load_actor(run / "model_2.pt", cfg, env)
    obs = env.get_observations()["policy"]
    with torch.no_grad():
        expected = actor(TensorDict({"policy": obs}, batch_size=[32])).numpy()
        scripted = torch.jit.load(str(exp / "policy.pt"))(obs).numpy()
    onnx = ort.InferenceSession(str(exp / "policy.onnx")).run(None, {"obs": obs.numpy()})[0]
    np.testing.assert_allclose(scripted, expected, atol=1e-6)
    np.testing.assert_allclose(onnx, expected, atol=1e-5)
    meta = load_metadata(exp / "policy.onnx")
    assert meta == load_metadata(exp / "policy.pt")
    assert meta["joint_names"][0] == "FL_HFE" and meta["action_scale"] == 0.5
    assert meta["observation_dim"] == 37  # the paper's 32 + the gyro and the gait clock of the cpu size
    assert [f["name"] for f in meta["observation_layout"]][-3:] == ["command", "base_ang_vel", "gait_clock"]
    assert meta["gait_clock_hz"] == 1.67

    mp4 = tmp_path / "play.mp4"
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert cli_main(["play", str(run), "--out", str(mp4), "--schedule", "quadruped:0.3:0.2,biped:0.0:0.2",
                         "--width", "96", "--height", "64"]) == 0
    cap = cv2.VideoCapture(str(mp4))
    frames = 0
    while cap.read()[0]:
        frames += 1
    assert frames == 21  # 20 policy steps + the first frame


def test_cli_reports_bad_input_in_one_line(tmp_path, capsys):
    assert cli_main(["train", "--motions", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("smsl-train: error: ") and "no expert clips" in err and str(tmp_path) in err
    assert len(err.splitlines()) == 1
    assert cli_main(["resume", str(tmp_path), "--iterations", "1"]) == 2
    assert "no config.json" in capsys.readouterr().err
    assert cli_main(["play", str(tmp_path), "--out", "x.mp4", "--schedule", "fly:1:1"]) == 2
    assert "unknown skill 'fly'" in capsys.readouterr().err
    assert cli_main(["resume", str(tmp_path), "--iterations", "1", "--set", "seed=1"]) == 2  # no config.json
    capsys.readouterr()
    run = tmp_path / "never"
    assert cli_main(["train", "--set", "ppo.gamma_typo=0.9", "--out", str(run)]) == 2
    err = capsys.readouterr().err.strip()
    assert "unknown key 'gamma_typo'" in err and len(err.splitlines()) == 1 and not run.exists()


def test_checkpoint_round_trip_restores_discriminator_normalisers_replay_sta_and_acsm(tmp_path, motions):
    cfg = small_cfg()
    runner = build_runner(cfg, motions, log_dir=tmp_path / "a")
    quiet_learn(runner, 2)
    path = tmp_path / "ckpt.pt"
    runner.save(str(path))
    alg = runner.alg
    assert len(alg.sta_buffer) > 0 and alg.replay.size > 0
    assert alg.discriminator.normalizer.count > 0

    other = build_runner(cfg, motions, log_dir=tmp_path / "b")
    other.load(str(path))
    new = other.alg
    for a, b in ((alg.discriminator, new.discriminator), (alg.actor, new.actor), (alg.critic, new.critic)):
        sa, sb = a.state_dict(), b.state_dict()
        assert sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)
    assert new.disc_optimizer.state_dict()["state"].keys() == alg.disc_optimizer.state_dict()["state"].keys()
    assert torch.equal(new.replay.states, alg.replay.states) and new.replay.position == alg.replay.position
    assert len(new.sta_buffer) == len(alg.sta_buffer) and new.sta_buffer.position == alg.sta_buffer.position
    for k in alg.sta_buffer.data:
        assert torch.equal(new.sta_buffer.data[k], alg.sta_buffer.data[k])
    assert torch.equal(new.acsm.probs, alg.acsm.probs) and torch.equal(new.acsm.mean_goal, alg.acsm.mean_goal)
    assert other.current_learning_iteration == runner.current_learning_iteration + 1
    assert other.env.resets.state_sampler is new.sta_buffer and other.env.commands.sampler is new.acsm


def test_raised_style_weight_is_paid_from_the_next_rollout_and_resumes(tmp_path, motions):
    cfg = small_cfg()
    cfg = dataclasses.replace(cfg, amp=dataclasses.replace(
        cfg.amp, w_style_raised=0.5, style_raise_scores=(0.0, 0.0), style_raise_patience=2))
    runner = build_runner(cfg, motions, log_dir=tmp_path / "a")
    logged = quiet_learn(runner, 3)
    assert logged["AMP/w_style"] == [0.02, 0.5, 0.5]  # the weight for the next rollout
    paid = [0.02, 0.02, 0.5]  # rollouts 1 and 2 before the raise, 3 after it
    style = np.array(logged["/reward/style"])
    np.testing.assert_allclose(logged["/reward/style_weighted"], np.array(paid) * style, rtol=1e-5)
    path = tmp_path / "ckpt.pt"
    runner.save(str(path))
    other = build_runner(cfg, motions, log_dir=tmp_path / "b")
    other.load(str(path))
    assert other.alg.style_weight.raised and other.alg.style_weight.weight == 0.5


def test_raised_switches_apply_from_the_raise_and_on_resume(tmp_path, motions):
    cfg = small_cfg()  # 40-step episodes, one switch at step 20
    cfg = dataclasses.replace(cfg, amp=dataclasses.replace(
        cfg.amp, w_style_raised=0.5, style_raise_scores=(0.0, 0.0), style_raise_patience=2, switches_raised=(10, 5)))
    runner = build_runner(cfg, motions, log_dir=tmp_path / "a")
    quiet_learn(runner, 1)
    assert not runner.alg.style_weight.raised
    assert (runner.env.cfg.commands.switch_step, runner.env.cfg.commands.switch_interval) == (20, 0)
    quiet_learn(runner, 1)  # the second iteration's scores raise the weight
    env = runner.env
    assert (env.cfg.commands.switch_step, env.cfg.commands.switch_interval) == (10, 5)
    assert env.commands.cfg is env.cfg.commands
    # the env now draws the skill at steps 10, 15, 20, ... of each episode
    calls = []
    sampler = env.commands.sampler

    class Counting:
        def sample(self, env_ids, previous, generator):
            if previous is not None:
                calls.append(int(env.episode_length_buf[env_ids[0]]))
            return sampler.sample(env_ids, previous, generator)

    env.set_skill_sampler(Counting())
    with torch.inference_mode():
        env.reset()
        for _ in range(21):
            env.step(torch.zeros(env.num_envs, env.num_actions))
    assert sorted(set(calls)) == [10, 15, 20]
    path = tmp_path / "ckpt.pt"
    runner.save(str(path))
    other = build_runner(cfg, motions, log_dir=tmp_path / "b")
    assert other.env.cfg.commands.switch_interval == 0
    other.load(str(path))
    assert (other.env.cfg.commands.switch_step, other.env.cfg.commands.switch_interval) == (10, 5)


def test_raised_smoothness_is_paid_from_the_raise_and_on_resume(tmp_path, motions):
    cfg = small_cfg()
    cfg = dataclasses.replace(cfg, amp=dataclasses.replace(
        cfg.amp, w_style_raised=0.5, style_raise_scores=(0.0, 0.0), style_raise_patience=2,
        smoothness_raised=(0.01, 2.5e-7)))
    runner = build_runner(cfg, motions, log_dir=tmp_path / "a")
    logged = quiet_learn(runner, 3)
    rewards = runner.env.cfg.rewards
    assert (rewards.w_action_rate, rewards.w_joint_acceleration) == (0.01, 2.5e-7)
    assert rewards.smoothness_skills == cfg.env.rewards.smoothness_skills
    # rollouts 1 and 2 before the raise pay nothing, rollout 3 pays both (random actions: > 0)
    assert "/penalty/action_rate" in logged and len(logged["/penalty/action_rate"]) == 1
    assert logged["/penalty/action_rate"][0] > 0 and logged["/penalty/joint_acceleration"][0] > 0
    path = tmp_path / "ckpt.pt"
    runner.save(str(path))
    other = build_runner(cfg, motions, log_dir=tmp_path / "b")
    assert other.env.cfg.rewards.w_action_rate == 0.0
    other.load(str(path))
    assert (other.env.cfg.rewards.w_action_rate, other.env.cfg.rewards.w_joint_acceleration) == (0.01, 2.5e-7)


def test_raised_gait_ramp_applies_from_the_raise(tmp_path, motions):
    cfg = small_cfg()
    cfg = dataclasses.replace(cfg, amp=dataclasses.replace(
        cfg.amp, w_style_raised=0.5, style_raise_scores=(0.0, 0.0), style_raise_patience=2,
        gait_ramp_raised=(False, True)))
    runner = build_runner(cfg, motions, log_dir=tmp_path / "a")
    quiet_learn(runner, 1)
    assert runner.env.goal_rewards.cfg.gait_ramp == (False, False)
    quiet_learn(runner, 1)  # the second iteration's scores raise the weight
    assert runner.env.goal_rewards.cfg.gait_ramp == (False, True)
    assert runner.env.cfg.rewards is runner.env.goal_rewards.cfg


def test_raised_quadruped_velocity_term_pays_from_the_raise(tmp_path, motions):
    cfg = small_cfg()
    cfg = dataclasses.replace(cfg, amp=dataclasses.replace(
        cfg.amp, w_style_raised=0.5, style_raise_scores=(0.0, 0.0), style_raise_patience=2,
        quad_velocity_extra_raised=1.5))
    runner = build_runner(cfg, motions, log_dir=tmp_path / "a")
    logged = quiet_learn(runner, 1)
    assert runner.env.cfg.rewards.w_quad_velocity_extra == 0.0 and "/reward/quad_velocity_extra" not in logged
    logged = quiet_learn(runner, 2)  # the second iteration's scores raise the weight, the third rollout pays it
    assert runner.env.cfg.rewards.w_quad_velocity_extra == 1.5
    assert len(logged["/reward/quad_velocity_extra"]) == 1 and logged["/reward/quad_velocity_extra"][0] > 0
    assert runner.env.cfg.rewards is runner.env.goal_rewards.cfg
    with pytest.raises(InputError, match="quad_velocity_extra_raised: -1.0 is negative"):
        AmpConfig(quad_velocity_extra_raised=-1.0)


def test_raised_gait_schedule_shows_the_clock_and_pays_from_the_raise(tmp_path, motions):
    cfg = small_cfg()
    cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, gait_clock_hz=1.67), amp=dataclasses.replace(
        cfg.amp, w_style_raised=0.5, style_raise_scores=(0.0, 0.0), style_raise_patience=2,
        gait_schedule_raised=0.5))
    runner = build_runner(cfg, motions, log_dir=tmp_path / "a")
    env = runner.env

    def clock_columns():
        with torch.inference_mode():
            obs = env.step(torch.zeros(env.num_envs, env.num_actions))[0]["policy"]
        return obs[:, -2:], gait_clock(env._clock_seconds(), 1.67)

    logged = quiet_learn(runner, 1)
    assert env.cfg.rewards.w_gait_schedule == 0.0 and "/reward/gait_schedule" not in logged
    seen, truth = clock_columns()
    # a random phase: unit [sin, cos], not the clock's
    assert torch.allclose(seen.norm(dim=-1), torch.ones(env.num_envs), atol=1e-5)
    assert (seen - truth).abs().max() > 0.5
    logged = quiet_learn(runner, 1)  # the second iteration's scores raise the weight
    assert env.cfg.rewards.w_gait_schedule == 0.5
    seen, truth = clock_columns()
    assert torch.allclose(seen, truth, atol=1e-6)
    logged = quiet_learn(runner, 1)
    assert len(logged["/reward/gait_schedule"]) == 1 and logged["/reward/gait_schedule"][0] >= 0
    path = tmp_path / "ckpt.pt"
    runner.save(str(path))
    other = build_runner(cfg, motions, log_dir=tmp_path / "b")
    assert not other.env.gait_clock_observed and other.env.cfg.rewards.w_gait_schedule == 0.0
    other.load(str(path))
    assert other.env.gait_clock_observed and other.env.cfg.rewards.w_gait_schedule == 0.5


def test_raised_gait_schedule_needs_the_clock_and_no_schedule_from_the_start():
    with pytest.raises(InputError, match="gait_clock_hz > 0"):  # the cpu preset's clock turned off alone
        with_overrides(preset("smsl", "cpu"), ["env.gait_clock_hz=0"])
    cfg = with_overrides(preset("smsl", "cpu"), ["amp.gait_schedule_raised=null", "env.gait_clock_hz=0"])
    with pytest.raises(InputError, match="gait_clock_hz > 0"):
        dataclasses.replace(cfg, amp=dataclasses.replace(cfg.amp, gait_schedule_raised=1.0))
    with pytest.raises(InputError, match="set one of the two"):
        with_overrides(cfg, ["env.gait_clock_hz=1.67", "env.rewards.w_gait_schedule=0.5",
                             "amp.gait_schedule_raised=1.0"])
    with pytest.raises(InputError, match="negative"):
        AmpConfig(gait_schedule_raised=-1.0)
    ok = with_overrides(cfg, ["amp.gait_schedule_raised=1.0", "env.gait_clock_hz=1.67"])
    assert ok.amp.gait_schedule_raised == 1.0


def test_raised_reward_options_need_valid_values():
    with pytest.raises(InputError, match="smoothness_raised"):
        AmpConfig(smoothness_raised=(0.01, -1.0))
    with pytest.raises(InputError, match="gait_ramp_raised"):
        AmpConfig(gait_ramp_raised=(True,))


def test_terminal_transitions_reach_the_discriminator_with_the_pre_reset_state(motions):
    cfg = small_cfg(num_envs=8, steps=6, episode=3)  # every environment times out at step 3
    runner = build_runner(cfg, motions)
    alg, env = runner.alg, runner.env
    alg.replay.position = alg.replay.size = 0
    obs = env.get_observations()
    seen, skills = [], []
    with torch.inference_mode():
        for _ in range(6):
            before = obs["amp"].clone()
            actions = alg.act(obs)
            obs, rewards, dones, extras = env.step(actions)
            seen.append((before, extras["next_obs"]["amp"].clone(), obs["amp"].clone(), dones.clone()))
            skills.append(extras["skill"].clone())
            alg.process_env_step(obs, rewards, dones, extras)
            # the per-skill style log, computed apart from the trainer
            r = style_reward(alg.discriminator(before, seen[-1][1]))
            for k, name in enumerate(SKILLS):
                mine = skills[-1] == k
                want = r[mine].mean() if mine.any() else torch.tensor(0.0)
                torch.testing.assert_close(extras["log"][f"/reward/style_{name}"], want)
    assert sum(int(d.sum()) for *_, d in seen) == 16  # two time-outs per environment
    for k, (before, true_next, returned, done) in enumerate(seen):
        rows = slice(8 * k, 8 * (k + 1))
        assert torch.equal(alg.replay.states[rows], before)
        assert torch.equal(alg.replay.next_states[rows], true_next)  # s' before the reset
        assert torch.equal(alg.replay.skills[rows], skills[k])  # each transition's commanded skill
        if done.any():
            assert not torch.allclose(true_next[done], returned[done])  # the reset moved the robot
    # the STA record keeps the same pre-reset states and marks the ends as invalid
    valid = alg.rollout_states.valid
    assert valid.sum() == 48 - 16 and not valid[2].any() and not valid[5].any()


def test_acsm_step_share_measures_half_lengths_in_training(tmp_path, motions):
    cfg = small_cfg(num_envs=32, steps=8, episode=16)
    cfg = dataclasses.replace(cfg, acsm=dataclasses.replace(cfg.acsm, step_share=True))
    runner = build_runner(cfg, motions, log_dir=tmp_path)
    logged = quiet_learn(runner, 4)
    acsm = runner.alg.acsm
    # halves last at most the 8-step half of the 16-step episode, at least one step
    assert ((acsm.half_length >= 1) & (acsm.half_length <= 8)).all()
    assert logged["ACSM/half_length_biped"][-1] == pytest.approx(float(acsm.half_length[BIPED]))
    expected = acsm.weights / acsm.half_length
    torch.testing.assert_close(acsm.probs, expected / expected.sum())


def test_per_skill_sta_threshold_and_scaled_rewards_in_training(tmp_path, motions):
    from smsl_train.env.rewards import optimal_goal_rewards
    from smsl_train.trainer.config import with_overrides

    cfg = with_overrides(small_cfg(num_envs=32, steps=8, episode=16), [
        "env.rewards.scale_to_optimum=true", "sta.threshold_per_skill=true", "env.terminations.contact_grace_s=[1.0,1.0]",
        "env.terminations.contact_grace_penalty=0.5", "amp.condition_on_skill=true",
    ])
    runner = build_runner(cfg, motions, log_dir=tmp_path)
    logged = quiet_learn(runner, 3)
    stored = runner.alg.sta_buffer.skill[: len(runner.alg.sta_buffer)]
    assert (stored == BIPED).any() and (stored != BIPED).any()  # each skill's best states enter
    assert 0 < logged["STA/share_biped"][-1] < 1
    alg = runner.alg
    assert alg.discriminator.num_skills == 2 and set(alg.replay.skills[: alg.replay.size].tolist()) == {0, 1}
    env = runner.env
    with torch.inference_mode():
        _, reward, _, extras = env.step(torch.zeros(env.num_envs, env.num_actions))
    scale = 1.0 / optimal_goal_rewards(cfg.env.rewards, env.dt)
    torch.testing.assert_close(extras["goal_paid"], extras["goal"] * scale[extras["skill"]])
    torch.testing.assert_close(reward, cfg.env.rewards.w_goal * extras["goal_paid"] - 0.5 * extras["graced_contact"])
    assert max(logged["/termination/graced_contact"]) > 0  # the grace forgave contacts, so the penalty was paid
    # the logged PPO reward is the paid goal reward plus the weighted style reward (eq. 3)
    total = np.array(logged["/reward/goal_weighted"]) + np.array(logged["/reward/style_weighted"])
    np.testing.assert_allclose(logged["/reward/total"], total, rtol=1e-4, atol=1e-6)
    assert not np.allclose(logged["/reward/goal_weighted"], logged["/reward/goal"])  # the scale is paid


def test_sta_buffer_fills_and_resets_draw_from_it(tmp_path, motions):
    runner = build_runner(small_cfg(num_envs=32, steps=8, episode=16), motions, log_dir=tmp_path)
    logged = quiet_learn(runner, 3)
    alg, env = runner.alg, runner.env
    assert len(alg.sta_buffer) > 0 and logged["STA/buffer_size"][-1] == len(alg.sta_buffer)
    assert alg.sta_buffer.draws > 0 and (env.reset_source == SOURCE_STATE_SAMPLER).any()
    assert 0.1 < statistics.mean(logged["STA/reset_share"][1:]) < 0.5  # p = 0.3 once the buffer has states
    stored = alg.sta_buffer.skill[: len(alg.sta_buffer)]
    assert logged["STA/share_biped"][-1] == pytest.approx(float((stored == BIPED).float().mean()))
    assert logged["STA/share_biped"][-1] + logged["STA/share_quadruped"][-1] == pytest.approx(1.0)
    # a reset from the buffer starts from one of its states (joint positions written as stored)
    skills = torch.ones(200, dtype=torch.long)
    states, source = env.resets.draw(skills, torch.Generator().manual_seed(0))
    from_sta = states.joint_pos[source == SOURCE_STATE_SAMPLER]
    assert 30 < len(from_sta) < 90
    stored = alg.sta_buffer.data["joint_pos"][: len(alg.sta_buffer)]
    assert all((stored == row).all(-1).any() for row in from_sta)
    for tag in ("AMP/d_expert", "AMP/d_policy", "AMP/gradient_penalty", "/reward/style", "STA/mean_mu",
                "ACSM/weight_biped", "ACSM/probability_quadruped", "Perf/discriminator_update_time"):
        assert tag in logged and np.isfinite(logged[tag]).all(), tag


def _raise_keyboard_interrupt():
    raise KeyboardInterrupt


@pytest.mark.parametrize("stop", ["ctrl_c", "sigterm"])
def test_ctrl_c_or_sigterm_saves_a_checkpoint_that_resumes(tmp_path, motions, stop):
    runner = build_runner(small_cfg(), motions, log_dir=tmp_path)
    step = runner.env.step
    calls = [0]
    # Ctrl-C raises KeyboardInterrupt; SIGTERM is a real signal to this process
    interrupt = _raise_keyboard_interrupt if stop == "ctrl_c" else (lambda: os.kill(os.getpid(), signal.SIGTERM))

    def interrupted_step(actions):
        calls[0] += 1
        if calls[0] == 20:  # inside the third iteration's rollout
            interrupt()
        return step(actions)

    runner.env.step = interrupted_step
    runner.cfg["logger"] = {"class_name": MemoryWriter}
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(KeyboardInterrupt), contextlib.redirect_stdout(io.StringIO()):
        train(runner, 5)
    assert signal.getsignal(signal.SIGTERM) == before  # the handler is put back
    saved = tmp_path / "model_1_interrupted.pt"
    assert saved.is_file()
    again = build_runner(small_cfg(), motions, log_dir=tmp_path / "again")
    again.load(str(saved))
    assert again.current_learning_iteration == 2


def test_time_limit_stops_after_the_iteration_that_passes_it_and_saves(tmp_path, motions):
    runner = build_runner(small_cfg(), motions, log_dir=tmp_path)
    runner.cfg["logger"] = {"class_name": MemoryWriter}
    with contextlib.redirect_stdout(io.StringIO()):
        last = train(runner, 50, time_limit_s=0.0)  # the budget is gone once the first iteration ends
    assert last == tmp_path / "model_0.pt" and last.is_file()
    assert runner.logger.deadline is None
    again = build_runner(small_cfg(), motions, log_dir=tmp_path / "again")
    again.load(str(last))
    assert again.current_learning_iteration == 1


@pytest.mark.slow  # minutes of training / rendering; make test-all runs it
def test_short_training_run_learns_to_stay_up(tmp_path, motions):
    """PPO + AMP + STA + ACSM from a random policy: episodes (falls end them) get longer."""
    runner = build_runner(small_cfg(num_envs=96, steps=24, episode=200), motions, log_dir=tmp_path)
    logged = quiet_learn(runner, 20)
    falls = logged["/termination/contact"]  # fraction of the environments falling per step
    lengths = logged["Train/mean_episode_length"]
    # measured (seed 0, cpu preset of 2026-12-17 with ReLU): falls 0.017 (max of the first 3) -> 0.0077, lengths 19.3 -> 59.8
    assert statistics.mean(falls[-3:]) < 0.6 * max(falls[:3]), falls
    assert statistics.mean(lengths[-3:]) > 2.0 * lengths[0], lengths
    assert logged["AMP/d_expert"][-1] > logged["AMP/d_policy"][-1]  # the discriminator tells them apart


def test_trainer_benchmark_runs_and_reports_its_reference():
    proc = subprocess.run(
        [sys.executable, str(REPO / "bench" / "bench_trainer.py"), "--envs", "32", "--iterations", "1",
         "--warmup", "1", "--steps-per-env", "4"],
        capture_output=True, text=True, timeout=180, cwd=REPO,
    )
    assert proc.returncode == 0, proc.stderr
    lines = [line for line in proc.stdout.strip().splitlines() if line.startswith("trainer_")]
    assert len(lines) == 7 and all(LINE.match(line) for line in lines), lines
    assert lines[0].startswith("trainer_steps_per_s_smsl_32envs:")
