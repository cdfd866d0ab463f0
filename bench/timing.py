"""Timing helper shared by the bench scripts (run as ``python bench/<script>.py``, so this folder is
on the import path). Not a benchmark itself: the Makefile runs only bench_*.py."""

from __future__ import annotations

import time


def best_of(fn, repeat: int) -> tuple[float, object]:
    """(the fastest of ``repeat`` runs of fn() in wall seconds, the last run's result)."""
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out
