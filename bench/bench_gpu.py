"""Throughput of the MJX backend on a GPU: raw physics, the environment, end-to-end training, each
beside the CPU backend (mujoco.batch on all cores) measured in the same run.

Prints `name: value unit (reference: value unit, ratio R)`:

  mjx_raw_policy_steps_per_s_<N>envs    MJX physics alone (4 substeps per policy step, random PD
                                        targets); reference: mujoco.batch, same model and targets
  mjx_env_policy_steps_per_s_<N>envs    SkillEnv.step on MJX (physics + torch env code, resets);
                                        reference: the raw MJX rate (goal: ratio >= 0.9 at 4,096)
  mjx_trainer_steps_per_s_<N>envs       whole training iterations of the paper size (smsl preset);
                                        reference: the raw MJX rate (goal: ratio >= 0.7)
  mjx_trainer_<part>_s_per_iter         the iteration split (collection, returns, ppo, discriminator)

Where there is no CUDA GPU (torch or JAX) it prints "no GPU" and exits 0. ``--platform cpu``
runs a small version on JAX's CPU platform (the script's own test; the figures then say
nothing about a GPU).

    python bench/bench_gpu.py [--envs 1024 4096 16384] [--steps 50] [--iterations 3]
    python bench/bench_gpu.py --platform cpu --envs 8 --steps 5 --iterations 1
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as smsl-train sets it, before torch loads

import mujoco  # noqa: E402
import mujoco.batch  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def gpu_available() -> bool:
    if not torch.cuda.is_available():
        return False
    try:
        import jax

        return bool(jax.devices("gpu"))
    except (ImportError, RuntimeError):
        return False


def targets(robot, n: int, steps: int, seed: int = 0) -> list[torch.Tensor]:
    gen = torch.Generator().manual_seed(seed)
    default = torch.as_tensor(robot.default_pose, dtype=torch.float32)
    return [default + 0.5 * 0.3 * torch.randn(n, robot.num_joints, generator=gen) for _ in range(steps + 1)]


def mjx_raw_rate(robot, n: int, device: str, steps: int) -> float:
    import jax

    from smsl_train.env.backend_mjx import MjxBackend

    backend = MjxBackend(robot, n, "flat", device)
    seq = [t.to(device) for t in targets(robot, n, steps)]
    backend.set_targets(seq[0])
    backend.step()  # compiles (or loads from the persistent cache)
    jax.block_until_ready(backend.dx.qpos)
    start = time.perf_counter()
    for t in seq[1:]:
        backend.set_targets(t)
        backend.step()
    jax.block_until_ready(backend.dx.qpos)
    return n * steps / (time.perf_counter() - start)


def cpu_raw_rate(robot, n: int, steps: int) -> float:
    from smsl_train.env.backend import build_env_model

    model = build_env_model(robot, "flat")
    batch = mujoco.batch.Batch(model, nsim=n, nthread=os.cpu_count() or 1)
    batch.reset(keyframe=np.full(n, model.key("stand").id))
    ctrl = batch.bind("ctrl")
    seq = [t.double().numpy() for t in targets(robot, n, steps)]
    ctrl[:] = seq[0]
    batch.step(nstep=robot.control.substeps)
    start = time.perf_counter()
    for t in seq[1:]:
        ctrl[:] = t
        batch.step(nstep=robot.control.substeps)
    return n * steps / (time.perf_counter() - start)


def env_rate(robot, n: int, device: str, steps: int, motions) -> float:
    from smsl_train.env import EnvConfig, SkillEnv

    env = SkillEnv(EnvConfig(num_envs=n, backend="mjx", device=device), expert=motions)
    gen = torch.Generator().manual_seed(0)
    actions = [0.3 * torch.randn(n, env.num_actions, generator=gen).to(device) for _ in range(steps + 1)]
    with torch.inference_mode():
        env.step(actions[0])
        sync(device)
        start = time.perf_counter()
        for a in actions[1:]:
            env.step(a)
        sync(device)
    return n * steps / (time.perf_counter() - start)


def sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def trainer_rate(n: int, device: str, iterations: int, motions, small: bool) -> tuple[float, dict, float]:
    from smsl_train.trainer.config import preset
    from smsl_train.trainer.runner import build_runner

    cfg = preset("smsl", "paper")
    env = dataclasses.replace(cfg.env, num_envs=n, backend="mjx", device=device)
    cfg = dataclasses.replace(cfg, env=env, device=device)
    if small:  # JAX-CPU check of the script: fewer steps and a small discriminator batch
        cfg = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, num_steps_per_env=4, num_mini_batches=1),
                                  amp=dataclasses.replace(cfg.amp, mini_batch_size=16, replay_size=256))
    with contextlib.redirect_stdout(sys.stderr):  # rsl-rl prints its models and iterations; stdout has the figures
        runner = build_runner(cfg, motions, log_dir=None)
        runner.learn(1)  # warm-up: compilation, first buffers
        runner.alg.timings.clear()
        start = time.perf_counter()
        runner.learn(iterations)
        wall = time.perf_counter() - start
    parts = {k: float(np.mean([t[k] for t in runner.alg.timings])) for k in runner.alg.timings[0]}
    return n * cfg.ppo.num_steps_per_env * iterations / wall, parts, wall / iterations


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--platform", choices=("gpu", "cpu"), default="gpu",
                        help="cpu: a small run on JAX's CPU platform (checks the script, not a GPU figure)")
    parser.add_argument("--envs", type=int, nargs="+", default=None, help="default 1024 4096 16384 (cpu: 8)")
    parser.add_argument("--steps", type=int, default=None, help="policy steps per rate (default 50; cpu: 5)")
    parser.add_argument("--iterations", type=int, default=None, help="measured training iterations (default 3)")
    parser.add_argument("--train-envs", type=int, default=None, help="training environments (default 4096; cpu: 8)")
    args = parser.parse_args()
    small = args.platform == "cpu"
    if not small and not gpu_available():
        print("no GPU")
        return 0
    device = "cpu" if small else "cuda"
    envs = args.envs or ([8] if small else [1024, 4096, 16384])
    steps = args.steps or (5 if small else 50)
    iterations = args.iterations or (1 if small else 3)
    train_envs = args.train_envs or (8 if small else 4096)

    import robots
    from smsl_train.trainer.runner import find_motions, load_motions

    robot = robots.load("solo8")
    motions = load_motions(find_motions(REPO / "motions"))
    raw = {}
    cores = os.cpu_count() or 1
    for n in envs:
        raw[n] = mjx_raw_rate(robot, n, device, steps)
        cpu = cpu_raw_rate(robot, n, steps)
        print(f"mjx_raw_policy_steps_per_s_{n}envs: {raw[n]:,.0f} steps/s (reference: mujoco.batch {n} sims "
              f"on {cores} cores: {cpu:,.0f} steps/s, ratio {raw[n] / cpu:.2f})")
    for n in envs:
        rate = env_rate(robot, n, device, steps, motions)
        print(f"mjx_env_policy_steps_per_s_{n}envs: {rate:,.0f} steps/s (reference: raw MJX physics {n} envs: "
              f"{raw[n]:,.0f} steps/s, ratio {rate / raw[n]:.2f})")
    if train_envs not in raw:
        raw[train_envs] = mjx_raw_rate(robot, train_envs, device, steps)
    rate, parts, iteration = trainer_rate(train_envs, device, iterations, motions, small)
    print(f"mjx_trainer_steps_per_s_{train_envs}envs: {rate:,.0f} steps/s (reference: raw MJX physics "
          f"{train_envs} envs: {raw[train_envs]:,.0f} steps/s, ratio {rate / raw[train_envs]:.2f}; paper size, "
          f"smsl preset, {device})")
    for part in ("collection", "returns", "ppo", "discriminator", "sta_acsm"):
        if part in parts:
            print(f"mjx_trainer_{part}_s_per_iter: {parts[part]:.3f} s/iter "
                  f"(reference: whole iteration {iteration:.3f} s/iter, ratio {parts[part] / iteration:.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
