"""``smsl-train``: parse arguments, call the library, print. Nothing else lives here."""

from __future__ import annotations

import argparse
import os
import sys

# Before torch loads: idle OpenMP workers sleep instead of spinning on the cores that MuJoCo's
# stepping threads need (measured: docs/benchmarks.md).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
# Before mujoco loads: offscreen rendering (videos) through EGL, which needs no display.
os.environ.setdefault("MUJOCO_GL", "egl")

from dataset_tools.cli import run_verb, verb_parser
from smsl_train.trainer.distributed import PEER_LOST_EXIT  # light: no torch at import

# Verb modules, in the order `--help` lists them. Each has add_parser(subparsers).
VERB_MODULES: list[str] = [
    "smsl_train.verbs.demo",
    "smsl_train.verbs.render_env",
    "smsl_train.verbs.train",
    "smsl_train.verbs.resume",
    "smsl_train.verbs.play",
    "smsl_train.verbs.export",
    "smsl_train.verbs.reset_hold",
    "smsl_train.verbs.eval",
    "smsl_train.verbs.experiment",
    "smsl_train.verbs.deploy",
    "smsl_train.verbs.sim_robot",
    "smsl_train.verbs.deploy_sweep",
]

PROG = "smsl-train"


# The verb modules hold only their parsers at module level: torch, MuJoCo, rsl-rl and the rest are
# imported inside each verb's run function, so that `--help` answers at once.


def build_parser() -> argparse.ArgumentParser:
    return verb_parser(PROG, "Train, evaluate and export SMSL policies.", VERB_MODULES)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # what a launcher passes on to its processes
    return run_verb(args, PROG)


if __name__ == "__main__":
    status = main()
    if status == PEER_LOST_EXIT:
        # A rank whose peer died cannot tear its process group down: at the interpreter's exit,
        # gloo's threads abort the process ("terminate called without an active exception"), and
        # the launcher would then name this rank as the cause. Its line is out: leave at once.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
    sys.exit(status)
