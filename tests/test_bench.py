"""Benchmarks run small and print the agreed line format (figures are measured, not asserted)."""

import re
import subprocess
import sys

import pytest
from conftest import REPO

LINE = re.compile(r"^[\w.-]+: [\d,.]+ [\w/%]+ \(reference: .+\)$")


def run_bench(script: str, *args: str, timeout: float = 120) -> list[str]:
    """Run bench/<script> with small arguments; return its figure names, checking every line's format."""
    proc = subprocess.run(
        [sys.executable, str(REPO / "bench" / script), *args],
        capture_output=True, text=True, timeout=timeout, cwd=REPO,
    )
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert lines and all(LINE.match(line) for line in lines), lines
    return [line.split(":")[0] for line in lines]


def test_physics_benchmark_reports_1_and_2_threads():
    names = run_bench("bench_physics.py", "--nsim", "64", "--steps", "20", timeout=60)
    assert {"physics_batch_1thread", "physics_batch_2thread"} <= set(names)


def test_clip_load_benchmark_reports_its_five_figures():
    names = run_bench("bench_clip_load.py", "--frames", "2000", "--repeat", "1")
    assert names == ["clip_load_fast", "clip_load_generic", "clip_validate", "clip_link_tf_size", "clip_link_tf_load"]


def test_triangulation_benchmark_runs_small_and_checks_itself():
    names = run_bench("bench_triangulation.py", "--frames", "300", "--reference-frames", "20")
    assert "triangulation_4cam_12pt" in names


@pytest.mark.slow  # minutes of training / rendering; make test-all runs it
def test_video_pipeline_benchmark_runs_small():
    names = run_bench("bench_video_pipeline.py", "--frames", "3", "--views", "6", timeout=300)
    assert names == ["track_aruco_640x480", "markers_3d_rms_calibrated", "feet_3d_rms_calibrated"]


def test_convert_benchmark_reports_its_figure():
    assert run_bench("bench_convert.py", "--seconds", "20", "--repeat", "1") == ["convert_throughput"]


def test_retarget_benchmark_runs_small():
    names = run_bench("bench_retarget.py", "--frames", "2000", "--body-frames", "100", "--reference-frames", "20")
    assert names == ["retarget_analytic_ik", "retarget_body_ik"]


def test_bench_output_goes_into_the_docs_table(tmp_path):
    """make bench's last step: a real benchmark's figure lines become rows of docs/benchmarks.md's table."""
    out = subprocess.run([sys.executable, str(REPO / "bench" / "bench_physics.py"), "--nsim", "16", "--steps", "10"],
                         capture_output=True, text=True, timeout=60, cwd=REPO)
    assert out.returncode == 0, out.stderr
    (tmp_path / "bench_physics.txt").write_text("a setup line\n" + out.stdout)
    page = tmp_path / "benchmarks.md"
    page.write_text((REPO / "docs" / "benchmarks.md").read_text())
    proc = subprocess.run([sys.executable, str(REPO / "bench" / "write_docs_table.py"), str(tmp_path), str(page)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    text = page.read_text()
    table = text.split("<!-- bench-table:start -->")[1].split("<!-- bench-table:end -->")[0]
    names = [line.split(":")[0] for line in out.stdout.splitlines()]
    rows = [line for line in table.splitlines() if line.startswith("| `bench_physics.py`")]
    assert len(rows) == len(names) and all(f"`{name}`" in row for name, row in zip(names, rows, strict=True))
    assert "logical CPUs" in table and "mujoco" in table
    # The hand-kept record below the table is untouched.
    assert text.split("<!-- bench-table:end -->")[1] == (REPO / "docs" / "benchmarks.md").read_text().split(
        "<!-- bench-table:end -->")[1]
    # A page without the markers is refused in one line, and left as it was.
    bare = tmp_path / "bare.md"
    bare.write_text("# no table\n")
    proc = subprocess.run([sys.executable, str(REPO / "bench" / "write_docs_table.py"), str(tmp_path), str(bare)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and bare.read_text() == "# no table\n"


def test_cli_help_benchmark_reports_both_clis_against_a_bare_interpreter():
    names = run_bench("bench_cli_help.py", "--repeat", "1", "--verbs", "train", "convert")
    assert names == ["help_smsl_train", "help_smsl_train_train", "help_smsl_dataset", "help_smsl_dataset_convert"]


def test_gpu_benchmark_says_no_gpu_where_there_is_none():
    import torch

    if torch.cuda.is_available():
        pytest.skip("a CUDA GPU is present: the full benchmark would run")
    proc = subprocess.run([sys.executable, str(REPO / "bench" / "bench_gpu.py")], capture_output=True, text=True,
                          timeout=120, cwd=REPO)
    assert proc.returncode == 0 and proc.stdout.strip() == "no GPU", proc.stderr


@pytest.mark.slow
def test_gpu_benchmark_runs_small_on_jax_cpu():
    pytest.importorskip("jax")
    names = run_bench("bench_gpu.py", "--platform", "cpu", "--envs", "8", "--steps", "3", "--iterations", "1",
                      timeout=900)
    assert names[:3] == ["mjx_raw_policy_steps_per_s_8envs", "mjx_env_policy_steps_per_s_8envs",
                         "mjx_trainer_steps_per_s_8envs"]
