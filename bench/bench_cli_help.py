"""Time of ``--help`` of both CLIs and of every verb, against the start of a bare interpreter.

Each command runs in a fresh process (as a user types it), ``--repeat`` times; the figure is the
fastest run. The reference is ``python -c pass`` measured the same way in the same run, so the
ratio says how much the CLI adds to Python's own start (the parsers import no torch or MuJoCo).
Prints `name: value unit (reference: value unit, ratio R)`.

    python bench/bench_cli_help.py [--repeat 3] [--verbs train eval]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from timing import best_of  # bench/timing.py

REPO = Path(__file__).resolve().parents[1]
CLIS = {"smsl-train": "smsl_train.cli", "smsl-dataset": "dataset_tools.cli"}


def fastest(argv: list[str], repeat: int) -> float:
    """The fastest of ``repeat`` runs of the command, wall seconds."""
    quiet = dict(cwd=REPO, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return best_of(lambda: subprocess.run(argv, **quiet), repeat)[0]


def verbs(module: str) -> list[str]:
    import importlib

    parser = importlib.import_module(module).build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return list(action.choices)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="runs per command; the fastest counts (default 3)")
    ap.add_argument("--verbs", nargs="*", default=None, help="only these verbs (default: every verb)")
    args = ap.parse_args()
    ref = fastest([sys.executable, "-c", "pass"], args.repeat)
    for prog, module in CLIS.items():
        for verb in [None, *verbs(module)]:
            if verb is not None and args.verbs is not None and verb not in args.verbs:
                continue
            seconds = fastest([sys.executable, "-m", module, *([verb] if verb else []), "--help"], args.repeat)
            name = f"help_{prog.replace('-', '_')}" + (f"_{verb.replace('-', '_')}" if verb else "")
            print(f"{name}: {seconds:.3f} s (reference: python -c pass: {ref:.3f} s, ratio {seconds / ref:.1f})")


if __name__ == "__main__":
    main()
