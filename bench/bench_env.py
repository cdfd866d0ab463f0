"""Policy steps/s of the training environment against the raw-physics limit, same run.

For each environment count: the SkillEnv stepped with zero actions (standing: no resets, so
both sides simulate the same physics) against ``mujoco.batch.Batch.step(nstep=substeps)`` on
the same model (the env's, with its contact sensors), the same number of simulations, threads
and substeps, with the same PD targets written before each step. The two are measured in
alternation ``--repeats`` times and the best of each is kept (the machine may be shared). A
second line per size gives the same rates per CPU second of this process (all its threads),
which other processes on a shared machine disturb much less than wall-clock time.
Prints `name: value unit (reference: value unit, ratio R)`.

    python bench/bench_env.py [--envs 1024 4096] [--steps 20] [--repeats 5] [--nthread 0]
"""

from __future__ import annotations

import argparse
import os
import time

import mujoco.batch
import numpy as np
import torch

from smsl_train.env import EnvConfig, SkillEnv


def timed(fn, steps: int) -> tuple[float, float]:
    """(wall seconds, process CPU seconds) of fn() run steps times."""
    w0, c0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        fn()
    return time.perf_counter() - w0, time.process_time() - c0


def raw_rates(env: SkillEnv, steps: int) -> tuple[float, float]:
    backend = env.backend
    batch = mujoco.batch.Batch(backend.model, nsim=env.num_envs, nthread=backend.nthread)
    batch.reset(keyframe=np.full(env.num_envs, backend.model.key("stand").id))
    ctrl = batch.bind("ctrl")
    targets = env.default_pose.double().numpy()
    batch.step(nstep=backend.substeps)

    def one():
        ctrl[:] = targets
        batch.step(nstep=backend.substeps)

    wall, cpu = timed(one, steps)
    return env.num_envs * steps / wall, env.num_envs * steps / cpu


def env_rates(env: SkillEnv, steps: int) -> tuple[float, float]:
    actions = torch.zeros(env.num_envs, env.num_actions)
    with torch.inference_mode():
        env.step(actions)
        wall, cpu = timed(lambda: env.step(actions), steps)
    return env.num_envs * steps / wall, env.num_envs * steps / cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, nargs="+", default=[1024, 4096])
    parser.add_argument("--steps", type=int, default=20, help="policy steps per measurement")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--nthread", type=int, default=0, help="physics threads, 0 = all cores")
    args = parser.parse_args()
    nthread = args.nthread or os.cpu_count() or 1
    for n in args.envs:
        env = SkillEnv(EnvConfig(num_envs=n, nthread=nthread, seed=0))
        raw, ours = np.zeros(2), np.zeros(2)
        for _ in range(args.repeats):
            raw = np.maximum(raw, raw_rates(env, args.steps))
            ours = np.maximum(ours, env_rates(env, args.steps))
        ref = f"raw physics mujoco.batch, {n} sims x {env.backend.substeps} substeps"
        print(f"env_steps_{n}envs_{nthread}thread: {ours[0]:,.0f} steps/s "
              f"(reference: {ref}: {raw[0]:,.0f} steps/s, ratio {ours[0] / raw[0]:.2f})")
        print(f"env_steps_per_cpu_second_{n}envs_{nthread}thread: {ours[1]:,.0f} steps/cpu_s "
              f"(reference: {ref}: {raw[1]:,.0f} steps/cpu_s, ratio {ours[1] / raw[1]:.2f})")


if __name__ == "__main__":
    main()
