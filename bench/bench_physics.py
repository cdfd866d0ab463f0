"""Raw physics throughput of the Solo8 standing on the floor, batched with mujoco.batch.

This is the physical limit that the training environment is measured against later. Prints
`name: value unit (reference: value unit, ratio R)`; the reference is a plain Python loop over
one MjData (same model, same number of physics steps), measured in the same run.

    python bench/bench_physics.py [--nsim 1024] [--steps 100]
"""

from __future__ import annotations

import argparse
import os
import time

import mujoco
import mujoco.batch
import numpy as np

import robots


def python_loop_rate(model: mujoco.MjModel, n_steps: int) -> float:
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("stand").id)
    t0 = time.perf_counter()
    for _ in range(n_steps):
        mujoco.mj_step(model, data)
    return n_steps / (time.perf_counter() - t0)


def batch_rate(model: mujoco.MjModel, nsim: int, nthread: int, steps: int) -> float:
    batch = mujoco.batch.Batch(model, nsim=nsim, nthread=nthread)
    batch.reset(keyframe=np.full(nsim, model.key("stand").id))
    batch.step(nstep=10)  # warm-up: threads started, contacts formed
    t0 = time.perf_counter()
    batch.step(nstep=steps)
    elapsed = time.perf_counter() - t0
    height = batch.bind("qpos")[:, 2]
    assert np.isfinite(height).all() and height.min() > 0.15, "robot fell or diverged during the benchmark"
    return nsim * steps / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nsim", type=int, default=1024)
    parser.add_argument("--steps", type=int, default=100, help="physics steps per simulation")
    args = parser.parse_args()
    model = robots.load("solo8").mujoco_model(visual=False)
    ref = python_loop_rate(model, 20_000)
    cores = os.cpu_count() or 1
    for nthread in sorted({1, 2, cores}):
        rate = batch_rate(model, args.nsim, nthread, args.steps)
        print(
            f"physics_batch_{nthread}thread: {rate:,.0f} steps/s "
            f"(reference: python loop over one MjData: {ref:,.0f} steps/s, ratio {rate / ref:.2f})"
        )
    policy = rate / robots.load("solo8").control.substeps
    print(f"policy_steps_limit_{cores}thread: {policy:,.0f} steps/s (reference: physics / 4 substeps)")


if __name__ == "__main__":
    main()
