"""Evaluation throughput: the survival rollout of 500 agents x 1,000 steps (policy steps/s).

Measured: ``smsl_train.eval.rollout.run_rollout`` of one skill pair (quadruped -> quadruped,
the switch at half time) with the CPU preset's actor (an MLP [128, 128, 128] with its observation
normaliser, untrained weights: the cost does not depend on them) on the shipped clips' expert
start, recording every agent's termination, commands and forward velocity and 4 agents' joint
positions per step. Reference, in the same run and process: the same env (same agents, same
start) stepped for the same steps with zero actions and nothing recorded, i.e. the env alone.
Both are run ``--repeats`` times in alternation and the best of each kept (shared machine); a
second line gives the rates per CPU second of this process. The robots stand or walk under both,
so few are reset; resets cost the same on both sides.
Prints `name: value unit (reference: value unit, ratio R)`.

    python bench/bench_eval.py [--agents 500] [--steps 1000] [--repeats 2] [--motions motions]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as the CLI: idle torch workers sleep

import torch  # noqa: E402

from smsl_train.env import QUADRUPED, EnvConfig, SkillEnv  # noqa: E402
from smsl_train.eval.rollout import FixedStartSampler, PerEnvSkillSampler, expert_start, run_rollout  # noqa: E402
from smsl_train.eval.survival import eval_env_config  # noqa: E402
from smsl_train.trainer.config import preset  # noqa: E402
from smsl_train.trainer.runner import find_motions, load_motions, rsl_rl_config  # noqa: E402


def make_env(agents: int, steps: int, motions) -> SkillEnv:
    cfg = eval_env_config(EnvConfig(), agents, "flat", steps, steps // 2, same_start=True)
    skills = torch.full((agents,), QUADRUPED)
    env = SkillEnv(cfg, expert=motions, skill_sampler=PerEnvSkillSampler(skills, skills))
    env.set_state_sampler(FixedStartSampler([expert_start(env, QUADRUPED)] * 2))
    env.reset()
    return env


def make_actor(env: SkillEnv):
    from rsl_rl.utils import resolve_class

    train_cfg = rsl_rl_config(preset("smsl", "cpu"))
    cls, kwargs = resolve_class(train_cfg["actor"])
    return cls(env.get_observations(), train_cfg["obs_groups"], "actor", env.num_actions, **kwargs).eval()


def timed(fn) -> tuple[float, float]:
    w0, c0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - w0, time.process_time() - c0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", type=int, default=500)
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--motions", default="motions")
    args = parser.parse_args()
    motions = load_motions(find_motions(args.motions))
    env = make_env(args.agents, args.steps, motions)
    actor = make_actor(env)
    zeros = torch.zeros(env.num_envs, env.num_actions)

    def evaluation():
        with torch.inference_mode():  # the env's tensors became inference tensors in the last rollout
            env.reset()
        run_rollout(env, actor, args.steps, record=range(4))

    def reference():
        previous = torch.get_num_threads()
        torch.set_num_threads(1)
        with torch.inference_mode():
            env.reset()
            for _ in range(args.steps):
                env.step(zeros)
        torch.set_num_threads(previous)

    best_eval, best_ref = (float("inf"),) * 2, (float("inf"),) * 2
    for _ in range(args.repeats):
        best_ref = min(best_ref, timed(reference))
        best_eval = min(best_eval, timed(evaluation))
    n = args.agents * args.steps
    name = f"eval_rollout_{args.agents}x{args.steps}"
    ref = f"env.step with zero actions, same {args.agents} envs and steps"
    print(f"{name}: {n / best_eval[0]:,.0f} steps/s (reference: {ref}: {n / best_ref[0]:,.0f} steps/s, "
          f"ratio {best_ref[0] / best_eval[0]:.2f})")
    print(f"{name}_per_cpu_second: {n / best_eval[1]:,.0f} steps/cpu_s (reference: {ref}: {n / best_ref[1]:,.0f} "
          f"steps/cpu_s, ratio {best_ref[1] / best_eval[1]:.2f})")


if __name__ == "__main__":
    main()
