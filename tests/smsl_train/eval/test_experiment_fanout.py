"""Experiments that fan out: the ablation's jobs in parallel processes give the report of one
after the other; a failing job is reported by name and the others go on (local processes and
submitit's local executor, the Slurm path without a cluster)."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import operator
import os

import pytest
from conftest import REPO

from smsl_train.cli import main as cli_main
from smsl_train.eval import EvalConfig, NoiseCondition
from smsl_train.eval.ablation import AblationConfig, run_ablation
from smsl_train.eval.fanout import Job, JobFailed, Launcher, run_jobs

MOTIONS = REPO / "motions"
TINY = EvalConfig(agents=3, steps=60, switch_step=30, dtw_agents=3, dtw_steps=40, settle_steps=5, tsne_agents=0,
                  tsne_points=150, transition_steps=10, terrains=("flat",), noise=(NoiseCondition("clean"),))


def test_ablation_in_two_parallel_jobs_gives_the_report_of_one_after_the_other(tmp_path):
    paths = sorted(MOTIONS.glob("*.mcap"))
    cfg = AblationConfig(presets=("amp",), seeds=(0, 1), iterations=1, num_envs=16, eval=TINY)
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        one_by_one = run_ablation(cfg, paths, tmp_path / "sequential", progress=False)
        # the parallel run also has a preset that does not exist: its jobs fail, the others go on
        parallel = run_ablation(dataclasses.replace(cfg, presets=("amp", "no-such-preset")), paths,
                                tmp_path / "parallel", progress=False, launcher=Launcher("local", parallel=2))
    a, b = (json.loads(p.json.read_text()) for p in (one_by_one, parallel))
    assert a["per_run"]["amp"] and a["per_run"] == b["per_run"]
    assert a["metrics"] == b["metrics"]
    assert a["per_run"]["amp"][0] != a["per_run"]["amp"][1]  # the seeds' runs differ: not one run twice
    assert set(b["failed"]) == {"no-such-preset seed 0", "no-such-preset seed 1"}
    assert all("no-such-preset" in reason for reason in b["failed"].values())
    md = parallel.markdown.read_text()
    assert "## Failed jobs" in md and "- no-such-preset seed 1: " in md
    assert (tmp_path / "parallel" / "logs" / "amp_seed_1.log").is_file()  # each job's console output


# Jobs of library functions, which every process imports by name (submitit's processes do not see
# the tests folder): 2 * 1, int("x") raises, os.abort() kills its process (SIGABRT).
JOBS = [Job("dies", os.abort), Job("ok 1", operator.mul, (2, 1)), Job("fails", int, ("x",)),
        Job("ok 3", operator.mul, (2, 3))]


@pytest.mark.parametrize("launcher", [Launcher("local", parallel=1), Launcher("local", parallel=2),
                                      Launcher("slurm", parallel=2, cluster="local")],
                         ids=["in-process", "processes", "submitit-local"])
def test_failed_jobs_are_reported_by_name_and_the_others_go_on(tmp_path, launcher):
    jobs = JOBS[1:] if launcher.parallel == 1 else JOBS  # a killed process would end the test in-process
    if launcher.kind == "slurm":
        pytest.importorskip("submitit")
        jobs = JOBS[:3]  # each submitit job is a polled process: fewer of them
    done = []
    with contextlib.redirect_stderr(io.StringIO()):
        results = run_jobs(jobs, launcher, tmp_path, on_done=lambda name, r: done.append(name))
    assert list(results) == [j.name for j in jobs] and sorted(done) == sorted(results)
    assert results["ok 1"] == 2 and results.get("ok 3", 6) == 6
    assert results["fails"] == JobFailed("fails", "ValueError: invalid literal for int() with base 10: 'x'")
    if "dies" in results:
        assert isinstance(results["dies"], JobFailed) and results["dies"].name == "dies"
        assert "\n" not in results["dies"].reason


def test_experiment_options_are_checked_in_one_line(capsys):
    for argv, option in ((["--jobs", "0"], "--jobs"), (["--slurm", "partition"], "--slurm")):
        assert cli_main(["experiment", "ablation", "--motions", str(MOTIONS), *argv]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and option in err[0]


def test_parallel_job_slots_each_see_one_gpu(tmp_path, monkeypatch):
    monkeypatch.setenv("CUDA_VISIBLE_DEVICES", "3,5")  # two GPUs to hand out (none needed: the jobs read it)
    jobs = [Job(f"job {k}", os.getenv, ("CUDA_VISIBLE_DEVICES",)) for k in range(3)]
    results = run_jobs(jobs, Launcher("local", parallel=2), tmp_path)
    assert results["job 0"] == "3" and results["job 1"] == "5" and results["job 2"] in ("3", "5")
