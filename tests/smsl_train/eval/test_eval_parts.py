"""Evaluation parts with known answers: DTW against hand-computed values, the correspondence on
synthetic trajectories, velocity targets, samplers, aggregation."""

from __future__ import annotations

import itertools
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from smsl_train.env import BIPED, QUADRUPED
from smsl_train.env.commands import is_switch
from smsl_train.env.config import CommandConfig, EnvConfig
from smsl_train.eval.ablation import aggregate
from smsl_train.eval.dtw import correspondence, dtw_distance, resample
from smsl_train.eval.rollout import PerEnvSkillSampler, velocity_target
from smsl_train.eval.survival import SurvivalResult, eval_env_config, steady_mask, tracking_line


def dtw_by_hand(a: np.ndarray, b: np.ndarray) -> float:
    """The textbook recursion D(i, j) = d(i, j)^2 + min(D(i-1, j), D(i, j-1), D(i-1, j-1))."""
    n, m = len(a), len(b)
    d = np.full((n + 1, m + 1), np.inf)
    d[0, 0] = 0.0
    for i, j in itertools.product(range(1, n + 1), range(1, m + 1)):
        cost = float(np.sum((a[i - 1] - b[j - 1]) ** 2))
        d[i, j] = cost + min(d[i - 1, j], d[i, j - 1], d[i - 1, j - 1])
    return float(np.sqrt(d[n, m]))


def test_dtw_on_small_sequences_computed_by_hand():
    # [0, 1, 2] vs [0, 2]: best path (0,0) (1,0) (2,1) costs 0 + 1 + 0 -> sqrt(1)
    assert dtw_distance(np.array([[0.0], [1.0], [2.0]]), np.array([[0.0], [2.0]])) == pytest.approx(1.0)
    # a repeated frame is free: [0, 0, 1] vs [0, 1] -> 0
    assert dtw_distance(np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0])) == pytest.approx(0.0)
    # every frame of [0, 0, 1] against the single frame [1]: 1 + 1 + 0 -> sqrt(2)
    assert dtw_distance(np.array([0.0, 0.0, 1.0]), np.array([1.0])) == pytest.approx(np.sqrt(2.0))
    # 2-D: [(0,0), (3,4)] vs [(0,0), (0,0), (0,0)]: (0,0)->0, (0,1)->0, (1,2)->25 -> 5
    a = np.array([[0.0, 0.0], [3.0, 4.0]])
    b = np.zeros((3, 2))
    assert dtw_distance(a, b) == pytest.approx(5.0)
    assert dtw_distance(b, a) == pytest.approx(5.0)  # symmetric


def test_dtw_matches_the_recursion_on_random_joint_trajectories():
    rng = np.random.default_rng(0)
    for n, m in ((4, 5), (7, 3), (6, 6)):
        a, b = rng.normal(size=(n, 8)), rng.normal(size=(m, 8))
        assert dtw_distance(a, b) == pytest.approx(dtw_by_hand(a, b), rel=1e-12)


def test_dtw_refuses_bad_input():
    with pytest.raises(ValueError, match="columns"):
        dtw_distance(np.zeros((3, 8)), np.zeros((3, 7)))
    with pytest.raises(ValueError, match="NaN"):
        dtw_distance(np.array([[np.nan]]), np.zeros((2, 1)))


def test_resample_to_the_policy_rate():
    q = np.stack([np.arange(11) / 100.0, np.zeros(11)], axis=1)  # 100 fps, 0.1 s, joint 0 = t
    out = resample(q, 100.0, 0.02)
    np.testing.assert_allclose(out[:, 0], np.arange(6) * 0.02, atol=1e-12)
    assert resample(q, 50.0, 0.02) is not None and resample(q, 50.0, 0.02).shape == q.shape


def gait(freq: float, phase: np.ndarray, t: np.ndarray, offset: float) -> np.ndarray:
    return offset + 0.3 * np.sin(2 * np.pi * freq * t[:, None] + phase[None])


def test_correspondence_on_synthetic_trajectories_with_a_known_answer():
    t = np.arange(200) * 0.02
    trot_phase = np.array([0, 0, np.pi, np.pi, np.pi, np.pi, 0, 0])
    clips = [gait(1.7, trot_phase, t, 0.0),           # "trot forward"
             gait(1.7, -trot_phase, t, 0.4),          # "trot backward": other offset and phase
             gait(0.8, np.zeros(8), t, -0.5)]         # "biped": slow, in phase, far offset
    rng = np.random.default_rng(1)
    # commands given in another order than the clips: command c reproduces clip truth[c], with a
    # time shift, a slower playback (warping) and noise
    truth = [2, 0, 1]
    trajs = []
    for k in truth:
        tt = 0.13 + np.arange(180) * 0.018
        base = clips[k]
        warped = np.stack([np.interp(tt, t, base[:, j]) for j in range(8)], axis=1)
        trajs.append([warped + rng.normal(0, 0.02, warped.shape) for _ in range(3)])
    corr = correspondence(trajs, clips, ["c0", "c1", "c2"], ["fwd", "bwd", "biped"], expected=truth)
    assert corr.best_clip == truth
    assert corr.best_command == [1, 2, 0]
    assert corr.one_to_one and corr.correct == [True, True, True]
    assert corr.agents == [3, 3, 3] and (corr.std >= 0).all()
    # two commands that both reproduce clip 0 (Figure 6a's failure): not one-to-one, one wrong
    corr2 = correspondence([trajs[1], trajs[1], trajs[2]], clips, ["c0", "c1", "c2"], ["fwd", "bwd", "biped"],
                           expected=[0, 1, 2])
    assert corr2.best_clip == [0, 0, 1] and not corr2.one_to_one and corr2.correct == [True, False, False]
    # a command without any trajectory (every agent fell) has no closest clip
    corr3 = correspondence([[], trajs[1], trajs[2]], clips, ["c0", "c1", "c2"], ["fwd", "bwd", "biped"])
    assert corr3.best_clip[0] == -1 and not corr3.one_to_one
    assert corr3.to_json()["mean_dtw"][0] == [None, None, None]


def test_velocity_target_follows_eqs_11_and_16():
    skill = np.array([QUADRUPED, QUADRUPED, BIPED, BIPED])
    c_v = np.array([0.3, -0.2, 0.3, -0.2])
    np.testing.assert_allclose(velocity_target(skill, c_v, BIPED), [0.3, -0.2, -0.3, -0.2])


def test_velocity_fit_recovers_each_skills_gain_and_offset():
    rng = np.random.default_rng(3)
    command = rng.uniform(-0.5, 0.5, (40, 2))
    skill = np.array([[QUADRUPED, BIPED]] * 40)  # every agent: quadruped, then biped
    velocity = np.where(skill == QUADRUPED, 0.6 * command + 0.03, 0.9 * -np.abs(command) - 0.01)
    velocity[5, 0] = np.nan  # a half the agent did not live through: left out
    result = SimpleNamespace(skills=("biped", "quadruped"), half_skill=skill, half_command=command,
                             half_velocity=velocity)
    fit = SurvivalResult.velocity_fit(result)
    assert fit["quadruped"][2] == 39 and fit["biped"][2] == 40
    np.testing.assert_allclose(fit["quadruped"][:2], (0.6, 0.03), atol=1e-9)
    np.testing.assert_allclose(fit["biped"][:2], (0.9, -0.01), atol=1e-9)  # against its target -|c_v|
    assert all(np.isnan(tracking_line(np.full(5, 0.2), np.arange(5.0))))  # one target: no line
    assert all(np.isnan(tracking_line(np.array([]), np.array([]))))


def test_steady_mask_leaves_out_the_settle_windows():
    m = steady_mask(10, 5, 2)
    assert m.tolist() == [False, False, True, True, True, False, False, True, True, True]


def test_per_env_skill_sampler_gives_each_env_its_pair():
    s = PerEnvSkillSampler([0, 1, 1], [1, 1, 0])
    gen = torch.Generator()
    ids = torch.tensor([2, 0])
    assert s.sample(ids, None, gen).tolist() == [1, 0]
    assert s.sample(ids, torch.tensor([1, 0]), gen).tolist() == [0, 1]


def test_aggregate_mean_and_sample_std():
    a = aggregate([1.0, 2.0, 4.0])
    assert a["mean"] == pytest.approx(7 / 3) and a["std"] == pytest.approx(np.std([1, 2, 4], ddof=1))
    assert (a["min"], a["max"], a["n"]) == (1.0, 4.0, 3)
    assert aggregate([5.0])["std"] == 0.0


def test_training_curves_averaged_over_seeds_on_their_common_iterations():
    from smsl_train.eval.logs import mean_over_seeds

    seeds = [{"r": {"iterations": [0, 10, 20], "values": [1.0, 2.0, 3.0]}},
             {"r": {"iterations": [0, 10], "values": [3.0, 6.0]}}]  # the second stopped earlier
    x, mean, std = mean_over_seeds(seeds, "r")
    assert x.tolist() == [0, 10] and mean.tolist() == [2.0, 4.0] and std.tolist() == [1.0, 2.0]
    assert mean_over_seeds(seeds, "other") is None and mean_over_seeds([seeds[0], {}], "r") is None
    from smsl_train.eval.logs import curves_json, curves_over_seeds

    logged = {"r": (np.array([0, 10]), np.array([1.0, np.nan])), "q": (np.array([0]), np.array([2.0]))}
    assert curves_json(logged) == {"q": {"iterations": [0], "values": [2.0]},
                                   "r": {"iterations": [0, 10], "values": [1.0, None]}}
    assert list(curves_json(logged, ["r", "missing"])) == ["r"]
    series, spread = curves_over_seeds({"a": seeds, "b": [seeds[0]]}, ["r", "other"])
    assert list(series) == ["r"] and series["r"]["a"][1].tolist() == [2.0, 4.0] and spread["r"]["b"][1].tolist() == [0.0] * 3


def test_ablation_summary_metrics_include_the_gait_and_drop_missing_values():
    from smsl_train.eval.ablation import summary_metrics

    gait = {"biped": {"upright_fraction": 0.63, "phase_switches_per_s": 1.8},
            "quadruped": {"upright_fraction": None, "phase_switches_per_s": 0.2}}
    report = {"survival": [{"terrain": "flat", "mean_rate": 0.9, "rows_first_skill": ["biped", "quadruped"],
                            "rate": [[1.0, 0.8], [0.9, 0.9]], "velocity_abs_error_mps": {"biped": 0.5},
                            "gait": gait}],
              "dtw_own_clip": {}, "correspondence": {}, "training_logs": {}}
    m = summary_metrics(report)
    assert m["gait/flat/biped/upright_fraction"] == 0.63 and m["gait/flat/biped/phase_switches_per_s"] == 1.8
    assert "gait/flat/quadruped/upright_fraction" not in m and m["gait/flat/quadruped/phase_switches_per_s"] == 0.2
    assert m["survival/flat/biped->quadruped"] == 0.8
    assert not any(k.startswith(("upright/", "velocity/", "alive/", "velocity_gain/")) for k in m)  # older: none
    # the upright share of each pair's second half, and each command's velocity and alive share
    report["survival"][0]["upright_share_first_second_half"] = [[[1.0, 0.9], [1.0, None]], [[None, 0.4], [0.0, 0.0]]]
    report["command_rollouts"] = [{"condition": "clean", "agents_per_command": 16, "commands": [
        {"name": "biped -0.20 m/s (biped_walk)", "survived": 12, "velocity_mean_mps": -0.15},
        {"name": "quadruped +0.30 m/s (trot_forward)", "survived": 16, "velocity_mean_mps": None}]}]
    m = summary_metrics(report)
    assert m["upright/flat/biped->biped"] == 0.9 and m["upright/flat/quadruped->biped"] == 0.4
    assert "upright/flat/biped->quadruped" not in m  # None: no agent was alive in that half
    assert m["velocity/clean/biped_walk"] == -0.15 and m["alive/clean/biped_walk"] == 0.75
    assert "velocity/clean/trot_forward" not in m and m["alive/clean/trot_forward"] == 1.0
    report["survival"][0]["velocity_fit"] = {"biped": {"gain": None, "offset_mps": None, "halves": 0},
                                             "quadruped": {"gain": 0.76, "offset_mps": 0.043, "halves": 399}}
    m = summary_metrics(report)
    assert m["velocity_gain/flat/quadruped"] == 0.76 and m["velocity_offset/flat/quadruped"] == 0.043
    assert "velocity_gain/flat/biped" not in m  # no line: left out


def test_summary_metrics_carry_the_gait_goals_per_foot_and_pattern():
    """What a gait goal is checked on (the fastest foot's cadence, the diagonal pairs' share, each
    foot's duty) is in the metrics that ``eval --last N`` and the ablation tabulate."""
    from smsl_train.eval.ablation import summary_metrics
    from smsl_train.eval.gait import GaitStats

    diagonal = ((True, False, False, True), (False, True, True, False))
    quad = GaitStats("quadruped", 900, 0.0, (0.5, 0.4, 0.45, 0.55), (2.0, 1.5, 2.5, 1.0), diagonal, (0.3, 0.45), 3.3)
    report = {"survival": [{"terrain": "flat", "mean_rate": 1.0, "rows_first_skill": ["quadruped"], "rate": [[1.0]],
                            "velocity_abs_error_mps": {}, "gait": {"quadruped": quad.to_json()}}],
              "dtw_own_clip": {}, "correspondence": {}, "training_logs": {}}
    m = summary_metrics(report)
    key = "gait/flat/quadruped"
    assert m[f"{key}/touchdowns_per_s/max"] == 2.5 and m[f"{key}/touchdowns_per_s/HR"] == 1.0
    assert m[f"{key}/duty/FR"] == 0.4 and m[f"{key}/duty/HR"] == 0.55
    assert m[f"{key}/pattern/FL+HR"] == 0.3 and m[f"{key}/pattern/FR+HL"] == 0.45
    assert m[f"{key}/pattern/total"] == pytest.approx(0.75)


def test_evaluation_keeps_one_switch_when_training_switched_more_often():
    """A run trained with several switches per episode is still evaluated on the paper's pairs."""
    train = EnvConfig(num_envs=8, commands=CommandConfig(velocity_range=(-0.4, 0.4), switch_step=250, switch_interval=250))
    commands = eval_env_config(train, 4, "flat", 1000, 500).commands
    assert (commands.switch_step, commands.switch_interval, commands.velocity_range) == (500, 0, (-0.4, 0.4))
    assert is_switch(commands, torch.arange(1000)).nonzero().flatten().tolist() == [500]
