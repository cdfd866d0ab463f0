"""The shipped policy folder (``policies/solo8_smsl``): where it is, and the small evaluation that
is stored in it and repeated by the tests to show that the folder still gives its figures.

The folder is a run folder (``config.json`` + a checkpoint), so ``smsl-train play``, ``eval`` and
``export`` take it as they take any run; ``tools/ship_policy.py`` writes it (``make policy``).
"""

from __future__ import annotations

import platform
from pathlib import Path

POLICY_DIR = Path(__file__).resolve().parents[1] / "policies" / "solo8_smsl"
CHECK_AGENTS = 16  # per skill pair: about a minute on 2 cores, enough to see a changed policy


def check_config():
    """The stored check's evaluation: survival (and gait, velocity) on flat ground; one DTW agent
    because the evaluation asks for one, no t-SNE."""
    import dataclasses

    from smsl_train.eval.config import EvalConfig

    return dataclasses.replace(EvalConfig(), agents=CHECK_AGENTS, terrains=("flat",), dtw_agents=1,
                               dtw_steps=100, tsne_agents=0)


def command_overrides(command: str | None) -> list[str]:
    """The KEY=VALUE of each ``--set`` in a ``smsl-train`` command line, in order, as the shell
    would split it (``--set K=V`` and ``--set=K=V``); none for no command."""
    import shlex

    words = shlex.split(command or "")
    sets = []
    for i, word in enumerate(words):
        if word == "--set" and i + 1 < len(words):
            sets.append(words[i + 1])
        elif word.startswith("--set="):
            sets.append(word[len("--set="):])
    return sets


def cpu_name() -> str:
    """The CPU's model name and a hash of its instruction-set flags: the check's numbers are equal
    only on the same kind of CPU (the vector kernels of matrix products differ between CPUs, and
    1,000 steps of contact amplify the last bit). Generic names ("Intel Xeon Processor") hide the
    generation, the flags do not."""
    import hashlib

    fields: dict[str, str] = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            fields.setdefault(key.strip(), value.strip())  # the first core's lines
    except OSError:
        pass
    name = fields.get("model name") or platform.processor() or platform.machine()
    flags = fields.get("flags", "")
    return f"{name} [flags {hashlib.sha256(flags.encode()).hexdigest()[:8]}]" if flags else name
