"""``smsl-train train``: train a policy from expert clips with a preset (smsl, no-sta, no-acsm, amp)."""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

from smsl_train.trainer.config import PRESETS, SIZES, preset, with_overrides


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train a policy (AMP + STA + ACSM on PPO) from expert clips")
    p.add_argument("--preset", choices=PRESETS, default="smsl")
    p.add_argument("--size", choices=SIZES, default="cpu", help="cpu: 1,024 envs for 2 cores; paper: 4,096 envs")
    p.add_argument("--motions", default="motions", help="folder of clips (*.mcap) or one clip file")
    p.add_argument("--out", default=None, help="run folder (default runs/<preset>-<UTC time>)")
    p.add_argument("--iterations", type=int, default=None, help="default: the preset's")
    p.add_argument("--num-envs", type=int, default=None)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--save-interval", type=int, default=None, help="iterations between checkpoints")
    p.add_argument("--update-threads", type=int, default=None, help="torch threads of the learning update")
    p.add_argument("--time-limit", type=float, default=None, metavar="MINUTES",
                   help="stop after the iteration that passes this wall-clock budget, saving a checkpoint "
                        "(default: the preset's: 60 for the cpu size, none for paper; 0: none)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
                   help="change one config value by its dotted path, e.g. env.rewards.w_biped_velocity=4 "
                        "(repeatable; the run's config.json records the result)")
    p.add_argument("--nproc", type=int, default=1,
                   help="data-parallel processes on this machine (torchrun; the environments are divided among "
                        "them; docs/distributed.md)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from smsl_train.trainer import distributed
    from smsl_train.trainer.runner import build_runner, find_motions, load_motions, train

    cfg = preset(args.preset, args.size, seed=args.seed)
    cfg = with_overrides(cfg, args.overrides)
    if args.num_envs is not None:
        cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, num_envs=args.num_envs))
    if args.save_interval is not None:
        cfg = dataclasses.replace(cfg, save_interval=args.save_interval)
    if args.update_threads is not None:
        cfg = dataclasses.replace(cfg, update_threads=args.update_threads)
    paths = find_motions(args.motions)
    out = Path(args.out or f"runs/{args.preset}-{time.strftime('%Y%m%d-%H%M%S', time.gmtime())}")
    info = distributed.rank_info()
    if args.nproc != 1 or info.distributed:
        distributed.envs_per_rank(cfg.env.num_envs, info.world_size if info.distributed else args.nproc)
    if args.nproc > 1 and not info.distributed:  # the launcher: start the ranks, each runs this verb
        from smsl_train.trainer.launch import launch_local

        return launch_local(args.nproc, [*args.argv, *([] if args.out else ["--out", str(out)])])
    if info.distributed and args.nproc not in (1, info.world_size):
        raise ValueError(f"--nproc {args.nproc} under torchrun, which started {info.world_size} processes "
                         "(leave --nproc out there)")
    motions = load_motions(paths)
    runner = build_runner(cfg, motions, log_dir=out, motion_paths=paths)
    minutes = cfg.time_limit_min if args.time_limit is None else (args.time_limit or None)
    last = train(runner, args.iterations or cfg.max_iterations, time_limit_s=None if minutes is None else 60.0 * minutes)
    distributed.destroy_process_group()
    if info.is_main:
        print(f"train: wrote {last} (run folder {out})")
    return 0
