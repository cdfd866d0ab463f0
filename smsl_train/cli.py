"""``smsl-train``: parse arguments, call the library, print. Nothing else lives here."""

from __future__ import annotations

import argparse
import importlib
import os
import sys

# Before torch loads: idle OpenMP workers sleep instead of spinning on the cores that MuJoCo's
# stepping threads need (measured in README "The trainer").
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
# Before mujoco loads: offscreen rendering (videos) through EGL, which needs no display.
os.environ.setdefault("MUJOCO_GL", "egl")

from dataset_tools.files import InputError
from robots.errors import RobotDescriptionError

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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=PROG, description="Train, evaluate and export SMSL policies.")
    sub = parser.add_subparsers(dest="verb", required=True, metavar="VERB")
    for name in VERB_MODULES:
        importlib.import_module(name).add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (RobotDescriptionError, ValueError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except InputError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
