"""Benchmarks run and print the agreed line format (figures are not asserted: they are measured)."""

import re
import subprocess
import sys

from conftest import REPO

LINE = re.compile(r"^[\w.-]+: [\d,.]+ [\w/%]+ \(reference: .+\)$")


def test_physics_benchmark_runs_and_reports_1_and_2_threads():
    proc = subprocess.run(
        [sys.executable, str(REPO / "bench" / "bench_physics.py"), "--nsim", "64", "--steps", "20"],
        capture_output=True, text=True, timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert all(LINE.match(line) for line in lines), lines
    assert any(line.startswith("physics_batch_1thread:") for line in lines)
    assert any(line.startswith("physics_batch_2thread:") for line in lines)
