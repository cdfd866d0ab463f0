"""The CLIs' contract with their user: parsers that load no heavy module, a help line for every
option, --set checked against the config's types, bad input on one line with exit 2, a bug kept
as a bug (traceback, exit 1), checkpoints read with weights_only=True (a planted object runs no
code), and run folders that still work after they are moved."""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import re
import shutil
import subprocess
import sys

import pytest
import torch
from conftest import REPO

from dataset_tools import cli as dataset_cli
from smsl_train import cli as train_cli
from smsl_train.trainer.checkpoint_file import read_checkpoint
from smsl_train.trainer.runner import read_run_config
from smsl_train.trainer.synthetic_clips import write_synthetic_clips

HEAVY = ("torch", "mujoco", "pinocchio", "cv2", "rsl_rl", "matplotlib", "onnx", "onnxruntime")


def _verbs(parser: argparse.ArgumentParser, prefix: str = "") -> dict[str, argparse.ArgumentParser]:
    """Every verb's parser by its words (``experiment ablation`` included)."""
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    out = {}
    for name, sub in action.choices.items():
        out[prefix + name] = sub
        if any(isinstance(a, argparse._SubParsersAction) for a in sub._actions):
            out |= _verbs(sub, f"{prefix}{name} ")
    return out


def test_building_both_parsers_imports_no_heavy_module():
    code = ("import sys, smsl_train.cli as t, dataset_tools.cli as d; t.build_parser(); d.build_parser(); "
            f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, check=True)
    assert out.stdout.strip() == ""


@pytest.mark.parametrize("cli", [train_cli, dataset_cli], ids=["smsl-train", "smsl-dataset"])
def test_every_option_of_every_verb_has_a_help_line(cli):
    verbs = _verbs(cli.build_parser())
    assert set(verbs) >= {"train", "eval"} if cli is train_cli else {"convert", "validate"}
    missing = [f"{verb} {a.option_strings or a.dest}" for verb, p in verbs.items() for a in p._actions
               if not a.help or not a.help.strip()]
    assert missing == []


def test_train_help_explains_each_preset_and_size():
    from smsl_train.trainer.config import PRESETS, SIZES

    text = _verbs(train_cli.build_parser())["train"].format_help()
    for name in PRESETS:
        assert f"--preset {name} " in text
    for name in SIZES:
        assert f"--size {name} " in text


def _run(argv, cli=train_cli):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = cli.main(argv)
    return rc, out.getvalue(), err.getvalue()


@pytest.mark.parametrize("assignment, expected", [
    ("amp.w_style=abc", "amp.w_style expects a number, got 'abc'"),
    ("env.num_envs=1.5", "env.num_envs expects an integer, got '1.5'"),
    ("ppo.use_mixed_precision=1", "ppo.use_mixed_precision expects true or false, got '1'"),
    ("ppo.actor_hidden_dims=[256,\"x\"]", "ppo.actor_hidden_dims expects a list of integers"),
    ("amp.w_style_raised=[1]", "amp.w_style_raised expects a number or null, got '[1]'"),
    ("amp.w_stile=0.2", "unknown key 'w_stile' in amp (known: w_style,"),
    ("ampp.w_style=0.2", "'ampp' is not a config section"),
    ("amp.history=0", "amp.history must be an integer >= 1"),
    ("sta.stored_state=s_t", "sta.stored_state must be 'next' or 'current'"),
])
def test_set_is_checked_against_the_config_field_types(tmp_path, assignment, expected):
    rc, _, err = _run(["train", "--motions", str(tmp_path), "--out", str(tmp_path / "run"), "--set", assignment])
    assert rc == 2 and err.count("\n") == 1, err
    assert err.startswith(f"smsl-train: error: --set {assignment}: ") and expected in err
    assert not (tmp_path / "run").exists()


def test_set_converts_values_that_fit():
    from smsl_train.trainer.config import preset, with_overrides

    cfg = with_overrides(preset(), ["amp.w_style=1", "name=123", "amp.clip_weights=[1, 2]", "amp.w_style_raised=null",
                                    "env.terminations.contact_grace_s=[0.5, 0.5]", "amp.history=4",
                                    "sta.stored_state=current", "env.rewards.w_action_rate=0.01",
                                    "env.rewards.w_joint_acceleration=2.5e-7"])
    assert cfg.amp.w_style == 1.0 and isinstance(cfg.amp.w_style, float) and cfg.name == "123"
    assert cfg.amp.clip_weights == (1.0, 2.0) and cfg.amp.w_style_raised is None
    assert cfg.env.terminations.contact_grace_s == (0.5, 0.5)
    assert cfg.amp.history == 4 and cfg.sta.stored_state == "current"
    assert cfg.env.rewards.w_action_rate == 0.01 and cfg.env.rewards.w_joint_acceleration == 2.5e-7


@pytest.mark.parametrize("prog, module", [("smsl-train", train_cli), ("smsl-dataset", dataset_cli)])
def test_a_bug_keeps_its_traceback_and_says_it_is_internal(prog, module):
    def buggy(args):
        return {}["missing"]  # a KeyError: a bug, whatever the input

    def bad_value(args):
        raise ValueError("a library invariant broke")  # no longer taken for a user error

    for func, name in [(buggy, "KeyError"), (bad_value, "ValueError")]:
        err = io.StringIO()
        with contextlib.redirect_stderr(err):
            rc = dataset_cli.run_verb(argparse.Namespace(func=func), prog)
        text = err.getvalue()
        assert rc == 1 and "Traceback (most recent call last)" in text and name in text
        assert text.strip().splitlines()[-1].startswith(f"{prog}: internal error")


@pytest.mark.parametrize("argv, cli, needle", [
    (["train", "--preset", "nope"], train_cli, "invalid choice: 'nope'"),
    (["eval"], train_cli, "the following arguments are required"),
    (["convert", "x.csv"], dataset_cli, "the following arguments are required: -o/--output"),
])
def test_a_bad_option_is_one_line_and_exit_2(argv, cli, needle):
    err = io.StringIO()
    with contextlib.redirect_stderr(err), pytest.raises(SystemExit) as exit_:
        cli.main(argv)
    assert exit_.value.code == 2 and err.getvalue().count("\n") == 1 and needle in err.getvalue()


def test_a_bad_schedule_or_option_value_is_a_user_error(tmp_path, trained_run):
    rc, _, err = _run(["play", str(trained_run), "--out", str(tmp_path / "a.mp4"), "--schedule", "hop:0.1:1"])
    assert rc == 2 and "unknown skill 'hop'" in err and err.count("\n") == 1
    rc, _, err = _run(["eval", str(trained_run), "--last", "0"])
    assert rc == 2 and "--last must be at least 1" in err and err.count("\n") == 1
    assert not (tmp_path / "a.mp4").exists()


# --- a tiny trained run (5 iterations, 8 environments) --------------------------------------------


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("project")
    write_synthetic_clips(root / "clips")
    run = root / "run"
    rc, out, err = _run(["train", "--motions", str(root / "clips"), "--num-envs", "8", "--iterations", "5",
                         "--out", str(run), "--save-interval", "2"])
    assert rc == 0, err
    return run, out, err


@pytest.fixture(scope="module")
def trained_run(trained):
    return trained[0]


def test_train_stops_at_its_iteration_count_and_tells_the_time_to_the_end(trained):
    run, out, err = trained
    # after ETA_AFTER timed iterations, one line with the pace and the time to the last iteration
    lines = [line for line in err.splitlines() if "to the end" in line]
    assert len(lines) == 1 and re.fullmatch(
        r"smsl-train: \d+\.\d\d s per iteration: about \d+:\d\d:\d\d to the end \(iteration 4\)", lines[0]), err
    assert re.search(r"^\[smsl it 4/4, 0:00:00 to go\]", out, re.M), out
    assert sorted(p.name for p in run.glob("model_*.pt")) == ["model_0.pt", "model_2.pt", "model_4.pt"]


def test_checkpoints_written_by_train_load_with_weights_only(trained_run):
    path = trained_run / "model_4.pt"
    plain = torch.load(path, map_location="cpu", weights_only=True)  # torch's own allow-list suffices
    data = read_checkpoint(path)
    assert data["iter"] == plain["iter"] == 4
    assert {"actor_state_dict", "critic_state_dict", "optimizer_state_dict", "discriminator_state_dict", "replay",
            "generator_state", "sta_buffer", "acsm", "style_weight"} <= set(data)
    assert torch.equal(data["replay"]["states"], plain["replay"]["states"])


class _WritesAFile:
    """Unpickling this calls open(target, "w"): code run by the mere load of a checkpoint."""

    def __init__(self, target):
        self.target = str(target)

    def __reduce__(self):
        return (open, (self.target, "w"))


def test_a_checkpoint_holding_another_object_is_refused_and_runs_nothing(trained_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(trained_run, run)
    target = tmp_path / "written_by_unpickling"
    data = torch.load(run / "model_4.pt", weights_only=True)
    data["infos"] = _WritesAFile(target)
    evil = run / "model_9.pt"
    torch.save(data, evil)
    assert not target.exists()
    # the CLI in its own process, as a user runs it: one line naming the file, exit 2
    proc = subprocess.run([sys.executable, "-m", "smsl_train.cli", "play", str(run), "--num-envs", "1", "--out",
                           str(tmp_path / "p.mp4")], capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert proc.stderr.startswith(f"smsl-train: error: {evil}: refused: it holds 'io.open'"), proc.stderr
    assert not target.exists()
    # resume (rsl-rl's own load would unpickle anything) and export, the same
    config = (run / "config.json").read_bytes()
    for argv in (["resume", str(run), "--iterations", "1"], ["export", str(run), "--out", str(tmp_path / "exported")]):
        rc, _, err = _run(argv)
        assert rc == 2 and err.count("\n") == 1 and f"{evil}: refused" in err, err
        assert not target.exists()
    assert (run / "config.json").read_bytes() == config  # resume refused before it touched the run folder
    assert not (tmp_path / "p.mp4").exists() and not (tmp_path / "exported").exists()
    assert sorted(p.name for p in run.glob("model_*.pt")) == ["model_0.pt", "model_2.pt", "model_4.pt", "model_9.pt"]


def test_a_moved_run_folder_evaluates_resumes_and_plays(trained_run, tmp_path):
    project = tmp_path / "moved"
    shutil.copytree(trained_run.parent, project)  # the run and its clips, moved together
    run = project / "run"
    original = json.loads((trained_run / "config.json").read_text())["motions"]
    assert all(e["path"].startswith("../clips/") and len(e["sha256"]) == 64 for e in original)
    # the originals out of the way: only the moved copies can be found
    (trained_run.parent / "clips").rename(trained_run.parent / "clips_gone")
    try:
        _, paths = read_run_config(run)
        assert sorted(p.resolve() for p in paths) == sorted((project / "clips").resolve().glob("*.mcap"))
        # then the run folder alone moves on, with a copy of its clips inside it: found by name and hash
        alone = tmp_path / "alone"
        shutil.move(str(run), alone)
        shutil.copytree(project / "clips", alone / "clips_here")
        shutil.rmtree(project / "clips")
        small = ["--agents", "2", "--steps", "40", "--switch-step", "20", "--dtw-agents", "2", "--dtw-steps", "20",
                 "--tsne-agents", "0", "--terrains", "flat", "--out", str(tmp_path / "report")]
        rc, _, err = _run(["eval", str(alone), *small])
        assert rc == 0, err
        report = json.loads((tmp_path / "report" / "report.json").read_text())
        assert sorted(report["info"]["clips"]) == sorted(
            str(p) for p in (alone / "clips_here").glob("*.mcap"))
        rc, out, err = _run(["resume", str(alone), "--iterations", "1"])
        assert rc == 0 and "continuing at iteration 5" in out, err
        assert read_checkpoint(alone / "model_5.pt")["iter"] == 5
        rc, _, err = _run(["play", str(alone), "--num-envs", "1", "--schedule", "quadruped:0.3:0.1",
                           "--out", str(tmp_path / "play.mp4"), "--width", "64", "--height", "48"])
        assert rc == 0 and (tmp_path / "play.mp4").stat().st_size > 0, err
        # no copy anywhere: eval says which clip is missing and where it looked, on one line
        shutil.rmtree(alone / "clips_here")
        rc, _, err = _run(["eval", str(alone), *small])
        assert rc == 2 and err.count("\n") == 1 and "is not where the run config says" in err
    finally:
        (trained_run.parent / "clips_gone").rename(trained_run.parent / "clips")


def test_an_old_config_json_with_absolute_clip_paths_still_reads(tmp_path):
    """config.json files written before clips were named by relative path and hash: a bare list of
    absolute paths. Read where they are; after a move, found by name in the run folder."""
    from smsl_train.trainer.config import preset, to_dict

    write_synthetic_clips(tmp_path / "clips")
    clips = sorted((tmp_path / "clips").resolve().glob("*.mcap"))
    run = tmp_path / "old_run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"train": to_dict(preset()), "motions": [str(p) for p in clips]}))
    cfg, paths = read_run_config(run)
    assert cfg == preset() and paths == clips
    shutil.move(str(tmp_path / "clips"), run / "clips")
    assert [p.name for p in read_run_config(run)[1]] == [p.name for p in clips]
    assert all(p.is_file() and p.parent == run / "clips" for p in read_run_config(run)[1])


def test_an_unreadable_or_foreign_checkpoint_is_one_input_error(tmp_path):
    from dataset_tools.files import InputError

    garbage = tmp_path / "model_3.pt"
    garbage.write_bytes(b"not a zip file at all")
    with pytest.raises(InputError, match="not a readable checkpoint"):
        read_checkpoint(garbage)
    foreign = tmp_path / "weights.pt"
    torch.save({"weight": torch.zeros(2)}, foreign)  # safe, but not a training checkpoint
    with pytest.raises(InputError, match="not an SMSL training checkpoint"):
        read_checkpoint(foreign)
    with pytest.raises(InputError, match="checkpoint not found"):
        read_checkpoint(tmp_path / "missing.pt")
