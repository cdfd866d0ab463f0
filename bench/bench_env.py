"""Policy steps/s of the training environment against the raw-physics limit, same run.

For each environment count: the SkillEnv stepped with zero actions (standing: no resets, so
both sides simulate the same physics) against ``mujoco.batch.Batch.step(nstep=substeps)`` on
the same model (the env's, with its contact sensors), the same number of simulations, threads
and substeps, with the same PD targets written before each step. The two are measured in
alternation ``--repeats`` times and the best of each is kept (the machine may be shared). A
second line per size gives the same rates per CPU second of this process (all its threads),
which other processes on a shared machine disturb much less than wall-clock time.
Prints `name: value unit (reference: value unit, ratio R)`.

    python bench/bench_env.py [--envs 1024 4096] [--steps 20] [--repeats 5] [--nthread 0] [--action-std 0]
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


def action_sequence(env: SkillEnv, steps: int, std: float) -> list[torch.Tensor]:
    gen = torch.Generator().manual_seed(0)
    return [std * torch.randn(env.num_envs, env.num_actions, generator=gen) for _ in range(steps + 1)]


def raw_rates(env: SkillEnv, actions: list[torch.Tensor]) -> tuple[float, float]:
    backend = env.backend
    batch = mujoco.batch.Batch(backend.model, nsim=env.num_envs, nthread=backend.nthread)
    batch.reset(keyframe=np.full(env.num_envs, backend.model.key("stand").id))
    ctrl = batch.bind("ctrl")
    targets = [(env.default_pose + env.action_scale * a).double().numpy() for a in actions]
    ctrl[:] = targets[0]
    batch.step(nstep=backend.substeps)
    it = iter(targets[1:])

    def one():
        ctrl[:] = next(it)
        batch.step(nstep=backend.substeps)

    wall, cpu = timed(one, len(targets) - 1)
    return env.num_envs * (len(targets) - 1) / wall, env.num_envs * (len(targets) - 1) / cpu


def env_rates(env: SkillEnv, actions: list[torch.Tensor]) -> tuple[float, float]:
    with torch.inference_mode():
        env.step(actions[0])
        it = iter(actions[1:])
        wall, cpu = timed(lambda: env.step(next(it)), len(actions) - 1)
    return env.num_envs * (len(actions) - 1) / wall, env.num_envs * (len(actions) - 1) / cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, nargs="+", default=[1024, 4096])
    parser.add_argument("--steps", type=int, default=20, help="policy steps per measurement")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--nthread", type=int, default=0, help="physics threads, 0 = all cores")
    parser.add_argument(
        "--action-std",
        type=float,
        default=0.0,
        help="random actions N(0, std) instead of zeros: robots fall, the env resets them "
        "(the raw side keeps simulating the fallen robots)",
    )
    args = parser.parse_args()
    tag = "" if args.action_std == 0 else f"_actionstd{args.action_std:g}".replace(".", "p")
    nthread = args.nthread or os.cpu_count() or 1
    for n in args.envs:
        env = SkillEnv(EnvConfig(num_envs=n, nthread=nthread, seed=0))
        actions = action_sequence(env, args.steps, args.action_std)
        raw, ours = np.zeros(2), np.zeros(2)
        for _ in range(args.repeats):
            raw = np.maximum(raw, raw_rates(env, actions))
            ours = np.maximum(ours, env_rates(env, actions))
        ref = f"raw physics mujoco.batch, {n} sims x {env.backend.substeps} substeps"
        print(
            f"env_steps_{n}envs_{nthread}thread{tag}: {ours[0]:,.0f} steps/s "
            f"(reference: {ref}: {raw[0]:,.0f} steps/s, ratio {ours[0] / raw[0]:.2f})"
        )
        print(
            f"env_steps_per_cpu_second_{n}envs_{nthread}thread{tag}: {ours[1]:,.0f} steps/cpu_s "
            f"(reference: {ref}: {raw[1]:,.0f} steps/cpu_s, ratio {ours[1] / raw[1]:.2f})"
        )


if __name__ == "__main__":
    main()
