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


def test_clip_load_benchmark_runs_and_reports_its_three_figures():
    proc = subprocess.run(
        [sys.executable, str(REPO / "bench" / "bench_clip_load.py"), "--frames", "2000", "--repeat", "1"],
        capture_output=True, text=True, timeout=120, cwd=REPO,
    )
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert all(LINE.match(line) for line in lines), lines
    assert [line.split(":")[0] for line in lines] == ["clip_load_fast", "clip_load_generic", "clip_validate"]


def test_convert_benchmark_runs_and_reports_its_figure():
    proc = subprocess.run(
        [sys.executable, str(REPO / "bench" / "bench_convert.py"), "--seconds", "20", "--repeat", "1"],
        capture_output=True, text=True, timeout=120, cwd=REPO,
    )
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert all(LINE.match(line) for line in lines), lines
    assert [line.split(":")[0] for line in lines] == ["convert_throughput"]
