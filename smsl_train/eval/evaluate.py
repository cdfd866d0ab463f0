"""The whole evaluation of a policy (paper section 5): survival, DTW with and without observation
noise, command-to-skill correspondence, t-SNE, velocity tracking, training curves.

    results = evaluate_policy(policy, train_env_cfg, motions, references, EvalConfig())
    paths = write_report(results, "out/", info)                # report.md, report.json, figures/*.png
    evaluate_checkpoint("runs/smsl/model_1499.pt", "runs/smsl/eval")   # the two above for a checkpoint
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from dataset_tools.files import InputError
from smsl_train.env import ExpertMotion
from smsl_train.env.config import EnvConfig
from smsl_train.eval.config import EvalConfig
from smsl_train.eval.dtw import Correspondence, correspondence
from smsl_train.eval.rollout import Policy
from smsl_train.eval.survival import SurvivalResult, survival
from smsl_train.eval.tracking import (
    CommandRollouts,
    ReferenceClip,
    SkillCommand,
    VelocitySweep,
    command_rollouts,
    commands_for,
    load_references,
    velocity_sweep,
    window_length,
)
from smsl_train.eval.tsne import TsnePoints, collect_points, embed


@dataclass
class TsneResult:
    points: TsnePoints
    embedding: np.ndarray  # (P, 2)
    kl_divergence: float


@dataclass
class EvalResults:
    config: EvalConfig
    survival: list[SurvivalResult]
    commands: list[SkillCommand]
    references: list[ReferenceClip]
    rollouts: list[CommandRollouts]  # one per noise condition (config.noise order)
    correspondence: list[Correspondence]  # one per noise condition
    tsne: TsneResult | None
    scalars: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)  # training logs
    seconds: dict[str, float] = field(default_factory=dict)  # wall time per part
    sweeps: list[VelocitySweep] = field(default_factory=list)  # EvalConfig.velocity_sweep, per skill

    def own_clip_dtw(self) -> np.ndarray:
        """(conditions, commands) mean DTW of each command against its own clip (Tables 3-4)."""
        return np.array([[c.mean[k, cmd.clip] for k, cmd in enumerate(self.commands)] for c in self.correspondence])


def evaluate_policy(policy: Policy, train_env: EnvConfig, motions: Sequence[ExpertMotion] | None,
                    references: Sequence[ReferenceClip], cfg: EvalConfig, run_dir: str | Path | None = None,
                    progress: bool = True) -> EvalResults:
    """Every measurement of the report for ``policy`` in the training env ``train_env``."""
    from smsl_train.eval.logs import read_scalars

    seconds: dict[str, float] = {}
    torch.manual_seed(cfg.seed)
    results = []
    tsne_terrain = "flat" if "flat" in cfg.terrains else (cfg.terrains[0] if cfg.terrains else None)
    for terrain in cfg.terrains:
        t0 = time.perf_counter()
        results.append(survival(policy, train_env, motions, terrain, cfg,
                                record_per_pair=cfg.tsne_agents if terrain == tsne_terrain else 0,
                                progress=progress))
        seconds[f"survival_{terrain}"] = time.perf_counter() - t0
    commands = commands_for(references, train_env.commands.velocity_range)
    window = window_length(references, cfg.dtw_steps)
    rollouts, corrs = [], []
    for cond in cfg.noise:
        t0 = time.perf_counter()
        ro = command_rollouts(policy, train_env, motions, commands, window, cfg, cond, progress=progress)
        rollouts.append(ro)
        corrs.append(correspondence(ro.trajectories, [r.q[:window] for r in references], [c.name for c in commands],
                                    [r.name for r in references], expected=[c.clip for c in commands]))
        seconds[f"commands_{cond.name}"] = time.perf_counter() - t0
    sweeps = []
    if cfg.velocity_sweep:
        t0 = time.perf_counter()
        sweeps = velocity_sweep(policy, train_env, motions, cfg, progress=progress)
        seconds["velocity_sweep"] = time.perf_counter() - t0
    tsne = None
    if tsne_terrain is not None and cfg.tsne_agents > 0:
        t0 = time.perf_counter()
        sr = results[cfg.terrains.index(tsne_terrain)]
        pts = collect_points(sr.rollout, sr.pairs, min(cfg.tsne_agents, cfg.agents), cfg.switch_step,
                             cfg.transition_steps, references, cfg.tsne_points)
        if progress:
            print(f"eval: t-SNE of {len(pts.x)} joint-position points")
        y, kl = embed(pts.x, cfg.tsne_perplexity, cfg.seed)
        tsne = TsneResult(pts, y, kl)
        seconds["tsne"] = time.perf_counter() - t0
    scalars = read_scalars(run_dir) if run_dir is not None else {}
    return EvalResults(cfg, results, commands, list(references), rollouts, corrs, tsne, scalars, seconds, sweeps)


def resolve_eval_target(target: str | Path) -> tuple[Path, Path]:
    """(run folder, checkpoint) of a checkpoint file or a run folder (its newest checkpoint)."""
    from smsl_train.trainer.runner import latest_checkpoint

    path = Path(target)
    if path.is_dir():
        return path, latest_checkpoint(path)
    if path.is_file():
        return path.parent, path
    raise InputError("no such checkpoint or run folder", path)


def evaluate_checkpoint(target: str | Path, out_dir: str | Path | None = None, cfg: EvalConfig | None = None,
                        motion_paths: Sequence[str | Path] | None = None, video: bool = False,
                        video_schedule: str | None = None, progress: bool = True):
    """Evaluate a checkpoint (or a run folder's newest), write the report; returns ReportPaths."""
    from smsl_train.env import SkillEnv
    from smsl_train.env.backends import on_cpu_physics
    from smsl_train.eval.report import write_report
    from smsl_train.trainer.runner import load_actor, load_motions, read_run_config

    cfg = cfg or EvalConfig()
    run_dir, checkpoint = resolve_eval_target(target)
    train_cfg, paths = read_run_config(run_dir, need_clips=motion_paths is None)
    if train_cfg.cassi.enabled:  # its env adds z to the observation; this evaluation knows only the SMSL skills
        raise InputError("a Cassi baseline run: evaluate it with `smsl-train experiment sta --runs RUN` (docs/cassi.md)", run_dir)
    # The evaluation runs on the reference CPU physics (flat and rough) whatever the policy was
    # trained on: the backends simulate the same physics and only the CPU one has the rough terrain.
    train_cfg = dataclasses.replace(train_cfg, env=on_cpu_physics(train_cfg.env), device="cpu")
    if motion_paths is not None:
        paths = [Path(p) for p in motion_paths]
    missing = [p for p in paths if not Path(p).is_file()]
    if missing:
        raise InputError(f"expert clip of the run is missing ({len(missing)} of {len(paths)}); "
                         "give the clips with --motions", missing[0])
    if not paths:
        raise InputError("the run names no expert clips; give them with --motions", run_dir)
    motions = load_motions(paths)
    out = Path(out_dir) if out_dir is not None else run_dir / "eval" / checkpoint.stem
    env = SkillEnv(dataclasses.replace(train_cfg.env, num_envs=2), expert=motions)
    actor = load_actor(checkpoint, train_cfg, env)
    references = load_references(paths, env.dt)

    def policy(obs):
        return actor(obs)

    t0 = time.perf_counter()
    results = evaluate_policy(policy, train_cfg.env, motions, references, cfg, run_dir=run_dir, progress=progress)
    video_path = None
    if video:
        from smsl_train.trainer.play import parse_schedule, play, play_env_config

        schedule = parse_schedule(video_schedule or DEMO_SCHEDULE)
        play_env = SkillEnv(play_env_config(train_cfg.env, 1, schedule, env.dt), expert=motions)
        t1 = time.perf_counter()
        video_path = play(actor, play_env, schedule, out / "play.mp4", width=320, height=240, progress=progress)
        results.seconds["video"] = time.perf_counter() - t1
    results.seconds["total"] = time.perf_counter() - t0
    info = {
        "checkpoint": str(checkpoint),
        "run": str(run_dir),
        "preset": train_cfg.name,
        "iteration": _checkpoint_iteration(checkpoint),
        "clips": [str(p) for p in paths],
        "video": None if video_path is None else video_path.name,
        "video_schedule": (video_schedule or DEMO_SCHEDULE) if video else None,
    }
    return write_report(results, out, info)


# The video's command schedule: trot forward, rear up and walk on the hind legs, come down, trot backward.
DEMO_SCHEDULE = "quadruped:0.3:3,biped:0.2:4,quadruped:-0.2:3"


def _checkpoint_iteration(path: Path) -> int | None:
    from smsl_train.trainer.checkpoint_file import read_checkpoint

    return int(read_checkpoint(path)["iter"])

