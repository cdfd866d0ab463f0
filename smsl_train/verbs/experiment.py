"""``smsl-train experiment ablation``: train smsl, no-sta, no-acsm and amp over seeds, evaluate,
compare (paper section 5.3). The CPU default is short; --iterations and --seeds scale it up.
Its preset x seed jobs run one after the other, in ``--jobs N`` parallel processes, or on Slurm
(``--launcher slurm``, submitit); docs/distributed.md."""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

from dataset_tools.files import InputError
from smsl_train.eval.ablation import AblationConfig

_DEFAULTS = AblationConfig()


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("experiment", help="the paper's experiments (ablation; sta: the Cassi baseline)")
    kinds = p.add_subparsers(dest="experiment", required=True, metavar="EXPERIMENT", help="the experiment to run")
    a = kinds.add_parser("ablation", help="train and evaluate smsl, no-sta, no-acsm, amp over seeds; compare")
    a.add_argument("--motions", default="motions", help="folder of clips (*.mcap) or one clip file")
    a.add_argument("--out", default=None, help="output folder (default runs/ablation-<UTC time>)")
    a.add_argument("--presets", nargs="+", default=list(_DEFAULTS.presets), help="presets compared (default: all four)")
    a.add_argument("--seeds", nargs="+", type=int, default=list(_DEFAULTS.seeds), help="seeds per preset (default 0 1)")
    a.add_argument("--iterations", type=int, default=_DEFAULTS.iterations,
                   help=f"training iterations per run (default {_DEFAULTS.iterations}: minutes on 2 cores)")
    a.add_argument("--num-envs", type=int, default=_DEFAULTS.num_envs,
                   help=f"training environments per run (default {_DEFAULTS.num_envs})")
    a.add_argument("--size", choices=("cpu", "paper"), default=_DEFAULTS.size,
                   help="preset size (see smsl-train train --help; default cpu)")
    a.add_argument("--agents", type=int, default=_DEFAULTS.eval.agents, help="evaluation agents per skill pair")
    a.add_argument("--dtw-agents", type=int, default=_DEFAULTS.eval.dtw_agents, help="evaluation agents per command")
    a.add_argument("--terrains", nargs="+", choices=("flat", "rough"), default=list(_DEFAULTS.eval.terrains),
                   help="grounds of the survival runs")
    a.add_argument("--jobs", type=int, default=1,
                   help="preset x seed jobs at once (local: processes on this machine; slurm: the array's "
                        "parallelism); default 1: one after the other in this process")
    a.add_argument("--launcher", choices=("local", "slurm"), default="local",
                   help="local: this machine; slurm: one Slurm job per preset x seed through submitit "
                        "(pip install 'smsl[slurm]')")
    a.add_argument("--slurm", action="append", default=[], metavar="KEY=VALUE",
                   help="a submitit parameter of the Slurm jobs, e.g. slurm_partition=gpu timeout_min=600 "
                        "gpus_per_node=1 cpus_per_task=8 (repeatable)")
    a.add_argument("--submitit-cluster", choices=("slurm", "local"), default="slurm",
                   help="submitit's executor for --launcher slurm; local runs the same jobs as local processes "
                        "through submitit (to try a setup without a cluster)")
    a.set_defaults(func=run)
    add_sta_parser(kinds)


def add_sta_parser(kinds) -> None:
    """``experiment sta``: the section 5.1 experiment (smsl_train/cassi/experiment.py, docs/cassi.md)."""
    from smsl_train.cassi.config import CASSI_PRESETS, StaExperimentConfig

    d = StaExperimentConfig()
    s = kinds.add_parser("sta", help="train cassi, cassi-pos, cassi-sta over seeds; survival, correspondence, DTW")
    s.add_argument("--motions", default="motions/cassi", help="folder of the six gaits' clips (*.mcap)")
    s.add_argument("--out", default=None, help="output folder (default runs/sta-<UTC time>)")
    s.add_argument("--presets", nargs="+", choices=CASSI_PRESETS, default=list(d.presets),
                   help="the variants trained (default: all three)")
    s.add_argument("--seeds", nargs="+", type=int, default=list(d.seeds), help="seeds per preset (default 0)")
    s.add_argument("--iterations", type=int, default=d.iterations, help=f"per run (default {d.iterations})")
    s.add_argument("--num-envs", type=int, default=None, help="default: the preset size's")
    s.add_argument("--size", choices=("cpu", "paper"), default=d.size,
                   help="preset size (see smsl-train train --help; default cpu)")
    s.add_argument("--time-limit", type=float, default=None, metavar="MINUTES", help="per run (default: the preset's)")
    s.add_argument("--agents", type=int, default=d.eval.agents, help="survival agents per ordered pair of z")
    s.add_argument("--steps", type=int, default=d.eval.steps, help="survival steps (z switches halfway)")
    s.add_argument("--dtw-agents", type=int, default=d.eval.dtw_agents, help="agents per z for DTW")
    s.add_argument("--dtw-steps", type=int, default=d.eval.dtw_steps,
                   help=f"steps recorded per agent for DTW (default {d.eval.dtw_steps})")
    s.add_argument("--terrains", nargs="+", choices=("rough", "flat"), default=list(d.eval.terrains),
                   help="grounds of the survival runs (default rough flat)")
    s.add_argument("--runs", nargs="+", default=None, metavar="RUN",
                   help="evaluate these trained Cassi run folders (smsl-train train --preset cassi*) instead of training")
    s.add_argument("--reuse", action="store_true",
                   help="with --runs: take a run's cassi_eval.json where it was made from the same checkpoint "
                        "(by content) with the same evaluation settings, instead of evaluating again")
    s.set_defaults(func=run_sta)


def run_sta(args: argparse.Namespace) -> int:
    from dataset_tools.files import InputError
    from smsl_train.cassi.config import StaExperimentConfig
    from smsl_train.cassi.experiment import report_runs, run_sta_experiment
    from smsl_train.trainer.runner import find_motions

    if args.iterations < 1 or args.agents < 1 or args.dtw_agents < 1 or args.steps < 2 or args.dtw_steps < 2:
        raise InputError("--iterations, --agents and --dtw-agents must be at least 1, --steps and --dtw-steps 2")
    d = StaExperimentConfig()
    cfg = StaExperimentConfig(
        presets=tuple(args.presets), seeds=tuple(args.seeds), iterations=args.iterations, num_envs=args.num_envs,
        size=args.size, time_limit_min=args.time_limit,
        eval=dataclasses.replace(d.eval, agents=args.agents, steps=args.steps, switch_step=args.steps // 2,
                                 dtw_agents=args.dtw_agents, dtw_steps=args.dtw_steps, terrains=tuple(args.terrains)),
    )
    out = args.out or f"runs/sta-{time.strftime('%Y%m%d-%H%M%S', time.gmtime())}"
    if args.runs:
        paths = report_runs(cfg, args.runs, out, reuse=args.reuse)
    else:
        paths = run_sta_experiment(cfg, find_motions(args.motions), out, progress=True)
    print(f"experiment sta: wrote {paths.markdown} and {paths.json}")
    return 0


def slurm_parameters(items: list[str]) -> dict:
    """--slurm KEY=VALUE items as submitit parameters (integers where the value is one)."""
    from dataset_tools.files import InputError

    params = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise InputError(f"expected KEY=VALUE, got {item!r}", "--slurm")
        params[key] = int(value) if value.lstrip("-").isdigit() else value
    return params


def run(args: argparse.Namespace) -> int:
    from smsl_train.eval.ablation import run_ablation
    from smsl_train.eval.fanout import Launcher
    from smsl_train.trainer.config import SMSL_PRESETS as PRESETS
    from smsl_train.trainer.runner import find_motions

    unknown = [p for p in args.presets if p not in PRESETS]
    if unknown:
        raise InputError(f"unknown preset(s) {', '.join(unknown)} (known: {', '.join(PRESETS)})")
    if args.iterations < 1:
        raise InputError("--iterations must be at least 1")
    cfg = AblationConfig(presets=tuple(args.presets), seeds=tuple(args.seeds), iterations=args.iterations,
                         num_envs=args.num_envs, size=args.size,
                         eval=dataclasses.replace(_DEFAULTS.eval, agents=args.agents, dtw_agents=args.dtw_agents,
                                                  terrains=tuple(args.terrains)))
    launcher = Launcher(args.launcher, parallel=args.jobs, cluster=args.submitit_cluster,
                        slurm=slurm_parameters(args.slurm))
    out = args.out or f"runs/ablation-{time.strftime('%Y%m%d-%H%M%S', time.gmtime())}"
    paths = run_ablation(cfg, find_motions(args.motions), out, launcher=launcher)
    print(f"experiment ablation: wrote {paths.markdown} and {paths.json}")
    for name, reason in paths.failed.items():
        print(f"experiment ablation: job {name} failed: {reason}", file=sys.stderr)
    return 1 if paths.failed else 0
