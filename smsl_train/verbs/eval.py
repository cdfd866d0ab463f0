"""``smsl-train eval``: the paper's evaluation of a checkpoint -> report.md, report.json, figures/."""

from __future__ import annotations

import argparse

from dataset_tools.files import InputError
from smsl_train.eval.config import EvalConfig

_DEFAULTS = EvalConfig()


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("eval", help="evaluate a checkpoint: survival, DTW, correspondence, t-SNE, curves -> report")
    p.add_argument("checkpoint", help="model_*.pt, or a run folder (its newest checkpoint)")
    p.add_argument("--out", default=None, help="report folder (default <run>/eval/<checkpoint name>; "
                   "with --last: <run>/eval/last_<N>)")
    p.add_argument("--last", type=int, default=None, metavar="N",
                   help="evaluate the run folder's N newest checkpoints and compare them (checkpoints.md)")
    p.add_argument("--motions", nargs="+", default=None, help="expert clips (default: the run's, from config.json)")
    p.add_argument("--agents", type=int, default=_DEFAULTS.agents, help="agents per skill pair (paper: 500)")
    p.add_argument("--steps", type=int, default=_DEFAULTS.steps, help="steps per survival run (paper: 1,000)")
    p.add_argument("--switch-step", type=int, default=_DEFAULTS.switch_step, help="command switch (paper: 500)")
    p.add_argument("--terrains", nargs="+", choices=("flat", "rough"), default=list(_DEFAULTS.terrains),
                   help="grounds of the survival runs (default: flat rough)")
    p.add_argument("--start", choices=("expert", "stand"), default=_DEFAULTS.start,
                   help="survival start: frame 0 of the first skill's first clip, or the default pose")
    p.add_argument("--dtw-agents", type=int, default=_DEFAULTS.dtw_agents, help="agents per command for DTW")
    p.add_argument("--dtw-steps", type=int, default=_DEFAULTS.dtw_steps, help="steps per command (paper: 500)")
    p.add_argument("--tsne-agents", type=int, default=_DEFAULTS.tsne_agents, help="recorded agents per pair (0: no t-SNE)")
    p.add_argument("--velocity-sweep", type=int, default=_DEFAULTS.velocity_sweep, metavar="N",
                   help="per skill, N commands evenly over the c_v range, --dtw-agents agents each: the tracking "
                        "curve and its gain (default 0: none)")
    p.add_argument("--seed", type=int, default=_DEFAULTS.seed, help=f"seed of the evaluation (default {_DEFAULTS.seed})")
    p.add_argument("--video", action="store_true", help="also render play.mp4 of the policy into the report folder")
    p.add_argument("--video-schedule", default=None,
                   help="the video's skill:c_v:seconds segments (default: trot forward, biped, trot backward)")
    p.set_defaults(func=run)


def config_from_args(args: argparse.Namespace) -> EvalConfig:
    return EvalConfig(agents=args.agents, steps=args.steps, switch_step=args.switch_step, terrains=tuple(args.terrains),
                      start=args.start, dtw_agents=args.dtw_agents, dtw_steps=args.dtw_steps,
                      tsne_agents=args.tsne_agents, seed=args.seed, velocity_sweep=args.velocity_sweep)


def run(args: argparse.Namespace) -> int:
    from smsl_train.eval.evaluate import evaluate_checkpoint

    if args.last is not None:
        return run_last(args)

    paths = evaluate_checkpoint(args.checkpoint, args.out, config_from_args(args), motion_paths=args.motions,
                                video=args.video, video_schedule=args.video_schedule)
    print(f"eval: wrote {paths.markdown} and {paths.json} ({len(paths.figures)} figures in {paths.folder / 'figures'})")
    if paths.video is not None:
        print(f"eval: video {paths.video}")
    return 0


def run_last(args: argparse.Namespace) -> int:
    from smsl_train.eval.checkpoints import evaluate_newest_checkpoints

    if args.video:
        raise InputError("--video renders one checkpoint; leave it out with --last")
    out = evaluate_newest_checkpoints(args.checkpoint, args.last, config_from_args(args), args.out,
                                      motion_paths=args.motions)
    print(f"eval: compared {len(out.reports)} checkpoints in {out.markdown} and {out.json}")
    return 0
