"""``smsl-train demo``: the main job on the embedded default (what `make demo` runs): robot
check, the shipped policy evaluated and rendered, clips rebuilt and validated, a short smsl
training run, evaluation, video, export (smsl_train/demo.py)."""

from __future__ import annotations

import argparse
import dataclasses

from dataset_tools.files import InputError


def add_parser(sub: argparse._SubParsersAction) -> None:
    from smsl_train.demo import DEMO_BUDGET_S, DEMO_EVAL, DEMO_ITERATIONS

    p = sub.add_parser("demo", help="run the demo chain on the embedded default (CPU MuJoCo, local files)")
    p.add_argument("--robot", default="solo8", help="robot of the standing checks (default solo8)")
    p.add_argument("--seconds", type=float, default=5.0, help="simulated seconds per standing check")
    p.add_argument("--robot-only", action="store_true", help="only the standing checks (step 1)")
    p.add_argument("--out", default="runs/demo", help="demo folder (replaced by the next demo)")
    p.add_argument("--motions", default="motions", help="the shipped clips' folder (with sources/*.toml)")
    p.add_argument("--iterations", type=int, default=None,
                   help=f"training iterations (default: up to {DEMO_ITERATIONS}, as many as the demo's "
                        f"{DEMO_BUDGET_S / 60:.0f}-minute budget leaves on this machine)")
    p.add_argument("--num-envs", type=int, default=None, help="training environments (default: the cpu preset's)")
    p.add_argument("--agents", type=int, default=DEMO_EVAL.agents, help="evaluation agents per skill pair")
    p.add_argument("--dtw-agents", type=int, default=DEMO_EVAL.dtw_agents, help="evaluation agents per command")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from smsl_train.demo import DEMO_EVAL, check_robot, run_demo

    if args.robot_only:
        print("[1/1] standing checks under PD at the default pose")
        ok = check_robot(args.robot, args.seconds)
        print("demo: " + ("robot stands: OK" if ok else "robot FELL: check the description"))
        return 0 if ok else 1
    if args.iterations is not None and args.iterations < 1:
        raise InputError("--iterations must be at least 1")
    eval_cfg = dataclasses.replace(DEMO_EVAL, agents=args.agents, dtw_agents=args.dtw_agents)
    result = run_demo(args.out, args.motions, args.iterations, eval_cfg, robot=args.robot, seconds=args.seconds,
                      num_envs=args.num_envs)
    print("demo: " + ("OK" if result.ok else "FAILED"))
    return 0 if result.ok else 1
