"""``smsl-train resume``: continue a run from its checkpoint (discriminator, normalisers, replay,
STA buffer and ACSM state restored; the environments start new episodes)."""

from __future__ import annotations

import argparse


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("resume", help="continue a training run from a checkpoint")
    p.add_argument("run", help="run folder (holds config.json and model_*.pt)")
    p.add_argument("--checkpoint", default=None, help="model_*.pt (default: the newest in the run folder)")
    p.add_argument("--iterations", type=int, required=True, help="iterations to add (at most)")
    p.add_argument("--time-limit", type=float, default=None, metavar="MINUTES",
                   help="stop after the iteration that passes this wall-clock budget (saves a checkpoint)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from smsl_train.trainer.runner import build_runner, load_motions, read_run_config, resolve_checkpoint, train

    cfg, paths = read_run_config(args.run)
    checkpoint = resolve_checkpoint(args.run, args.checkpoint)
    runner = build_runner(cfg, load_motions(paths), log_dir=args.run, motion_paths=paths)
    runner.load(str(checkpoint))
    print(f"resume: {checkpoint}, continuing at iteration {runner.current_learning_iteration}")
    last = train(runner, args.iterations, time_limit_s=None if args.time_limit is None else 60.0 * args.time_limit)
    print(f"resume: wrote {last}")
    return 0
