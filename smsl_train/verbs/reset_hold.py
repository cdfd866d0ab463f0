"""``smsl-train reset-hold CLIP...``: how long the robot stays up from the clips' frames without a
policy (zero action, and holding the reset frame's pose); see smsl_train.env.reset_hold."""

from __future__ import annotations

import argparse

from smsl_train.env.config import SKILLS


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "reset-hold",
        help="time the robot stays up from expert-clip resets under zero / pose-holding actions",
        description="Start environments from the clips' frames (the env's expert reset) and apply a constant "
        "action: zero (PD target = default pose) or hold (PD target = the reset frame's joints). "
        "Prints how long the first episodes last.",
    )
    p.add_argument("clips", nargs="+", metavar="CLIP", help="expert clip(s) (.mcap)")
    p.add_argument("--skill", choices=SKILLS, default=None, help="commanded skill (default: the first clip's label)")
    p.add_argument("--num-envs", type=int, default=64, help="environments (default 64)")
    p.add_argument("--seconds", type=float, default=10.0, help="simulated seconds (default 10)")
    p.add_argument("--seed", type=int, default=0, help="seed of the reset frames (default 0)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dataset_tools import load_clip
    from dataset_tools.files import InputError
    from smsl_train.env import ExpertMotion
    from smsl_train.env.reset_hold import MODES, expert_reset_hold

    try:
        clips = [load_clip(path) for path in args.clips]
    except InputError as exc:
        raise InputError(str(exc)) from None
    skill = args.skill or clips[0].skill
    if skill not in SKILLS:
        raise InputError(f"{args.clips[0]}: clip skill {skill!r} is not an env skill; give --skill")
    motions = [ExpertMotion.from_clip(c) for c in clips]
    for mode in MODES:
        res = expert_reset_hold(motions, skill, mode, args.num_envs, args.seconds, args.seed)
        line = f"reset-hold {mode}: {res.summary()}"
        counts = sorted(set(res.feet_down.tolist()))
        if len(counts) > 1:
            line += "; " + "; ".join(
                f"reset on {n} {'foot' if n == 1 else 'feet'}: {res.summary(res.feet_down == n)}" for n in counts
            )
        print(line)
    return 0
