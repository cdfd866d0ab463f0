"""``smsl-train train``: train a policy from expert clips with a preset (smsl, no-sta, no-acsm, amp;
cassi, cassi-pos, cassi-sta: the section 5.1 baseline, docs/cassi.md)."""

from __future__ import annotations

import argparse
import dataclasses
import textwrap
import time
from pathlib import Path

from dataset_tools.files import InputError
from smsl_train.env.backends import BACKENDS
from smsl_train.trainer.config import PRESET_HELP, PRESETS, SIZE_HELP, SIZES, preset, with_overrides


def add_parser(sub: argparse._SubParsersAction) -> None:
    lines = [textwrap.fill(text, 100, initial_indent=f"  --{flag} {name:{16 - len(flag)}s}", subsequent_indent=" " * 21)
             for flag, table in (("preset", PRESET_HELP), ("size", SIZE_HELP)) for name, text in table.items()]
    p = sub.add_parser(
        "train", help="train a policy (AMP + STA + ACSM on PPO) from expert clips",
        description=textwrap.fill(
            "Train a policy from expert clips. A run stops at its preset's iteration count, so the same command "
            "and seed give the same policy on any machine (up to floating-point differences between CPUs); after "
            "the first iterations it prints the estimated time to the end.", 100),
        epilog="presets and sizes:\n" + "\n".join(lines), formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--preset", choices=PRESETS, default="smsl", help="what is trained (see below; default smsl)")
    p.add_argument("--size", choices=SIZES, default="cpu", help="how large (see below; default cpu)")
    p.add_argument("--motions", default=None,
                   help="folder of clips (*.mcap) or one clip file (default motions; the cassi presets: motions/cassi)")
    p.add_argument("--out", default=None, help="run folder (default runs/<preset>-<UTC time>)")
    p.add_argument("--iterations", type=int, default=None, help="iterations to train (default: the preset's)")
    p.add_argument("--num-envs", type=int, default=None, help="parallel environments (default: the size's)")
    p.add_argument("--seed", type=int, default=0, help="seed of torch and of the environments (default 0)")
    p.add_argument("--save-interval", type=int, default=None, help="iterations between checkpoints")
    p.add_argument("--update-threads", type=int, default=None, help="torch threads of the learning update")
    p.add_argument("--backend", choices=BACKENDS, default=None,
                   help="physics: cpu = mujoco.batch on C threads (default), mjx = MuJoCo MJX on JAX (docs/gpu.md)")
    p.add_argument("--device", default=None, metavar="cpu|cuda",
                   help="where physics, env tensors and networks run (default cpu; cuda runs the physics on MJX)")
    p.add_argument("--time-limit", type=float, default=None, metavar="MINUTES",
                   help="also stop after the iteration that passes this wall-clock budget, saving a checkpoint "
                        "(default: none; the policy then depends on the machine's speed)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
                   help="change one config value by its dotted path, e.g. env.rewards.w_biped_velocity=4 "
                        "(repeatable; checked against the field's type; the run's config.json records the result)")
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
    cfg = with_physics(cfg, args.backend, args.device)
    paths = find_motions(args.motions or ("motions/cassi" if cfg.cassi.enabled else "motions"))
    out = Path(args.out or f"runs/{args.preset}-{time.strftime('%Y%m%d-%H%M%S', time.gmtime())}")
    info = distributed.rank_info()
    if args.nproc != 1 or info.distributed:
        distributed.envs_per_rank(cfg.env.num_envs, info.world_size if info.distributed else args.nproc)
    if args.nproc > 1 and not info.distributed:  # the launcher: start the ranks, each runs this verb
        from smsl_train.trainer.launch import launch_local

        return launch_local(args.nproc, [*args.argv, *([] if args.out else ["--out", str(out)])])
    if info.distributed and args.nproc not in (1, info.world_size):
        raise InputError(f"--nproc {args.nproc} under torchrun, which started {info.world_size} processes "
                         "(leave --nproc out there)")
    motions = load_motions(paths, unlabelled=cfg.cassi.enabled)
    runner = build_runner(cfg, motions, log_dir=out, motion_paths=paths)
    minutes = cfg.time_limit_min if args.time_limit is None else (args.time_limit or None)
    if args.iterations is not None and args.iterations < 1:
        raise InputError(f"--iterations must be at least 1, got {args.iterations}")
    last = train(runner, args.iterations or cfg.max_iterations, time_limit_s=None if minutes is None else 60.0 * minutes)
    distributed.destroy_process_group()
    if info.is_main:
        print(f"train: wrote {last} (run folder {out})")
    return 0


def with_physics(cfg, backend: str | None, device: str | None):
    """``cfg`` with the physics backend and device of the options (``--device cuda`` alone
    means MJX: the CPU backend has no GPU), checked here so that a missing GPU or package is
    one line before anything is written."""
    from smsl_train.env.backends import check_physics

    device = device or cfg.env.device
    backend = backend or ("mjx" if device.startswith("cuda") else cfg.env.backend)
    env = dataclasses.replace(cfg.env, backend=backend, device=device)
    check_physics(env)
    return dataclasses.replace(cfg, env=env, device=device)
