"""Data-parallel training throughput: ``smsl-train train --nproc 2`` against one process, same
total environments, same machine, in one run.

Each side is a real ``smsl-train train`` run (torchrun and gloo for 2 processes) of ``--iterations``
iterations on the shipped clips (motions/*.mcap; generated clips where there are none); the first
``--warmup`` iterations are left out. The rate is policy steps (all ranks' environments) over the
iterations' collection + learning time as rank 0 logs it (TensorBoard Perf/collection_time and
Perf/learning_time). Prints `name: value unit (reference: value unit, ratio R)`:

  distributed_steps_per_s_<P>proc_<N>envs   policy steps per second with P processes;
                                            reference: 1 process, same envs

    python bench/bench_distributed.py [--envs 1024] [--iterations 6] [--warmup 2] [--nproc 2] [--set device=cuda]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def rate(run: Path, warmup: int, steps_per_iteration: int) -> float:
    from smsl_train.eval.logs import read_scalars

    scalars = read_scalars(run)
    collect = scalars["Perf/collection_time"][1][warmup:]
    learn = scalars["Perf/learning_time"][1][warmup:]
    return steps_per_iteration * len(collect) / float(np.sum(collect + learn))


def train(nproc: int, envs: int, iterations: int, motions: Path, out: Path, extra: list[str]) -> None:
    cmd = [sys.executable, "-m", "smsl_train.cli", "train", "--motions", str(motions), "--num-envs", str(envs),
           "--iterations", str(iterations), "--save-interval", "100000", "--time-limit", "0", "--out", str(out),
           "--nproc", str(nproc), *extra]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO)
    if proc.returncode != 0:
        sys.exit(f"bench_distributed: {' '.join(cmd)} failed:\n{proc.stderr[-2000:]}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=1024)
    parser.add_argument("--iterations", type=int, default=6)
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--nproc", type=int, default=2)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
                        help="passed to smsl-train train, e.g. device=cuda (one GPU per rank)")
    args = parser.parse_args()
    if args.iterations <= args.warmup:
        sys.exit("bench_distributed: --iterations must exceed --warmup")

    from smsl_train.trainer.config import preset

    steps = preset("smsl", "cpu").ppo.num_steps_per_env * args.envs
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        motions = REPO / "motions"
        if not list(motions.glob("*.mcap")):
            from smsl_train.trainer.synthetic_clips import write_synthetic_clips

            motions = tmp / "clips"
            write_synthetic_clips(motions)
        rates = {}
        for nproc in (1, args.nproc):
            train(nproc, args.envs, args.iterations, motions, tmp / f"run{nproc}",
                  [a for o in args.overrides for a in ("--set", o)])
            rates[nproc] = rate(tmp / f"run{nproc}", args.warmup, steps)
    one, many = rates[1], rates[args.nproc]
    print(f"distributed_steps_per_s_{args.nproc}proc_{args.envs}envs: {many:,.0f} steps/s "
          f"(reference: 1 process {one:,.0f} steps/s, ratio {many / one:.2f}; {os.cpu_count()} cores)")


if __name__ == "__main__":
    main()
