"""Policy steps/s of the training environment against the raw-physics limit, same run.

For each environment count: the SkillEnv stepped with zero actions (standing: no resets, so
both sides simulate the same physics) against ``mujoco.batch.Batch.step(nstep=substeps)`` on
the same model (the env's, with its contact sensors), the same number of simulations, threads
and substeps, with the same PD targets written before each step. The two are measured in
alternation ``--repeats`` times and the best of each is kept (the machine may be shared).
Prints `name: value unit (reference: value unit, ratio R)`.

    python bench/bench_env.py [--envs 1024 4096] [--steps 50] [--repeats 3] [--nthread 0]
"""

from __future__ import annotations

import argparse
import os
import time

import mujoco.batch
import numpy as np
import torch

from smsl_train.env import EnvConfig, SkillEnv


def raw_rate(env: SkillEnv, steps: int) -> float:
    backend = env.backend
    batch = mujoco.batch.Batch(backend.model, nsim=env.num_envs, nthread=backend.nthread)
    batch.reset(keyframe=np.full(env.num_envs, backend.model.key("stand").id))
    ctrl = batch.bind("ctrl")
    targets = env.default_pose.double().numpy()
    batch.step(nstep=backend.substeps)
    t0 = time.perf_counter()
    for _ in range(steps):
        ctrl[:] = targets
        batch.step(nstep=backend.substeps)
    return env.num_envs * steps / (time.perf_counter() - t0)


def env_rate(env: SkillEnv, steps: int) -> float:
    actions = torch.zeros(env.num_envs, env.num_actions)
    with torch.inference_mode():
        env.step(actions)
        t0 = time.perf_counter()
        for _ in range(steps):
            env.step(actions)
        return env.num_envs * steps / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, nargs="+", default=[1024, 4096])
    parser.add_argument("--steps", type=int, default=50, help="policy steps per measurement")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--nthread", type=int, default=0, help="physics threads, 0 = all cores")
    args = parser.parse_args()
    nthread = args.nthread or os.cpu_count() or 1
    for n in args.envs:
        env = SkillEnv(EnvConfig(num_envs=n, nthread=nthread, seed=0))
        raw, ours = 0.0, 0.0
        for _ in range(args.repeats):
            raw = max(raw, raw_rate(env, args.steps))
            ours = max(ours, env_rate(env, args.steps))
        print(f"env_steps_{n}envs_{nthread}thread: {ours:,.0f} steps/s "
              f"(reference: raw physics mujoco.batch, {n} sims x {env.backend.substeps} substeps: "
              f"{raw:,.0f} steps/s, ratio {ours / raw:.2f})")


if __name__ == "__main__":
    main()
