"""``smsl-train resume``: continue a run from its checkpoint (discriminator, normalisers, replay,
STA buffer and ACSM state restored; the environments start new episodes). With ``--set`` and
``--out`` it starts a new stage (a curriculum step, a fine-tune) from the checkpoint with changed
config values, in its own run folder, so that each folder's config.json describes its checkpoints."""

from __future__ import annotations

import argparse


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("resume", help="continue a training run from a checkpoint")
    p.add_argument("run", help="run folder (holds config.json and model_*.pt)")
    p.add_argument("--checkpoint", default=None, help="model_*.pt (default: the newest in the run folder)")
    p.add_argument("--iterations", type=int, required=True, help="iterations to add (at most)")
    p.add_argument("--time-limit", type=float, default=None, metavar="MINUTES",
                   help="stop after the iteration that passes this wall-clock budget (saves a checkpoint)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
                   help="change one config value by its dotted path for the new stage (needs --out)")
    p.add_argument("--out", default=None, help="run folder of the new stage (default: continue in RUN)")
    p.add_argument("--nproc", type=int, default=None,
                   help="data-parallel processes on this machine (default: as many as the run was trained with; "
                        "resume needs the same number, docs/distributed.md)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dataset_tools.files import InputError
    from smsl_train.trainer import distributed
    from smsl_train.trainer.checkpoint_file import read_checkpoint
    from smsl_train.trainer.config import with_overrides
    from smsl_train.trainer.runner import (
        build_runner,
        load_motions,
        read_run_config,
        read_run_world_size,
        resolve_checkpoint,
        train,
    )

    cfg, paths = read_run_config(args.run)
    trained_with = read_run_world_size(args.run)
    info = distributed.rank_info()
    nproc = info.world_size if info.distributed else (args.nproc or trained_with)
    if nproc != trained_with:  # each rank's environments, seed and STA buffer are its share of the run
        raise InputError(f"the run was trained with {trained_with} process(es); resume it with --nproc {trained_with} "
                         f"(not {nproc})", args.run)
    checkpoint = resolve_checkpoint(args.run, args.checkpoint)
    if args.overrides and args.out is None:
        raise InputError("--set changes the config: give --out for the new stage's run folder "
                         "(the run's own config.json describes its checkpoints)")
    cfg = with_overrides(cfg, args.overrides)
    read_checkpoint(checkpoint)  # refuse an unreadable or unsafe file before the run folder is touched
    if nproc > 1 and not info.distributed:  # the launcher: start the ranks, each runs this verb
        from smsl_train.trainer.launch import launch_local

        distributed.envs_per_rank(cfg.env.num_envs, nproc)
        return launch_local(nproc, [*args.argv, *([] if args.nproc else ["--nproc", str(nproc)])])
    runner = build_runner(cfg, load_motions(paths, unlabelled=cfg.cassi.enabled), log_dir=args.out or args.run,
                          motion_paths=paths,
                          parent_checkpoint=checkpoint if args.out else None)
    try:
        runner.load(str(checkpoint))
    except RuntimeError as exc:  # torch's state-dict mismatch: the changed config changed a network's shape
        first = str(exc).strip().splitlines()[0]
        raise InputError(f"checkpoint does not fit this config ({first})", checkpoint) from None
    if info.is_main:
        print(f"resume: {checkpoint}, continuing at iteration {runner.current_learning_iteration}")
    last = train(runner, args.iterations, time_limit_s=None if args.time_limit is None else 60.0 * args.time_limit)
    distributed.destroy_process_group()
    if info.is_main:
        print(f"resume: wrote {last}")
    return 0
