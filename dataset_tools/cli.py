"""``smsl-dataset``: parse arguments, call the library, print. Nothing else lives here.

Each verb is a module with ``add_parser(subparsers)`` that sets ``func`` on its parser; the
function returns the exit code. Unusable input raises ``InputError`` (or a robot description
error) and becomes one line on stderr with exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

# Before mujoco loads: offscreen rendering (preview, render rig) through EGL, which needs no display.
os.environ.setdefault("MUJOCO_GL", "egl")

from dataset_tools.files import InputError
from robots.errors import RobotDescriptionError

# Verb modules, in the order `--help` lists them.
VERB_MODULES: list[str] = [
    "dataset_tools.verbs.robot",
    "dataset_tools.verbs.validate",
    "dataset_tools.verbs.info",
    "dataset_tools.verbs.plot",
    "dataset_tools.verbs.calibrate",
    "dataset_tools.verbs.track",
    "dataset_tools.verbs.triangulate",
    "dataset_tools.verbs.convert",
    "dataset_tools.verbs.record",
    "dataset_tools.verbs.replay",
    "dataset_tools.verbs.keyframes",
    "dataset_tools.verbs.preview",
]

PROG = "smsl-dataset"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=PROG, description="Expert clips for smsl: convert, check and inspect.")
    sub = parser.add_subparsers(dest="verb", required=True, metavar="VERB")
    for name in VERB_MODULES:
        importlib.import_module(name).add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (InputError, RobotDescriptionError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
