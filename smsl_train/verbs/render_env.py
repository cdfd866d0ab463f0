"""``smsl-train render-env``: simulate some environments and save them to an MP4 (offscreen).

Without a policy the robots hold the default pose (zero actions) or act at random; the trainer's
``play`` verb renders trained policies through the same library call (smsl_train.env.render).
"""

from __future__ import annotations

import argparse

from smsl_train.env.config import SKILLS


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("render-env", help="render environments of the training env to an MP4 (MUJOCO_GL=egl)")
    p.add_argument("--out", required=True, help="output .mp4 file")
    p.add_argument("--terrain", default="flat", choices=("flat", "rough"), help="ground (default flat)")
    p.add_argument("--num-envs", type=int, default=4, help="environments simulated (default 4)")
    p.add_argument("--envs", type=int, nargs="+", default=[0, 1], help="environment indices to render, side by side")
    p.add_argument("--seconds", type=float, default=4.0, help="simulated seconds (default 4)")
    p.add_argument("--skill", choices=SKILLS, default="quadruped", help="commanded skill (affects the reset pose only)")
    p.add_argument("--actions", choices=("zero", "random"), default="zero",
                   help="zero: PD targets at the default pose; random: Gaussian actions (default zero)")
    p.add_argument("--random-joint-noise", type=float, default=0.3, help="rad, joint noise of the random resets")
    p.add_argument("--seed", type=int, default=0, help="seed of the resets and random actions (default 0)")
    p.add_argument("--width", type=int, default=480, help="video width per environment, pixels (default 480)")
    p.add_argument("--height", type=int, default=360, help="video height, pixels (default 360)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import torch

    from smsl_train.env import EnvConfig, FixedSkillSampler, SkillEnv
    from smsl_train.env.config import ResetConfig
    from smsl_train.env.render import record

    cfg = EnvConfig(
        num_envs=args.num_envs,
        terrain=args.terrain,
        seed=args.seed,
        resets=ResetConfig(p_random=1.0, random_joint_noise=args.random_joint_noise),
    )
    env = SkillEnv(cfg, skill_sampler=FixedSkillSampler(SKILLS.index(args.skill)))
    gen = torch.Generator().manual_seed(args.seed)
    if args.actions == "zero":

        def policy(obs):
            return torch.zeros(env.num_envs, env.num_actions)
    else:

        def policy(obs):
            return torch.randn(env.num_envs, env.num_actions, generator=gen)

    steps = max(1, round(args.seconds / env.dt))
    path = record(env, policy, steps, args.out, env_ids=args.envs, width=args.width, height=args.height)
    print(f"render-env: wrote {path} ({steps + 1} frames at {1 / env.dt:g} fps, envs {args.envs})")
    return 0
