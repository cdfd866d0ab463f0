"""End-to-end SMSL training throughput against the raw-physics limit, and the iteration split.

Runs the trainer (preset ``--preset``, CPU size, ``--envs`` environments) for ``--warmup`` then
``--iterations`` measured iterations on the shipped clips (motions/*.mcap) or, when there are
none, on generated clips (smsl_train.trainer.synthetic_clips), and in the same run the raw
``mujoco.batch`` physics of the same model, simulations and substeps (bench_env.raw_rates,
random PD targets): 20 policy steps of it after each measured iteration, so that both sides of
the ratio see the machine in the same state (a shared 2-core VM's speed can drift by 2x within
minutes). Prints `name: value unit (reference: value unit, ratio R)`:

  trainer_steps_per_s_<preset>_<N>envs   policy steps per wall second, whole iterations
  trainer_<part>_s_per_iter              collection (env + policy), returns (GAE), ppo update,
                                         discriminator update, sta_acsm; reference: the iteration

    python bench/bench_trainer.py [--preset smsl] [--envs 1024] [--iterations 5] [--warmup 2] [--torch-threads 2]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as smsl-train sets it, before torch loads

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
import torch  # noqa: E402
from bench_env import action_sequence, raw_rates  # noqa: E402

from smsl_train.trainer.config import preset  # noqa: E402
from smsl_train.trainer.runner import build_runner, load_motions, with_native_precision  # noqa: E402
from smsl_train.trainer.synthetic_clips import write_synthetic_clips  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="smsl")
    parser.add_argument("--envs", type=int, default=1024)
    parser.add_argument("--steps-per-env", type=int, default=None, help="rollout length (default: the preset's)")
    parser.add_argument("--iterations", type=int, default=5)
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--rollout-threads", type=int, default=None, help="default: the preset's")
    parser.add_argument("--update-threads", type=int, default=None, help="default: the preset's")
    parser.add_argument("--epochs", type=int, default=None, help="PPO learning epochs (default: the preset's)")
    parser.add_argument("--mini-batches", type=int, default=None, help="PPO mini-batches (default: the preset's)")
    parser.add_argument("--activation", default=None, help="actor and critic activation (default: the preset's)")
    parser.add_argument("--mixed-precision", choices=("preset", "on", "off"), default="preset")
    args = parser.parse_args()

    cfg = preset(args.preset, "cpu")
    ppo = cfg.ppo
    if args.steps_per_env:
        ppo = dataclasses.replace(ppo, num_steps_per_env=args.steps_per_env)
    if args.epochs:
        ppo = dataclasses.replace(ppo, num_learning_epochs=args.epochs)
    if args.mini_batches:
        ppo = dataclasses.replace(ppo, num_mini_batches=args.mini_batches)
    if args.activation:
        ppo = dataclasses.replace(ppo, activation=args.activation)
    if args.mixed_precision != "preset":
        ppo = dataclasses.replace(ppo, use_mixed_precision=args.mixed_precision == "on")
    cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, num_envs=args.envs), ppo=ppo,
                              rollout_threads=args.rollout_threads or cfg.rollout_threads,
                              update_threads=args.update_threads or cfg.update_threads)
    cfg = with_native_precision(cfg)  # what build_runner will run, so that the printed setup is true
    paths = sorted((REPO / "motions").glob("*.mcap"))
    with tempfile.TemporaryDirectory() as tmp:
        source = "motions/"
        if not paths:
            paths, source = write_synthetic_clips(tmp), "generated clips"
        runner = build_runner(cfg, load_motions(paths), log_dir=None)
    env = runner.env
    runner.learn(args.warmup)
    runner.alg.timings.clear()
    actions = action_sequence(env, 20, 0.3)
    wall = cpu = 0.0
    raw_rate, raw_cpu_rate = [], []
    for _ in range(args.iterations):  # interleaved, so that both see the machine in the same state
        start, cpu_start = time.perf_counter(), time.process_time()
        runner.learn(1)
        wall, cpu = wall + time.perf_counter() - start, cpu + time.process_time() - cpu_start
        with torch.inference_mode():
            r, r_cpu = raw_rates(env, actions)
        raw_rate.append(r)
        raw_cpu_rate.append(r_cpu)
    steps = args.iterations * env.num_envs * cfg.ppo.num_steps_per_env
    rate, cpu_rate = steps / wall, steps / cpu
    # equal steps per window: the harmonic mean is all raw steps over all raw time
    raw, raw_cpu = (len(raw_rate) / sum(1.0 / r for r in rates) for rates in (raw_rate, raw_cpu_rate))
    name = f"trainer_steps_per_s_{args.preset}_{env.num_envs}envs"
    ref = f"raw physics mujoco.batch {env.num_envs} sims x {env.backend.substeps} substeps"
    setup = (f"{source}, torch threads rollout {cfg.rollout_threads} update {cfg.update_threads}, bf16 {cfg.ppo.use_mixed_precision}, "
             f"PPO {cfg.ppo.num_learning_epochs} epochs x {cfg.ppo.num_mini_batches} mini-batches, {cfg.ppo.activation}, "
             f"OMP_WAIT_POLICY={os.environ.get('OMP_WAIT_POLICY', 'unset')}")
    print(f"{name}: {rate:,.0f} steps/s (reference: {ref}: {raw:,.0f} steps/s, ratio {rate / raw:.2f}; {setup})")
    print(f"trainer_steps_per_cpu_second_{args.preset}_{env.num_envs}envs: {cpu_rate:,.0f} steps/cpu_s "
          f"(reference: {ref}: {raw_cpu:,.0f} steps/cpu_s, ratio {cpu_rate / raw_cpu:.2f})")
    parts = {k: np.mean([t[k] for t in runner.alg.timings]) for k in runner.alg.timings[0]}
    iteration = wall / args.iterations
    for part in ("collection", "returns", "ppo", "discriminator", "sta_acsm"):
        print(f"trainer_{part}_s_per_iter: {parts[part]:.3f} s/iter "
              f"(reference: whole iteration {iteration:.3f} s/iter, ratio {parts[part] / iteration:.2f})")


if __name__ == "__main__":
    main()
