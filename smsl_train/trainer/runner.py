"""Build and run SMSL training: clips -> env -> rsl-rl OnPolicyRunner with AMPPPO.

    cfg = preset("smsl", "cpu")
    runner = build_runner(cfg, load_motions(["motions/trot.mcap", ...]), log_dir="runs/x")
    train(runner, iterations=100)          # checkpoints every cfg.save_interval, Ctrl-C saves

A run folder holds ``config.json`` (the TrainConfig and the clip paths), TensorBoard event files,
``model_<it>.pt`` checkpoints (PPO, discriminator, replay, STA buffer, ACSM state) and
``exported/`` (see export.py).

Under torchrun (docs/distributed.md) each process builds the runner for its rank
(:func:`rank_config`: its share of the environments and threads, seed + rank); rank 0 alone
writes the run folder; every rank stops at the same iteration (time limit, Ctrl-C or SIGTERM are
decided together at the end of an iteration), and a rank that loses a peer raises
:class:`~smsl_train.trainer.distributed.PeerLost`.
"""

from __future__ import annotations

import os
import re
import signal
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path

import torch
from rsl_rl.runners import OnPolicyRunner
from rsl_rl.utils.logger import Logger

from dataset_tools.files import InputError, write_atomic
from smsl_train.env import SKILLS, ExpertMotion, SkillEnv
from smsl_train.trainer import distributed
from smsl_train.trainer.checkpoint_file import read_checkpoint
from smsl_train.trainer.config import TrainConfig, to_dict
from smsl_train.trainer.run_folder import read_run_config, read_run_world_size, write_run_config  # noqa: F401 (API)

ALGORITHM = "smsl_train.trainer.amp_ppo:AMPPPO"


def clip_skill(label: str | None, path: object) -> str:
    """Env skill of a clip's label: a name of SKILLS, or a label starting with 'biped' / 'quad' or
    'trot' (e.g. 'biped_walk', 'trot_forward')."""
    if label in SKILLS:
        return label
    low = (label or "").lower()
    if low.startswith("biped"):
        return "biped"
    if low.startswith(("quad", "trot")):
        return "quadruped"
    raise InputError(f"clip skill label {label!r} names no skill (known: {', '.join(SKILLS)}, biped*, quad*, trot*)", path)


def find_motions(folder: str | Path) -> list[Path]:
    folder = Path(folder)
    if folder.is_file():
        return [folder]
    if not folder.is_dir():
        raise InputError("no such clip file or folder", folder)
    paths = sorted(folder.glob("*.mcap"))
    if not paths:
        raise InputError("no expert clips (*.mcap) in this folder; make or copy clips there first", folder)
    return paths


def load_motions(paths: Sequence[str | Path], unlabelled: bool = False) -> list[ExpertMotion]:
    """The clips as ExpertMotions of the env's skills; ``unlabelled``: every clip is the quadruped
    skill whatever its label (the Cassi baseline's six gaits, whose labels it is not given)."""
    from dataset_tools import load_clip

    motions = []
    for p in paths:
        clip = load_clip(p)
        skill = "quadruped" if unlabelled else clip_skill(clip.skill, p)
        motions.append(ExpertMotion.from_clip(clip, skill=skill, name=Path(p).stem))
    if not motions:
        raise InputError("no expert clips given")
    return motions


def rsl_rl_config(cfg: TrainConfig) -> dict:
    """The train_cfg dict of rsl-rl's OnPolicyRunner for a TrainConfig."""
    p = cfg.ppo
    return {
        "num_steps_per_env": p.num_steps_per_env,
        "save_interval": cfg.save_interval,
        "obs_groups": {"actor": ["policy"], "critic": ["critic"]},
        "logger": "tensorboard",
        "run_name": cfg.name,
        "algorithm": {
            "class_name": ALGORITHM,
            "num_learning_epochs": p.num_learning_epochs,
            "num_mini_batches": p.num_mini_batches,
            "learning_rate": p.learning_rate,
            "gamma": p.gamma,
            "lam": p.lam,
            "entropy_coef": p.entropy_coef,
            "desired_kl": p.desired_kl,
            "clip_param": p.clip_param,
            "max_grad_norm": p.max_grad_norm,
            "use_mixed_precision": p.use_mixed_precision,
            "amp": to_dict(cfg.amp),
            "sta": to_dict(cfg.sta),
            "acsm": to_dict(cfg.acsm),
            "seed": cfg.seed,
            "update_threads": cfg.update_threads,
        },
        "actor": {
            "class_name": "MLPModel",
            "hidden_dims": list(p.actor_hidden_dims),
            "activation": p.activation,
            "obs_normalization": True,
            "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": p.init_noise_std},
        },
        "critic": {
            "class_name": "MLPModel",
            "hidden_dims": list(p.critic_hidden_dims),
            "activation": p.activation,
            "obs_normalization": True,
        },
    }


class TimeBudgetReached(Exception):
    """Raised after the iteration that used up train(time_limit_s=...); train() saves and returns."""


class StopRequested(Exception):
    """A distributed run's Ctrl-C or SIGTERM, acted on by all ranks after the same iteration."""


class SMSLLogger(Logger):
    """rsl-rl's logger plus the algorithm's per-iteration quantities (AMP, STA, ACSM, timings)."""

    def __init__(self, alg, **kwargs):
        super().__init__(**kwargs)
        self.alg = alg
        # Called after each iteration's log with (iteration, this logger): a progress display (train(progress=...)).
        self.on_iteration = None
        # time.monotonic() after which the run stops at the end of the iteration (train(time_limit_s=...)).
        self.deadline: float | None = None
        # Set by a distributed run's signal handler: stop after this iteration (all ranks together).
        self.stop_requested = False
        # (iteration, time.monotonic()) at the end of this learn() call's first iteration: the
        # estimate of the time to the end counts from there (the first iteration includes set-up).
        self._first: tuple[int, float] | None = None

    def log(self, it: int, start_it: int, total_it: int, collect_time: float, learn_time: float, **kwargs) -> None:
        if it == start_it:
            self._first = None
        if self.writer is not None:
            stats = dict(self.alg.iteration_stats)
            steps = self.cfg["num_steps_per_env"] * self.num_envs * self.gpu_world_size
            stats["Perf/policy_steps_per_s"] = steps / max(collect_time + learn_time, 1e-9)
            for key, value in stats.items():
                self.writer.add_scalar(key, value, it)
            keys = ("AMP/d_expert", "AMP/d_policy", "Reward/style_mean", "Reward/goal_mean", "STA/buffer_size",
                    "STA/reset_share", *(f"ACSM/probability_{s}" for s in SKILLS))
            line = "  ".join(f"{k.split('/')[1]}={stats[k]:.3g}" for k in keys if k in stats)
            eta = self.time_to_end(it, start_it, total_it)
            print(f"[smsl it {it}/{total_it - 1}{'' if eta is None else ', ' + _clock(eta) + ' to go'}] {line}")
        super().log(it=it, start_it=start_it, total_it=total_it, collect_time=collect_time, learn_time=learn_time,
                    **kwargs)
        if self.on_iteration is not None:
            self.on_iteration(it, self)
        eta = self.time_to_end(it, start_it, total_it)
        if eta is not None and it == self._first[0] + ETA_AFTER and not self.disable_logs:  # rank 0 only
            per = (time.monotonic() - self._first[1]) / ETA_AFTER
            print(f"smsl-train: {per:.2f} s per iteration: about {_clock(eta)} to the end (iteration "
                  f"{total_it - 1})", file=sys.stderr, flush=True)
        past_deadline = self.deadline is not None and time.monotonic() >= self.deadline
        if self.gpu_world_size > 1:  # one rank alone must not stop: the others would wait for it
            interrupt = distributed.any_rank(self.stop_requested)
            past_deadline = distributed.any_rank(past_deadline)
            if interrupt:
                raise StopRequested(it)
        if past_deadline:
            raise TimeBudgetReached(it)

    def time_to_end(self, it: int, start_it: int, total_it: int) -> float | None:
        """Seconds to the end of iteration ``total_it - 1`` at the mean pace since this learn()
        call's first iteration; None until ETA_AFTER iterations have been timed."""
        if self._first is None or self._first[0] < start_it:  # a new learn() call
            self._first = (it, time.monotonic())
        done = it - self._first[0]
        if done < ETA_AFTER:
            return None
        return (time.monotonic() - self._first[1]) / done * (total_it - 1 - it)


# Iterations timed before the time to the end is estimated (the pace settles after the first few).
ETA_AFTER = 3


def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


class SMSLRunner(OnPolicyRunner):
    """OnPolicyRunner with AMPPPO attached to the env and clips, and the SMSL logger."""

    def __init__(self, env: SkillEnv, train_cfg: dict, motions: Sequence[ExpertMotion], log_dir: str | None = None,
                 device: str = "cpu"):
        super().__init__(env, train_cfg, log_dir=log_dir, device=device)
        self.alg.attach(env, motions)
        self.logger = SMSLLogger(
            self.alg, log_dir=log_dir, cfg=self.cfg, env_cfg=env.cfg, num_envs=env.num_envs,
            is_distributed=self.is_distributed, gpu_world_size=self.gpu_world_size,
            gpu_global_rank=self.gpu_global_rank, device=self.device,
        )

    def _configure_multi_gpu(self) -> None:
        """rsl-rl's version hard-codes NCCL and one GPU per rank; this one takes the backend from the
        device (gloo for CPU processes) and sets the same attributes and ``cfg["multi_gpu"]``."""
        info = distributed.rank_info()
        self.gpu_world_size = info.world_size
        self.is_distributed = info.distributed
        self.gpu_local_rank = info.local_rank
        self.gpu_global_rank = info.rank
        if not info.distributed:
            self.cfg["multi_gpu"] = None
            return
        self.cfg["multi_gpu"] = {"global_rank": info.rank, "local_rank": info.local_rank,
                                 "world_size": info.world_size}
        distributed.init_process_group(self.device, info)

    def save(self, path: str, infos: dict | None = None) -> None:
        """The checkpoint, written to a temporary beside ``path`` and renamed onto it (a process
        killed while saving leaves the previous checkpoints whole and no half file)."""
        saved = self.alg.save()
        saved["iter"] = self.current_learning_iteration
        saved["infos"] = infos
        write_atomic(path, lambda tmp: torch.save(saved, tmp))
        self.logger.save_model(path, self.current_learning_iteration)

    def load(self, path: str, load_cfg: dict | None = None, strict: bool = True, map_location: str | None = None):
        """OnPolicyRunner.load's steps with the checkpoint read by read_checkpoint (weights_only=True:
        rsl-rl's own load unpickles anything)."""
        loaded = read_checkpoint(path, map_location=map_location)
        if self.alg.load(loaded, load_cfg, strict):
            self.current_learning_iteration = loaded["iter"]
        self.current_learning_iteration += 1  # the checkpoint's iteration is done: continue with the next
        return loaded.get("infos")


def build_runner(cfg: TrainConfig, motions: Sequence[ExpertMotion], log_dir: str | Path | None = None,
                 motion_paths: Sequence[str | Path] = (), parent_checkpoint: str | Path | None = None) -> SMSLRunner:
    """Seed, set torch threads, make the env and the runner; write config.json into log_dir
    (with the checkpoint a new stage starts from, when given). Under torchrun: this rank's part
    (:func:`rank_config`); only rank 0 writes into log_dir."""
    run_cfg = with_native_precision(cfg)  # the whole run's: config.json records it
    info = distributed.rank_info()
    cfg = rank_config(run_cfg, info)
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.rollout_threads)
    env_cfg = cfg.env if cfg.env.seed == cfg.seed else _replace(cfg.env, seed=cfg.seed)
    if cfg.cassi.enabled:  # the Cassi baseline: z in the observation, CassiPPO (smsl_train/cassi)
        from smsl_train.cassi import setup as cassi_setup

        env, train_cfg = cassi_setup.make_env(env_cfg, cfg, motions), cassi_setup.rsl_rl_config(cfg)
    else:
        env, train_cfg = SkillEnv(env_cfg, expert=motions), rsl_rl_config(cfg)
    if not info.is_main:
        log_dir = None
    if log_dir is not None:
        log_dir = Path(log_dir)
        log_dir.mkdir(parents=True, exist_ok=True)
        write_run_config(log_dir, run_cfg, motion_paths, parent_checkpoint, world_size=info.world_size)
    return SMSLRunner(env, train_cfg, motions, log_dir=None if log_dir is None else str(log_dir),
                      device=cfg.device)


def rank_config(cfg: TrainConfig, info: distributed.RankInfo) -> TrainConfig:
    """The part of a run one rank trains: the config's environments divided by the world size,
    seed + rank (its own environments, exploration and samples), its GPU; on the CPU its share of
    the machine's cores for torch and physics threads (the config's figures are for one process
    on the whole machine). One process: ``cfg`` itself."""
    if not info.distributed:
        return cfg
    env = _replace(cfg.env, num_envs=distributed.envs_per_rank(cfg.env.num_envs, info.world_size, "WORLD_SIZE"),
                   seed=cfg.seed + info.rank)
    changes = {"seed": cfg.seed + info.rank, "device": distributed.rank_device(cfg.device, info)}
    if env.device.startswith("cuda"):  # the rank's physics (MJX) on the rank's GPU
        env = _replace(env, device=distributed.rank_device(env.device, info))
    if not cfg.device.startswith("cuda"):
        cores = os.cpu_count() or 1
        if env.nthread == 0:  # 0: all cores, now shared by the machine's ranks
            env = _replace(env, nthread=distributed.threads_per_rank(cores, info))
        changes["rollout_threads"] = distributed.threads_per_rank(cfg.rollout_threads, info)
        if cfg.update_threads:
            changes["update_threads"] = distributed.threads_per_rank(cfg.update_threads, info)
    return _replace(cfg, env=env, **changes)


def bf16_is_native(device: str) -> bool:
    """Whether bf16 autocast runs on hardware here: any accelerator, or a CPU with AMX or AVX512-BF16."""
    if not device.startswith("cpu"):
        return True
    return torch.cpu._is_amx_tile_supported() or torch.cpu._is_avx512_bf16_supported()


def with_native_precision(cfg: TrainConfig) -> TrainConfig:
    """``cfg`` with bf16 autocast of the PPO update turned off where the CPU would emulate it. On a
    2-core AMD EPYC (Zen 3, no AVX512-BF16) the CPU preset's PPO update took 7.8 s per iteration
    with it and 0.79 s in float32 (bench_trainer, 2026-12-16). Says so on stderr when it does."""
    if not cfg.ppo.use_mixed_precision or bf16_is_native(cfg.device):
        return cfg
    print("smsl-train: this CPU has no native bf16 (AMX or AVX512-BF16); the PPO update runs in float32",
          file=sys.stderr)
    return _replace(cfg, ppo=_replace(cfg.ppo, use_mixed_precision=False))


def _replace(obj, **changes):
    import dataclasses

    return dataclasses.replace(obj, **changes)


_CHECKPOINT = re.compile(r"^model_(\d+)(_interrupted)?\.pt$")  # as train() names them


def newest_checkpoints(run_dir: str | Path, n: int) -> list[Path]:
    """The ``n`` checkpoints of a run folder with the highest iterations, oldest first. The
    iteration is read from the name (``model_<it>.pt``, ``model_<it>_interrupted.pt``), not from
    the file time, which a copy changes."""
    if n < 1:
        raise InputError(f"--last must be at least 1, got {n}")  # the CLI's option
    found = []
    for path in Path(run_dir).glob("model_*.pt"):
        match = _CHECKPOINT.match(path.name)
        if match:
            found.append((int(match.group(1)), match.group(2) is not None, path))
    if not found:
        raise InputError("no checkpoint (model_<iteration>.pt) in this run folder", run_dir)
    found.sort()
    return [path for _, _, path in found[-n:]]


def latest_checkpoint(run_dir: str | Path) -> Path:
    """The run folder's checkpoint of the highest iteration (:func:`newest_checkpoints`): what
    ``resume``, ``play`` and ``eval RUN`` take when no checkpoint is named."""
    return newest_checkpoints(run_dir, 1)[-1]


def train(runner: SMSLRunner, iterations: int, progress: bool = False,
          time_limit_s: float | None = None) -> Path | None:
    """Run ``iterations`` more iterations. Ctrl-C saves ``model_<it>_interrupted.pt`` and re-raises
    KeyboardInterrupt (the CLI exits cleanly). SIGTERM (``kill``, a batch system's pre-emption; a
    job started in the background ignores Ctrl-C's SIGINT) does the same while this runs in the
    main thread. Returns the last checkpoint written.

    ``time_limit_s``: a wall-clock budget; the run stops after the first iteration that ends past
    it and saves ``model_<it>.pt`` like a finished run (a fixed-time comparison of presets).

    ``progress``: a progress bar on stderr (iteration, mean reward and episode length of finished
    episodes) instead of rsl-rl's per-iteration console block, which then goes to
    ``<run>/train.log`` (needs a log folder).

    Distributed (torchrun): Ctrl-C and SIGTERM stop every rank after the iteration that is
    running and rank 0 saves ``model_<it>.pt`` of that complete iteration (torchrun forwards the
    signals; its shutdown timeout kills what does not end); a lost peer raises
    :class:`~smsl_train.trainer.distributed.PeerLost` and saves nothing."""
    log_dir = runner.logger.log_dir
    runner.logger.deadline = None if time_limit_s is None else time.monotonic() + time_limit_s
    restore_sigterm = _defer_interrupts(runner.logger) if runner.is_distributed else _raise_interrupt_on_sigterm()
    try:
        if progress and log_dir is not None:
            _learn_with_progress(runner, iterations, Path(log_dir) / "train.log")
        else:
            runner.learn(num_learning_iterations=iterations)
        _flush_writer(runner)
    except TimeBudgetReached:
        _flush_writer(runner)
        if log_dir is not None:
            runner.save(str(Path(log_dir) / f"model_{runner.current_learning_iteration}.pt"))
            print(f"smsl-train: time limit reached after iteration {runner.current_learning_iteration}")
    except StopRequested:
        _flush_writer(runner)
        if log_dir is not None:
            path = Path(log_dir) / f"model_{runner.current_learning_iteration}.pt"
            runner.save(str(path))
            print(f"smsl-train: interrupted after iteration {runner.current_learning_iteration}, saved {path}")
        raise KeyboardInterrupt from None
    except KeyboardInterrupt:
        if log_dir is not None and not runner.is_distributed:
            path = Path(log_dir) / f"model_{runner.current_learning_iteration}_interrupted.pt"
            runner.save(str(path))
            print(f"smsl-train: interrupted, saved {path}")
        raise
    except Exception as exc:
        if runner.is_distributed and distributed.is_peer_failure(exc):
            raise distributed.PeerLost(_peer_lost_message(runner, exc)) from None
        raise
    finally:
        runner.logger.deadline = None
        restore_sigterm()
    if log_dir is None:
        return None
    return Path(log_dir) / f"model_{runner.current_learning_iteration}.pt"


def _raise_interrupt_on_sigterm():
    """Make SIGTERM raise KeyboardInterrupt; returns a function that puts the previous handler
    back (nothing to do outside the main thread, where Python cannot set handlers)."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    previous = signal.getsignal(signal.SIGTERM)
    signal.signal(signal.SIGTERM, _interrupt)
    return lambda: signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def _defer_interrupts(logger: SMSLLogger):
    """A distributed run's SIGINT and SIGTERM ask every rank to stop after this iteration
    (SMSLLogger.log decides it together). Ranks get each signal more than once (the terminal's,
    torchrun's forwarded copy), so a repeat does not mean "now"; torchrun's shutdown timeout ends a
    rank that does not stop. Returns a function that puts the previous handlers back."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None

    def request_stop(signum, frame):
        logger.stop_requested = True

    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    for sig in previous:
        signal.signal(sig, request_stop)

    def restore():
        logger.stop_requested = False
        for sig, handler in previous.items():
            signal.signal(sig, signal.SIG_DFL if handler is None else handler)

    return restore


def _peer_lost_message(runner: SMSLRunner, exc: BaseException) -> str:
    """One line: which rank noticed, the backend's reason (its first sentence, without the source
    path), and the last checkpoint that is whole (rank 0 writes them)."""
    reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    reason = re.sub(r"^\[[^\]]*\]\s*", "", reason).split(". ")[0]
    text = f"rank {runner.gpu_global_rank} of {runner.gpu_world_size}: another rank stopped ({reason})"
    log_dir = runner.logger.log_dir
    if log_dir is not None:
        try:
            text += f"; last complete checkpoint: {latest_checkpoint(log_dir)}"
        except InputError:
            text += "; no checkpoint was written yet"
    return text


def _flush_writer(runner: SMSLRunner) -> None:
    """rsl-rl leaves its TensorBoard SummaryWriter open (flushed every 10 s): flush it, so that a
    reader (smsl-train eval) right after training sees every iteration."""
    writer = getattr(runner.logger, "writer", None)
    if writer is not None and hasattr(writer, "flush"):
        writer.flush()


def _learn_with_progress(runner: SMSLRunner, iterations: int, log_path: Path) -> None:
    import contextlib
    import statistics

    from tqdm import tqdm

    bar = tqdm(total=iterations, desc="train", unit="it")

    def update(it, logger):
        text = {}
        if logger.rewbuffer:
            text["reward"] = f"{statistics.mean(logger.rewbuffer):.2f}"
            text["episode"] = f"{statistics.mean(logger.lenbuffer):.0f}"
        bar.set_postfix(text, refresh=False)
        bar.update(1)

    runner.logger.on_iteration = update
    try:
        with open(log_path, "a") as log, contextlib.redirect_stdout(log):
            runner.learn(num_learning_iterations=iterations)
    finally:
        runner.logger.on_iteration = None
        bar.close()


def load_actor(checkpoint: str | Path, cfg: TrainConfig, env: SkillEnv):
    """The trained actor (rsl-rl MLPModel with its observation normaliser) of a checkpoint, built
    for env's observations; no clips, discriminator or buffers needed."""
    from rsl_rl.models import MLPModel
    from rsl_rl.utils import resolve_class

    state = read_checkpoint(checkpoint)["actor_state_dict"]
    train_cfg = rsl_rl_config(cfg)
    actor_class, actor_cfg = resolve_class(train_cfg["actor"])
    actor: MLPModel = actor_class(env.get_observations(), train_cfg["obs_groups"], "actor", env.num_actions,
                                  **actor_cfg)
    actor.load_state_dict(state)
    return actor.eval()


def resolve_checkpoint(run_dir: str | Path, checkpoint: str | Path | None) -> Path:
    if checkpoint is None:
        return latest_checkpoint(run_dir)
    path = Path(checkpoint)
    if not path.is_absolute() and not path.exists():
        path = Path(run_dir) / path
    if not path.is_file():
        raise InputError("checkpoint not found", path)
    return path
