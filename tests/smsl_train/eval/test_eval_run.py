"""The evaluation on the real env and the shipped clips: survival of scripted policies with a known
outcome, velocity tracking of a robot that stands still, the report of a trained checkpoint with
all its figures, the CLI, the ablation, the demo chain and the benchmark's line format."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest
import torch
from conftest import REPO

from dataset_tools.files import InputError
from smsl_train.cli import main as cli_main
from smsl_train.env import BIPED, QUADRUPED, EnvConfig
from smsl_train.env.config import CommandConfig
from smsl_train.env.terminations import TERMINAL_CAUSES
from smsl_train.eval import EvalConfig, NoiseCondition
from smsl_train.eval.ablation import AblationConfig, run_ablation, summary_metrics
from smsl_train.eval.logs import read_scalars
from smsl_train.eval.report import FIGURES
from smsl_train.eval.survival import survival
from smsl_train.eval.tracking import command_rollouts, commands_for, load_references, velocity_sweep, window_length
from smsl_train.trainer.config import preset
from smsl_train.trainer.runner import (
    build_runner,
    find_motions,
    latest_checkpoint,
    load_motions,
    newest_checkpoints,
    train,
)

MOTIONS = REPO / "motions"
LINE = re.compile(r"^[\w.-]+: [\d,.]+ [\w/%]+ \(reference: .+\)$")
TINY = EvalConfig(agents=3, steps=60, switch_step=30, dtw_agents=3, dtw_steps=40, settle_steps=5, tsne_agents=1,
                  tsne_points=150, transition_steps=10, noise=(NoiseCondition("clean"),
                                                            NoiseCondition("joint_pos_0.3", joint_pos=0.3)))


@pytest.fixture(scope="module")
def clip_paths():
    return find_motions(MOTIONS)


@pytest.fixture(scope="module")
def motions(clip_paths):
    return load_motions(clip_paths)


def zero_policy(obs):
    return torch.zeros(obs["policy"].shape[0], 8)


FOLD = torch.tensor([0.0, -4.0] * 4)  # knees folded past their range: the robot drops onto its shins


def fold_when_biped(obs):
    """Zero actions under the quadruped command, folded knees under the biped command."""
    biped = obs["policy"][:, -3 + 1 + BIPED] > 0.5  # command = [c_v, one-hot (biped, quadruped)]
    return torch.where(biped[:, None], FOLD, torch.zeros(8))


def test_survival_of_scripted_policies_with_known_outcomes(motions):
    cfg = dataclasses.replace(TINY, agents=4, steps=120, switch_step=60, terrains=("flat",))
    # zero actions from the skills' own start frames: the biped topples (its stance needs active
    # balance) before the switch, the trotting robot stands
    r = survival(zero_policy, EnvConfig(), motions, "flat", cfg, progress=False)
    assert r.rate[BIPED].tolist() == [0.0, 0.0] and r.rate[QUADRUPED].tolist() == [1.0, 1.0]
    # upright per half: the biped start frame stands until it topples (0.16 s), nobody lives into
    # the second half (NaN); the trotting start never is
    assert r.upright_share[BIPED, :, 0].tolist() == [1.0, 1.0] and np.isnan(r.upright_share[BIPED, :, 1]).all()
    assert (r.upright_share[QUADRUPED] == 0.0).all()
    assert r.died_first_half[BIPED].tolist() == [4, 4] and r.died_second_half.sum() == 0
    # from the standing start zero actions survive every pair (termination does not depend on
    # the commanded skill's stance)
    r = survival(zero_policy, EnvConfig(), motions, "flat", dataclasses.replace(cfg, start="stand"), progress=False)
    assert (r.rate == 1.0).all()
    assert (r.upright_share == 0.0).all()  # alive in every half, never upright: on four feet throughout
    # folding under the biped command: quadruped -> biped dies after the switch, quadruped ->
    # quadruped survives, biped first dies in the first half; all agents of a pair start alike
    r = survival(fold_when_biped, EnvConfig(), motions, "flat", dataclasses.replace(cfg, start="stand"),
                 progress=False)
    assert r.rate.tolist() == [[0.0, 0.0], [0.0, 1.0]]
    assert r.died_first_half[BIPED].tolist() == [4, 4]
    assert r.died_second_half[QUADRUPED, BIPED] == 4 and r.died_first_half[QUADRUPED].sum() == 0
    k = r.pairs.index((QUADRUPED, BIPED))
    deaths = r.rollout.death_step[k * 4:(k + 1) * 4]
    assert (deaths >= 60).all() and len(set(deaths.tolist())) == 1  # same start, same fate
    assert (r.censored == 0).all()
    # every death has one terminal rule; folded knees put the shins on the ground (contact)
    np.testing.assert_array_equal(r.death_causes.sum(-1), r.died_first_half + r.died_second_half)
    assert r.death_causes[QUADRUPED, BIPED, TERMINAL_CAUSES.index("contact")] == 4
    assert r.median_life_s[QUADRUPED, BIPED] == pytest.approx((deaths[0] + 1) * 0.02)
    assert np.isnan(r.median_life_s[QUADRUPED, QUADRUPED])


def test_velocity_tracking_of_a_robot_that_stands_still(motions, clip_paths):
    refs = load_references(clip_paths, 0.02)
    commands = commands_for(refs, (-0.5, 0.5))
    by_clip = {refs[c.clip].name: c for c in commands}
    assert by_clip["trot_forward"].velocity == pytest.approx(0.3)
    assert by_clip["trot_backward"].velocity == pytest.approx(-0.2)
    assert by_clip["biped_walk"].skill == BIPED
    quad = [c for c in commands if c.skill == QUADRUPED]
    cfg = dataclasses.replace(TINY, dtw_steps=80, settle_steps=20)
    ro = command_rollouts(zero_policy, EnvConfig(), motions, quad, window_length(refs, 80), cfg,
                          NoiseCondition("clean"), progress=False)
    # zero actions: the trotting robots stand still, so the error is |target|
    assert ro.survived == [3, 3]
    for c, err, v in zip(quad, ro.velocity_abs_error, ro.velocity_mean, strict=True):
        assert abs(v) < 0.02 and err == pytest.approx(abs(c.velocity), abs=0.02)
    assert all(t.shape == (80, 8) for trajs in ro.trajectories for t in trajs)


def test_velocity_sweep_of_a_robot_that_stands_still(motions):
    """Zero actions: at every c_v the robot stands, so each skill's line is flat (gain and offset
    near 0) and the biped's targets are -|c_v|."""
    cfg = dataclasses.replace(TINY, dtw_steps=60, settle_steps=20, velocity_sweep=3)
    quad, biped = velocity_sweep(zero_policy, EnvConfig(), motions, cfg, progress=False)
    assert (quad.skill, biped.skill) == ("quadruped", "biped")
    assert [c.velocity for c in quad.rollouts.commands] == [-0.5, 0.0, 0.5]
    assert quad.rollouts.velocity_target == [-0.5, 0.0, 0.5] and biped.rollouts.velocity_target == [-0.5, 0.0, -0.5]
    assert quad.rollouts.survived == [3, 3, 3]
    gain, offset = quad.line()
    assert abs(gain) < 0.05 and abs(offset) < 0.02
    data = quad.to_json()
    assert data["c_v"] == [-0.5, 0.0, 0.5] and data["gain"] == gain and len(data["velocity_mean_mps"]) == 3
    with pytest.raises(InputError, match="at least 2 commands"):
        dataclasses.replace(TINY, velocity_sweep=1)


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory, clip_paths, motions):
    """A 2-iteration smsl run on the shipped clips (16 envs, short episodes)."""
    run = tmp_path_factory.mktemp("run") / "smsl"
    cfg = preset("smsl", "cpu")
    env = dataclasses.replace(cfg.env, num_envs=16, commands=CommandConfig(episode_steps=40, switch_step=20))
    cfg = dataclasses.replace(cfg, env=env, ppo=dataclasses.replace(cfg.ppo, num_steps_per_env=8), save_interval=1,
                              amp=dataclasses.replace(cfg.amp, mini_batch_size=256, replay_size=4096))
    runner = build_runner(cfg, motions, log_dir=run, motion_paths=clip_paths)
    with contextlib.redirect_stdout(io.StringIO()):
        train(runner, 2)
    return run


def test_training_logs_are_read_back(trained_run):
    scalars = read_scalars(trained_run)
    for tag in ("ACSM/weight_biped", "ACSM/probability_quadruped", "/reward/style", "/reward/goal"):
        steps, values = scalars[tag]
        assert steps.tolist() == [0, 1] and np.isfinite(values).all(), tag
    steps, values = scalars["Train/mean_episode_length"]  # logged in iterations where an episode ended
    assert set(steps.tolist()) <= {0, 1} and len(steps) and np.isfinite(values).all()
    w = np.concatenate([scalars[f"ACSM/weight_{s}"][1] for s in ("biped", "quadruped")])
    assert ((w >= 0.5) & (w <= 1.0)).all()  # clip(1 - score, 0.5, 1)
    p = scalars["ACSM/probability_biped"][1] + scalars["ACSM/probability_quadruped"][1]
    np.testing.assert_allclose(p, 1.0, atol=1e-6)


@pytest.mark.slow  # minutes of training / rendering; make test-all runs it
def test_example_figure_scripts_run_on_a_trained_run(trained_run, tmp_path):
    """The README's learning-curve and stance figures come from these two scripts."""
    env = {**os.environ, "MUJOCO_GL": "egl"}
    curves = subprocess.run([sys.executable, str(REPO / "examples" / "plot_learning_curves.py"), f"A={trained_run}",
                             "-o", str(tmp_path / "curves.png")], capture_output=True, text=True, env=env)
    assert curves.returncode == 0, curves.stderr
    stance = subprocess.run([sys.executable, str(REPO / "examples" / "plot_biped_stance.py"),
                             f"A={trained_run / 'model_1.pt'}", "-o", str(tmp_path / "stance.png"), "--agents", "4",
                             "--seconds", "0.5"], capture_output=True, text=True, env=env)
    assert stance.returncode == 0, stance.stderr
    assert re.search(r"A: upright .* fell \d/4", stance.stdout), stance.stdout
    assert (tmp_path / "curves.png").stat().st_size > 0 and (tmp_path / "stance.png").stat().st_size > 0


def test_cli_eval_writes_the_report_with_all_figures(trained_run, tmp_path):
    out = tmp_path / "report"
    args = ["eval", str(trained_run), "--out", str(out), "--agents", "3", "--steps", "60", "--switch-step", "30",
            "--dtw-agents", "3", "--dtw-steps", "40", "--tsne-agents", "1", "--video-schedule",
            "quadruped:0.3:0.1,biped:0.2:0.1", "--video"]
    with contextlib.redirect_stdout(io.StringIO()) as text, contextlib.redirect_stderr(io.StringIO()):
        assert cli_main(args) == 0
    assert str(out / "report.md") in text.getvalue()
    md = (out / "report.md").read_text()
    data = json.loads((out / "report.json").read_text())
    for name in FIGURES:
        assert (out / "figures" / f"{name}.png").is_file(), name
        assert f"figures/{name}.png" in md, name
        assert data["figures"][name] == f"figures/{name}.png"
    assert (out / "play.mp4").is_file() and "(play.mp4)" in md
    assert data["info"]["iteration"] == 1 and data["info"]["preset"] == "smsl"
    # the numbers: one survival matrix per terrain, rates = survivors / agents
    assert [s["terrain"] for s in data["survival"]] == ["flat", "rough"]
    for s in data["survival"]:
        died = np.array(s["died_first_half"]) + np.array(s["died_second_half"])
        np.testing.assert_allclose(s["rate"], 1 - died / 3, atol=1e-4)
        np.testing.assert_array_equal(sum(np.array(v) for v in s["death_causes"].values()), died)
        assert f"**{s['terrain']}** (mean survival {s['mean_rate']:.3f})" in md
        for skill, gait in s["gait"].items():  # the gait statistics count the velocity table's steps
            assert gait["agent_steps"] == s["velocity_samples"][skill]
            duty = list(gait["duty_factor"].values())
            assert all(0.0 <= v <= 1.0 for v in duty) if gait["agent_steps"] else all(v is None for v in duty)
            assert set(gait["pattern_fraction"]) == ({"HL", "HR"} if skill == "biped" else {"FL+HR", "FR+HL"})
    assert "## Gait" in md
    assert set(data["correspondence"]) == {"clean", "joint_pos_0.3", "joint_vel_0.5", "both"}
    for cond in data["correspondence"].values():
        assert cond["columns_clips"] == ["biped_walk", "trot_backward", "trot_forward"]
        assert len(cond["mean_dtw"]) == 3
    assert data["tsne"]["points"] == len(data["tsne"]["embedding"]) == len(data["tsne"]["label"])
    assert data["training_logs"]["ACSM/weight_biped"]["iterations"] == [0, 1]
    # a second evaluation into the same folder replaces the report, leaves no temporary folder
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert cli_main(args[:-1]) == 0
    assert not (out / "play.mp4").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]


def test_cli_eval_last_compares_the_newest_checkpoints(trained_run, tmp_path, capsys):
    """`eval RUN --last 2`: each checkpoint's numbers are those of its own evaluation."""
    small = ["--agents", "3", "--steps", "60", "--switch-step", "30", "--dtw-agents", "3", "--dtw-steps", "40",
             "--tsne-agents", "0", "--terrains", "flat", "--velocity-sweep", "2"]
    out = tmp_path / "last"
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert cli_main(["eval", str(trained_run), "--last", "2", "--out", str(out), *small]) == 0
        assert cli_main(["eval", str(trained_run / "model_1.pt"), "--out", str(tmp_path / "alone"), *small]) == 0
    data = json.loads((out / "checkpoints.json").read_text())
    assert data["checkpoints"] == ["model_0", "model_1"] and data["iterations"] == [0, 1]
    alone = json.loads((tmp_path / "alone" / "report.json").read_text())
    own = [json.loads((out / name / "report.json").read_text()) for name in data["checkpoints"]]
    assert "Velocity sweep, quadruped" in (tmp_path / "alone" / "report.md").read_text()
    for key in ("survival/flat/biped->quadruped", "survival/flat/mean", "velocity/clean/trot_forward",
                "alive/clean/biped_walk", "velocity_sweep_gain/quadruped"):
        m = data["metrics"][key]
        assert m["values"][1] == pytest.approx(summary_metrics(alone)[key])  # the same as an eval of its own
        assert m["values"] == pytest.approx([summary_metrics(r)[key] for r in own])
        assert m["mean"] == pytest.approx(np.mean(m["values"])) and m["n"] == 2
        assert m["min"] == min(m["values"]) and m["max"] == max(m["values"])
    rates = [np.array(r["survival"][0]["rate"]) for r in own]
    assert data["metrics"]["survival/flat/quadruped->biped"]["values"] == pytest.approx([r[1, 0] for r in rates])
    md = (out / "checkpoints.md").read_text()
    assert "| `survival/flat/mean` |" in md and "(model_1/report.md)" in md
    # a file where a run folder is needed, and a count below one: one line each, exit 2
    assert cli_main(["eval", str(trained_run / "model_1.pt"), "--last", "2"]) == 2
    assert "needs a run folder" in capsys.readouterr().err
    assert cli_main(["eval", str(trained_run), "--last", "0"]) == 2
    assert "at least 1" in capsys.readouterr().err


def test_newest_checkpoints_go_by_the_iteration_in_the_name(tmp_path):
    names = ["model_50.pt", "model_1000.pt", "model_950.pt", "model_1781_interrupted.pt", "model_best.pt",
             "model_200.pt"]
    for k, name in enumerate(names):
        (tmp_path / name).write_bytes(b"")
        os.utime(tmp_path / name, (1e9 - k, 1e9 - k))  # file times in the opposite order
    got = [p.name for p in newest_checkpoints(tmp_path, 3)]
    assert got == ["model_950.pt", "model_1000.pt", "model_1781_interrupted.pt"]
    assert len(newest_checkpoints(tmp_path, 10)) == 5  # model_best.pt names no iteration
    # resume, play and `eval RUN` take the same file as `eval RUN --last 1`
    assert latest_checkpoint(tmp_path).name == "model_1781_interrupted.pt"
    (tmp_path / "model_1781.pt").write_bytes(b"")  # a finished save of the same iteration comes first
    assert latest_checkpoint(tmp_path).name == "model_1781_interrupted.pt"
    only_named = tmp_path / "named"
    only_named.mkdir()
    (only_named / "model_best.pt").write_bytes(b"")
    with pytest.raises(InputError, match="no checkpoint"):
        latest_checkpoint(only_named)


def test_cli_eval_reports_bad_input_in_one_line(tmp_path, capsys):
    assert cli_main(["eval", str(tmp_path / "nothing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no such checkpoint or run folder" in err[0]
    bad = tmp_path / "run"
    bad.mkdir()
    (bad / "model_0.pt").write_bytes(b"not a checkpoint")
    assert cli_main(["eval", str(bad / "model_0.pt")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "config.json" in err[0]
    assert cli_main(["eval", str(bad), "--agents", "0"]) == 2
    assert "at least one agent" in capsys.readouterr().err


@pytest.mark.slow  # minutes of training / rendering; make test-all runs it
def test_ablation_compares_presets_over_seeds(tmp_path, clip_paths):
    cfg = AblationConfig(presets=("smsl", "amp"), seeds=(0, 1), iterations=1, num_envs=16,
                         eval=dataclasses.replace(TINY, tsne_agents=0, terrains=("flat",)))
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        paths = run_ablation(cfg, clip_paths, tmp_path / "abl", progress=False)
    data = json.loads(paths.json.read_text())
    assert set(data["runs"]) == {"smsl", "amp"} and all(len(v) == 2 for v in data["runs"].values())
    m = data["metrics"]["survival/flat/mean"]
    for name in ("smsl", "amp"):
        runs = [r["survival/flat/mean"] for r in data["per_run"][name]]
        assert m[name]["n"] == 2 and m[name]["mean"] == pytest.approx(np.mean(runs))
        assert m[name]["std"] == pytest.approx(np.std(runs, ddof=1))
    assert "train/final/mean_episode_length" in data["metrics"]
    md = paths.markdown.read_text()
    assert "`survival/flat/mean`" in md and "figures/ablation_curves.png" in md
    assert (paths.folder / "figures" / "ablation_curves.png").is_file()
    assert (paths.folder / "figures" / "ablation_survival.png").is_file()
    for name in ("smsl", "amp"):
        for seed in (0, 1):
            assert (paths.folder / name / f"seed_{seed}" / "eval" / "report.md").is_file()


def test_demo_chain_runs_small(tmp_path):
    from smsl_train.demo import prepare_folder, run_demo

    out = tmp_path / "demo"
    text = io.StringIO()
    with contextlib.redirect_stdout(text), contextlib.redirect_stderr(io.StringIO()):
        result = run_demo(out, MOTIONS, iterations=1, eval_cfg=dataclasses.replace(TINY, terrains=("flat",)),
                          seconds=1.0, num_envs=16, video_schedule="quadruped:0.3:0.1,biped:0.2:0.1")
    log = text.getvalue()
    assert result.ok, log
    for k in range(1, 8):
        assert f"[{k}/7]" in log
    from smsl_train.policy_folder import POLICY_DIR

    if (POLICY_DIR / "config.json").is_file():  # the shipped policy's stage says whose figures it shows
        assert "the SHIPPED policy" in log and (out / "shipped" / "report.json").is_file()
    assert log.count("identical to the shipped clip; validation clean") == 3
    assert result.report.is_file() and result.video.is_file() and (result.exported / "policy.onnx").is_file()
    assert str(result.report) in log and str(result.video) in log
    # the next demo clears a demo folder; a foreign non-empty folder is refused and kept
    prepare_folder(out)
    assert sorted(p.name for p in out.iterdir()) == ["demo.json"]
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert cli_main(["demo", "--robot-only", "--seconds", "1"]) == 0
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "keep.txt").write_text("x")
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()) as err:
        assert cli_main(["demo", "--out", str(foreign), "--seconds", "1"]) == 2
    assert "not made by a demo" in err.getvalue() and (foreign / "keep.txt").is_file()


def test_eval_benchmark_runs_small():
    proc = subprocess.run([sys.executable, str(REPO / "bench" / "bench_eval.py"), "--agents", "8", "--steps", "30",
                           "--repeats", "1"], capture_output=True, text=True, timeout=120, cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert [line.split(":")[0] for line in lines] == ["eval_rollout_8x30", "eval_rollout_8x30_per_cpu_second"]
    assert all(LINE.match(line) for line in lines), lines
