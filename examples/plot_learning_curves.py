"""Plot training curves of one or more run folders side by side (the experiment record's learning figures).

    python examples/plot_learning_curves.py LABEL=RUN_DIR [LABEL=RUN_DIR ...] -o curves.png

Reads each run's TensorBoard events with smsl_train.eval.logs.read_scalars and draws, against
the iteration: goal reward per step for each skill (dashed: each run's optimum r*_x from its
config.json, the ACSM's reference), the style reward, the mean episode length,
the policy's action std, the ACSM sampling probability of the biped skill, the biped's share of
the steps and its ACSM score.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import robots
from smsl_train.env.config import SKILLS
from smsl_train.env.rewards import optimal_goal_rewards
from smsl_train.eval.logs import read_scalars
from smsl_train.trainer.runner import read_run_config

PANELS = [
    ("/goal/quadruped", "quadruped goal reward / step (dashed: optimum)"),
    ("/goal/biped", "biped goal reward / step (dashed: optimum)"),
    ("/reward/style", "style reward r^I (eq. 2)"),
    ("Train/mean_episode_length", "mean episode length (steps)"),
    ("Policy/mean_std", "action std"),
    ("ACSM/probability_biped", "ACSM p(biped)"),
    ("/command/biped_fraction", "share of steps under the biped command"),
    ("ACSM/score_biped", "ACSM score biped (eq. 6)"),
]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="LABEL=RUN_DIR")
    parser.add_argument("-o", "--out", required=True)
    args = parser.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 4, figsize=(16, 6), constrained_layout=True)
    for spec in args.runs:
        label, _, folder = spec.partition("=")
        scalars = read_scalars(folder)
        env_cfg = read_run_config(folder)[0].env
        optimum = optimal_goal_rewards(env_cfg.rewards, robots.load(env_cfg.robot).control.policy_dt)
        for ax, (tag, title) in zip(axes.flat, PANELS, strict=True):
            if tag in scalars:
                it, v = scalars[tag]
                line, = ax.plot(it, v, label=label, lw=1)
                skill = tag.removeprefix("/goal/")
                if skill in SKILLS:
                    ax.axhline(float(optimum[SKILLS.index(skill)]), color=line.get_color(), ls="--", lw=0.8)
            ax.set_title(title, fontsize=9)
            ax.set_xlabel("iteration", fontsize=8)
    axes.flat[0].legend(fontsize=8)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=80)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
