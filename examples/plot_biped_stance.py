"""Plot what checkpoints do under the biped command: pitch and front-foot height against time.

    python examples/plot_biped_stance.py LABEL=CHECKPOINT [LABEL=CHECKPOINT ...] -o stance.png

For each checkpoint, agents start from the first biped clip's frame 0 (the eval's survival start)
and hold the biped command for --seconds with c_v uniform in the range. The figure draws the
nose-up pitch and the lower front foot's height of --plot-agents agents that stayed up (solid)
and as many that fell (dashed, x where the episode ended). It also prints
the upright share, front-foot touchdowns per second and the mean velocity against its target
over the steady steps (the evaluation's upright rule and settle window, EvalConfig), and how
many agents fell and when. A held stance is a flat pitch line near pi/2. A robot that tips onto
its front feet and rears up again shows as a saw-tooth. Each checkpoint is evaluated with its
own training config.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import robots
from smsl_train.env import BIPED, SKILLS, SkillEnv
from smsl_train.eval.config import EvalConfig
from smsl_train.eval.gait import upright_steps
from smsl_train.eval.rollout import FixedStartSampler, PerEnvSkillSampler, expert_start, run_rollout, velocity_target
from smsl_train.eval.survival import count_causes, describe_causes, eval_env_config
from smsl_train.trainer.runner import load_actor, load_motions, read_run_config


def biped_rollout(checkpoint: Path, agents: int, seconds: float, seed: int):
    cfg, paths = read_run_config(checkpoint.parent)
    motions = load_motions(paths)
    steps = round(seconds / robots.load(cfg.env.robot).control.policy_dt)
    env_cfg = eval_env_config(cfg.env, agents, "flat", steps + 1, steps, seed=seed, same_start=True)
    env = SkillEnv(env_cfg, expert=motions, skill_sampler=PerEnvSkillSampler([BIPED] * agents))
    env.set_state_sampler(FixedStartSampler([expert_start(env, s) for s in range(len(SKILLS))]))
    actor = load_actor(checkpoint, cfg, env)
    env.reset()
    return run_rollout(env, actor, steps), env.dt


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+", help="LABEL=CHECKPOINT (a model_<it>.pt in its run folder)")
    parser.add_argument("-o", "--out", required=True)
    parser.add_argument("--agents", type=int, default=32)
    parser.add_argument("--seconds", type=float, default=8.0)
    parser.add_argument("--plot-agents", type=int, default=2, help="agents drawn of each outcome (stayed up, fell)")
    args = parser.parse_args()

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    eval_cfg = EvalConfig()
    fig, axes = plt.subplots(2, len(args.checkpoints), figsize=(4.2 * len(args.checkpoints), 5), squeeze=False,
                             sharey="row")
    for col, spec in enumerate(args.checkpoints):
        label, _, path = spec.partition("=")
        ro, dt = biped_rollout(Path(path), args.agents, args.seconds, seed=0)
        front = ro.foot_height[:, :, :2].min(-1)
        steady = ro.alive & (np.arange(ro.alive.shape[1]) >= eval_cfg.settle_steps)[None]
        upright = upright_steps(ro, eval_cfg.upright_min_pitch, eval_cfg.upright_min_front_feet)
        down = ro.foot_contact[:, 1:, :2].any(-1) & ~ro.foot_contact[:, :-1, :2].any(-1) & steady[:, 1:]
        target = velocity_target(ro.skill, ro.velocity_command, BIPED)
        print(f"{label}: upright {upright[steady].mean():.2f} of steady steps, front-foot touchdowns "
              f"{down.sum() / (steady.sum() * dt):.2f}/s, mean v {ro.forward_velocity[steady].mean():+.3f} m/s for "
              f"target {target[steady].mean():+.3f}, |v - target| {np.abs(ro.forward_velocity - target)[steady].mean():.3f}"
              f", fell {int(ro.died.sum())}/{len(ro.died)}"
              + (f" after {np.median(ro.death_step[ro.died]) * dt:.1f} s (median), ended by "
                 + describe_causes(count_causes(ro.death_cause[ro.died])) if ro.died.any() else ""))
        t = np.arange(ro.alive.shape[1]) * dt
        # up to --plot-agents agents that stayed up (solid) and as many that fell (dashed, x at the end),
        # so that the figure shows both outcomes whatever the first agents did
        stayed, fell = np.flatnonzero(~ro.died)[: args.plot_agents], np.flatnonzero(ro.died)[: args.plot_agents]
        for a in (*stayed, *fell):
            live, style = ro.alive[a], ("--" if ro.died[a] else "-")
            for row, series in ((0, ro.pitch[a]), (1, front[a])):
                line, = axes[row, col].plot(t[live], series[live], style, lw=1)
                if ro.died[a]:
                    axes[row, col].plot(t[live][-1], series[live][-1], "x", color=line.get_color())
        axes[0, col].axhline(np.pi / 2, color="k", ls=":", lw=0.8)
        axes[0, col].set_title(f"{label}: fell {int(ro.died.sum())}/{len(ro.died)} (dashed)")
        axes[1, col].set_xlabel("time (s)")
    axes[0, 0].set_ylabel("nose-up pitch (rad)")
    axes[1, 0].set_ylabel("lower front foot height (m)")
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
