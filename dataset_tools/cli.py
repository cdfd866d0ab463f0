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

import traceback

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


class Parser(argparse.ArgumentParser):
    """argparse with a bad option reported on one line (``PROG VERB: error: ...``), exit code 2,
    instead of the usage block and the error."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def verb_parser(prog: str, description: str, verb_modules: list[str]) -> argparse.ArgumentParser:
    """A CLI's parser: one subcommand per verb module (its ``add_parser(subparsers)``), in order."""
    parser = Parser(prog=prog, description=description)
    sub = parser.add_subparsers(dest="verb", required=True, metavar="VERB")
    for name in verb_modules:
        importlib.import_module(name).add_parser(sub)
    return parser


def build_parser() -> argparse.ArgumentParser:
    return verb_parser(PROG, "Expert clips for smsl: convert, check and inspect.", VERB_MODULES)


def run_verb(args: argparse.Namespace, prog: str) -> int:
    """Call the parsed verb: unusable input (InputError, a robot description error) becomes one
    line on stderr and exit code 2; an exception with an integer ``exit_status`` (e.g. a distributed
    run's lost peer) one line and that status; any other exception is a bug: its traceback, one
    line saying so, exit code 1."""
    # Here, not at module level, so that `--help` does not load them.
    from dataset_tools.files import InputError
    from robots.errors import RobotDescriptionError

    try:
        return int(args.func(args) or 0)
    except (InputError, RobotDescriptionError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if isinstance(getattr(exc, "exit_status", None), int):  # an expected end with its own status and line
            print(f"{prog}: error: {exc}", file=sys.stderr)
            return exc.exit_status
        # a bug, not the user's input: keep the traceback
        traceback.print_exc()
        print(f"{prog}: internal error (a bug in {prog}, not a problem with the input); please report it with "
              "the traceback above", file=sys.stderr)
        return 1


def main(argv: list[str] | None = None) -> int:
    return run_verb(build_parser().parse_args(argv), PROG)


if __name__ == "__main__":
    sys.exit(main())
