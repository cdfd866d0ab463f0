"""Shared pieces of the training tests: a log writer that keeps the scalars in memory, and the
synthetic clips loaded as expert motions."""

from __future__ import annotations

from pathlib import Path

from rsl_rl.utils.log_writer import LogWriter


class MemoryWriter(LogWriter):
    """rsl-rl logger (cfg["logger"]["class_name"]) keeping every scalar in MemoryWriter.scalars,
    emptied when a runner makes a new one."""

    scalars: dict[str, list[float]] = {}

    def __init__(self, log_dir: str):
        MemoryWriter.scalars = {}

    def add_scalar(self, tag, scalar_value, global_step):
        MemoryWriter.scalars.setdefault(tag, []).append(float(scalar_value))


def synthetic_motions(folder: Path):
    """Write the synthetic clips into folder and load them as expert motions."""
    from smsl_train.trainer.runner import load_motions
    from smsl_train.trainer.synthetic_clips import write_synthetic_clips

    write_synthetic_clips(folder)
    return load_motions(sorted(folder.glob("*.mcap")))
