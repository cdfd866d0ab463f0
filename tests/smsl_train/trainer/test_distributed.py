"""Data-parallel training on the CPU with gloo: two ranks stay bitwise equal, ACSM and STA reduce
over all ranks' environments, a signal to one rank stops all, a killed rank ends the run with
one line, bad --nproc is one line."""

from __future__ import annotations

import dataclasses
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
import torch.multiprocessing as mp

from smsl_train.cli import main as cli_main
from smsl_train.env.config import CommandConfig
from smsl_train.trainer.acsm import ACSMSampler
from smsl_train.trainer.config import preset
from smsl_train.trainer.sta import select_good_states
from smsl_train.trainer.synthetic_clips import write_synthetic_clips


@pytest.fixture(scope="module")
def clip_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("clips")
    write_synthetic_clips(folder)
    return folder


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def join_group(rank: int, world: int, port: int) -> None:
    """The environment torchrun gives a rank (RANK, WORLD_SIZE, ...) and its gloo group."""
    os.environ.update(RANK=str(rank), LOCAL_RANK=str(rank), WORLD_SIZE=str(world), LOCAL_WORLD_SIZE=str(world),
                      MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port))
    torch.distributed.init_process_group("gloo", rank=rank, world_size=world)


def spawn(fn, world: int, *args) -> None:
    mp.start_processes(fn, args=(world, free_port(), *args), nprocs=world, start_method="spawn", join=True)


# --- ACSM and STA over ranks against one process with the union (fixed data) ---

# Goal rewards and skills of 6 environments over 4 steps; binary fractions, so the sums are exact
# in any order and the two answers must be equal, not close.
GOAL = torch.tensor([[0.5, 0.25, 1.0, 0.75, 0.125, 2.0]] * 2 + [[1.5, 0.5, 0.25, 0.0, 1.0, 0.5]] * 2)
SKILL = torch.tensor([[0, 1, 0, 1, 1, 1]] * 4)
VALUES = torch.tensor([[1.0, 2.0, 0.5, 4.0, 0.25, 1.0]] * 4)
VALID = torch.tensor([[True, True, False, True, True, True]] * 4)
OPTIMAL = torch.tensor([2.0, 4.0])


def acsm_and_sta(goal, skill, values, valid):
    acsm = ACSMSampler(OPTIMAL, floor=0.25)
    for t in range(len(goal)):
        acsm.record(goal[t], skill[t])
    acsm.update()
    one = select_good_states(goal, values, valid, w_sta=0.5, gamma=0.5, k=1.0)
    per_skill = select_good_states(goal, values, valid, w_sta=0.5, gamma=0.5, k=1.0, groups=skill, num_groups=2)
    return {"score": acsm.score, "weights": acsm.weights, "probs": acsm.probs, "threshold": one[2],
            "selected": one[0], "threshold_per_skill": per_skill[2], "selected_per_skill": per_skill[0]}


def test_acsm_and_sta_over_two_ranks_equal_one_process_given_the_union(two_ranks):
    union = acsm_and_sta(GOAL, SKILL, VALUES, VALID)
    ranks = [torch.load(two_ranks / f"fixed{r}.pt") for r in range(2)]
    assert not torch.equal(union["weights"], torch.ones(2))  # the scores moved the weights
    for r, cols in zip(ranks, (slice(0, 2), slice(2, 6)), strict=True):
        for key in ("score", "weights", "probs", "threshold"):
            assert torch.equal(r[key], union[key]), key
        assert torch.equal(r["threshold_per_skill"], union["threshold_per_skill"][:, cols])
    # each rank selects its own environments' states against the common threshold
    assert torch.equal(torch.cat([ranks[0]["selected"], ranks[1]["selected"]], 1), union["selected"])
    assert torch.equal(torch.cat([ranks[0]["selected_per_skill"], ranks[1]["selected_per_skill"]], 1),
                       union["selected_per_skill"])
    # and a rank alone would have taken a different threshold (the reduction matters here)
    alone = acsm_and_sta(GOAL[:, :2], SKILL[:, :2], VALUES[:, :2], VALID[:, :2])
    assert not torch.equal(alone["threshold"], union["threshold"])
    assert not torch.equal(alone["weights"], union["weights"])


# --- two ranks train: equal networks ---

def small_cfg(num_envs=16, steps=8, episode=40):
    cfg = preset("smsl", "cpu")
    env = dataclasses.replace(cfg.env, num_envs=num_envs,
                              commands=CommandConfig(episode_steps=episode, switch_step=episode // 2))
    amp = dataclasses.replace(cfg.amp, mini_batch_size=256, replay_size=4096)
    return dataclasses.replace(cfg, env=env, amp=amp, ppo=dataclasses.replace(cfg.ppo, num_steps_per_env=steps),
                               save_interval=1, update_threads=1)


def _rank(rank, world, port, clips, out):
    """One rank: the fixed-data ACSM and STA reductions, 3 training iterations, then a run that a
    signal to rank 1 stops (the runners find the group from torchrun's variables)."""
    import contextlib
    import io

    from smsl_train.trainer.runner import build_runner, load_motions, train

    join_group(rank, world, port)
    cols = slice(0, 2) if rank == 0 else slice(2, 6)  # unequal shares: rank 0 has 2 envs, rank 1 has 4
    torch.save(acsm_and_sta(GOAL[:, cols], SKILL[:, cols], VALUES[:, cols], VALID[:, cols]), f"{out}/fixed{rank}.pt")
    paths = sorted(Path(clips).glob("*.mcap"))
    with contextlib.redirect_stdout(io.StringIO()):
        runner = build_runner(small_cfg(), load_motions(paths), log_dir=f"{out}/run", motion_paths=paths)
        train(runner, 3)
    alg = runner.alg
    # A second run in the same group: SIGTERM reaches rank 1 alone during its first iteration;
    # both ranks stop after that iteration, rank 0 saves it.
    with contextlib.redirect_stdout(io.StringIO()):
        stopping = build_runner(small_cfg(), load_motions(paths), log_dir=f"{out}/stopped", motion_paths=paths)
        if rank == 1:
            stopping.logger.on_iteration = lambda it, logger: os.kill(os.getpid(), signal.SIGTERM)
        try:
            train(stopping, 5)
            stopped_after = None
        except KeyboardInterrupt:
            stopped_after = stopping.current_learning_iteration
    torch.save({"stopped_after": stopped_after, "actor": alg.actor.state_dict(), "critic": alg.critic.state_dict(),
                "discriminator": alg.discriminator.state_dict(), "acsm_weights": alg.acsm.weights,
                "threshold": alg.iteration_stats["STA/mean_threshold"], "num_envs": runner.env.num_envs,
                "replay": alg.replay.states[: alg.replay.size].clone(), "log_dir": runner.logger.log_dir,
                "iteration": runner.current_learning_iteration}, f"{out}/rank{rank}.pt")
    torch.distributed.destroy_process_group()


@pytest.fixture(scope="module")
def two_ranks(tmp_path_factory, clip_dir):
    """Two gloo ranks (spawned once for the module's tests); their results' folder."""
    out = tmp_path_factory.mktemp("ranks")
    spawn(_rank, 2, str(clip_dir), str(out))
    return out


def test_two_gloo_ranks_train_three_iterations_to_bitwise_equal_networks(two_ranks):
    tmp_path = two_ranks
    r0, r1 = (torch.load(tmp_path / f"rank{r}.pt") for r in range(2))
    assert r0["num_envs"] == r1["num_envs"] == 8 and r0["iteration"] == r1["iteration"] == 2
    # own environments and seeds: the ranks saw different transitions ...
    assert not torch.equal(r0["replay"], r1["replay"])
    # ... and hold the same networks, normalisers included
    for net in ("actor", "critic", "discriminator"):
        assert r0[net].keys() == r1[net].keys()
        for key in r0[net]:
            assert torch.equal(r0[net][key], r1[net][key]), f"{net}.{key}"
    assert torch.equal(r0["acsm_weights"], r1["acsm_weights"]) and r0["threshold"] == r1["threshold"]
    # the networks were trained (not the initial ones) and rank 0 alone wrote the run folder
    ckpt = torch.load(tmp_path / "run" / "model_2.pt", weights_only=False)
    assert all(torch.equal(ckpt["actor_state_dict"][k], r0["actor"][k]) for k in r0["actor"])
    assert not torch.equal(torch.load(tmp_path / "run" / "model_0.pt", weights_only=False)["actor_state_dict"]
                           ["mlp.0.weight"], r0["actor"]["mlp.0.weight"])
    assert r0["log_dir"] is not None and r1["log_dir"] is None


# --- a killed rank ---

def _children_with_rank(parent: int, rank: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            env = (entry / "environ").read_bytes().split(b"\0")
        except (OSError, IndexError, ValueError):
            continue
        if ppid == parent and f"RANK={rank}".encode() in env:
            found.append(int(entry.name))
    return found


def test_a_killed_rank_ends_the_other_with_one_line_and_the_checkpoints_stay_whole(tmp_path, clip_dir):
    run = tmp_path / "run"
    err = tmp_path / "stderr.txt"
    with open(err, "w") as stderr:
        launcher = subprocess.Popen(
            [sys.executable, "-m", "smsl_train.cli", "train", "--motions", str(clip_dir), "--num-envs", "16",
             "--iterations", "200", "--save-interval", "1", "--time-limit", "0", "--out", str(run), "--nproc", "2"],
            stdout=subprocess.DEVNULL, stderr=stderr, env={**os.environ, "MUJOCO_GL": "egl"})
    try:
        deadline = time.monotonic() + 90
        while not (run / "model_0.pt").exists():
            assert launcher.poll() is None and time.monotonic() < deadline, err.read_text()
            time.sleep(0.2)
        (victim,) = _children_with_rank(launcher.pid, 1)
        os.kill(victim, signal.SIGKILL)
        rc = launcher.wait(timeout=60)
    finally:
        if launcher.poll() is None:
            launcher.kill()
    text = err.read_text()
    errors = [line for line in text.splitlines() if "error" in line.lower()]
    assert rc == 1, text
    assert "Traceback" not in text, text
    # the survivor's one line and the launcher's one line naming the killed rank
    assert len(errors) == 2, text
    assert any("rank 0 of 2: another rank stopped" in line and "last complete checkpoint" in line for line in errors), text
    assert any("rank 1 of 2 was killed by SIGKILL" in line for line in errors), text
    assert not list(run.glob(".*.partial"))
    from smsl_train.trainer.runner import latest_checkpoint

    data = torch.load(latest_checkpoint(run), weights_only=False)
    assert {"actor_state_dict", "discriminator_state_dict", "acsm"} <= set(data)


def test_nproc_that_does_not_divide_the_environments_is_one_line(tmp_path, clip_dir, capsys):
    rc = cli_main(["train", "--motions", str(clip_dir), "--num-envs", "16", "--nproc", "3", "--out",
                   str(tmp_path / "run")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--nproc" in err[0] and "16" in err[0]
    assert not (tmp_path / "run").exists()


def test_the_launcher_names_the_rank_that_failed_first():
    from types import SimpleNamespace

    from smsl_train.trainer.launch import first_cause

    def failed(**codes):
        return {int(r[1:]): SimpleNamespace(exitcode=c) for r, c in codes.items()}

    # rank 1 was killed; rank 0 lost its peer (status 3) or torchrun stopped it (SIGTERM) first
    assert first_cause(failed(r0=3, r1=-signal.SIGKILL))[0] == 1
    assert first_cause(failed(r0=-signal.SIGTERM, r1=-signal.SIGKILL))[0] == 1
    assert first_cause(failed(r0=3, r1=3, r2=1))[0] == 2  # rank 2 raised
    assert first_cause(failed(r0=3, r1=3))[0] == 0  # nothing else known: the lowest rank


def test_a_signal_to_one_rank_stops_all_after_the_same_iteration_and_saves_it(two_ranks):
    r0, r1 = (torch.load(two_ranks / f"rank{r}.pt") for r in range(2))
    assert r0["stopped_after"] == r1["stopped_after"] == 0  # rank 0 got no signal and stopped with rank 1
    data = torch.load(two_ranks / "stopped" / "model_0.pt", weights_only=False)
    assert data["iter"] == 0 and not (two_ranks / "stopped" / "model_1.pt").exists()
