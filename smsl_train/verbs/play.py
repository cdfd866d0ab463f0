"""``smsl-train play``: MP4 or GIF of a trained policy following a command schedule (MUJOCO_GL=egl)."""

from __future__ import annotations

import argparse
from pathlib import Path

DEFAULT_SCHEDULE = "quadruped:0.3:4,biped:0.2:5,quadruped:-0.3:4"


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("play", help="render a trained policy under a command schedule to an MP4 or a GIF")
    p.add_argument("run", help="run folder")
    p.add_argument("--checkpoint", default=None, help="model_*.pt (default: the newest)")
    p.add_argument("--out", required=True, help="output video: .mp4, or .gif (a looping animation for a web page)")
    p.add_argument("--schedule", default=DEFAULT_SCHEDULE,
                   help=f"comma-separated skill:c_v:seconds segments (default {DEFAULT_SCHEDULE})")
    p.add_argument("--num-envs", type=int, default=2, help="environments simulated (default 2)")
    p.add_argument("--envs", type=int, nargs="+", default=[0], help="environment indices to render, side by side")
    p.add_argument("--width", type=int, default=480, help="video width per environment, pixels (default 480)")
    p.add_argument("--height", type=int, default=360, help="video height, pixels (default 360)")
    p.add_argument("--every", type=int, default=1, metavar="K",
                   help="keep every K-th frame (default 1: the 50 Hz control rate; 2 halves a GIF's size)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dataset_tools.files import InputError
    from smsl_train.env import SkillEnv
    from smsl_train.env.backends import on_cpu_physics
    from smsl_train.trainer.play import parse_schedule, play, play_env_config
    from smsl_train.trainer.runner import load_actor, load_motions, read_run_config, resolve_checkpoint

    schedule = parse_schedule(args.schedule)
    if args.every < 1:
        raise InputError(f"--every {args.every}: keep at least every frame (K >= 1)")
    if Path(args.out).suffix.lower() not in (".mp4", ".gif"):
        raise InputError("output must end in .mp4 or .gif", args.out)
    cfg, paths = read_run_config(args.run, need_clips=False)
    if cfg.cassi.enabled:  # its env adds z to the observation; this evaluation knows only the SMSL skills
        raise InputError("a Cassi baseline run: evaluate it with `smsl-train experiment sta --runs RUN` (docs/cassi.md)", args.run)
    checkpoint = resolve_checkpoint(args.run, args.checkpoint)
    existing = [p for p in paths if p.is_file()]
    env_cfg = play_env_config(on_cpu_physics(cfg.env), args.num_envs, schedule, 0.02)  # videos: CPU physics
    env = SkillEnv(env_cfg, expert=load_motions(existing) if existing else None)
    actor = load_actor(checkpoint, cfg, env)
    path = play(actor, env, schedule, args.out, env_ids=args.envs, width=args.width, height=args.height,
                every=args.every)
    print(f"play: wrote {path} ({checkpoint.name}, schedule {args.schedule})")
    return 0
