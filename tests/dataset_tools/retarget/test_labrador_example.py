"""The documented example: the real Labrador motion capture becomes a valid Solo8 clip."""

from __future__ import annotations

import importlib.util

import numpy as np
from conftest import REPO, shared_path

from dataset_tools.clips import validate
from dataset_tools.retarget.metrics import format_metrics

BVH = "data/labrador_mocap/dog_quad_walkrun_007_first240.bvh"


def _example():
    spec = importlib.util.spec_from_file_location("labrador_to_solo8", REPO / "examples/labrador_to_solo8.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_labrador_mocap_becomes_a_valid_solo8_clip(tmp_path):
    bvh = shared_path(BVH)
    result = _example().convert(bvh, tmp_path / "labrador.mcap")
    m = result.quality[0].metrics
    print("Labrador -> Solo8 quality:\n" + format_metrics(m))
    report = validate.validate_file(tmp_path / "labrador.mcap")
    assert report.usable and report.count(validate.ERROR) == 0, [f.id for f in report.findings]
    assert m["stance_skate_mean_mps"] < 0.02  # below 2 cm/s, the quality gate
    assert m["max_penetration_m"] < 0.001  # no penetration (sub-mm: the IK's one-sided ground term)
    assert m["limit_violation_frames"] == 0 and m["knee_branch_flips"] == 0
    assert m["frames"] == 100  # 2 s at 50 Hz
    clip = result.clips[0]
    assert clip.meta["licence"] == "MIT" and clip.meta["source"]["file"] == bvh.name
    # The dog stands for ~1 s, then walks: every foot has stance, and swing happens.
    stance = np.array(m["stance_fraction"])
    assert np.all((stance > 0.4) & (stance < 0.95))


def test_labrador_example_script_prints_its_figures(tmp_path, capsys):
    bvh = shared_path(BVH)
    assert _example().main(["--bvh", str(bvh), "-o", str(tmp_path / "lab.mcap"), "--plot", str(tmp_path / "lab.png")]) == 0
    assert (tmp_path / "lab.png").stat().st_size > 0
    out = capsys.readouterr().out
    assert "validate: passes" in out and "stance_skate_mean_mps" in out


def test_labrador_converts_with_the_cli_defaults(tmp_path, capsys):
    """`smsl-dataset convert dog.bvh --mapping map.toml` and nothing else: the "auto" IK and
    lateral choices (whole-body IK, leg-plane targets for the planar Solo8) pass the thresholds."""
    from dataset_tools import load_clip
    from dataset_tools.cli import main

    bvh = shared_path(BVH)
    out = tmp_path / "dog.mcap"
    assert main(["convert", str(bvh), "--mapping", str(REPO / "examples/labrador_solo8.toml"), "-o", str(out)]) == 0, \
        capsys.readouterr().err
    steps = {s["stage"]: s for s in load_clip(out).meta["source"]["processing"]}
    assert steps["ik"]["method"] == "body" and steps["ik"]["method_requested"] == "auto"
    assert steps["foot_targets"]["lateral"] == "plane" and steps["foot_targets"]["lateral_requested"] == "auto"
    # Asking for the analytic IK instead leaves the stance paws skating: refused, nothing written.
    refused = tmp_path / "analytic.mcap"
    assert main(["convert", str(bvh), "--mapping", str(REPO / "examples/labrador_solo8.toml"), "--ik", "analytic",
                 "-o", str(refused)]) == 2
    assert "stance_skate_mean_mps" in capsys.readouterr().err and not refused.exists()
