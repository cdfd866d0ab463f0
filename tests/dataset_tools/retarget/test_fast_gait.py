"""A fast trot with known ground truth (stance feet fixed on the ground, joints from the exact
leg IK, peak joint speed above the 20 rad/s gate): converts without --force, slowed down by a
reported factor, or rate-limited; refused only when told to leave the speed alone."""

from __future__ import annotations

import numpy as np
import pytest
from retarget_helpers import SOLO, solo8_skeleton_map, trot

from dataset_tools import load_clip
from dataset_tools.cli import main
from dataset_tools.retarget.kinematics import robot_keypoints
from dataset_tools.retarget.pipeline import speed_limited

MAP = solo8_skeleton_map("m", "z")


def fast_trot(**kw):
    """Trot at 3.3 Hz (``retarget_helpers.trot``): t, joints and the keypoints of its forward kinematics."""
    g = trot(**kw)
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (len(g.t), 1))
    return g.t, g.q, robot_keypoints(SOLO, g.t, g.base, quat, g.q)


@pytest.fixture(scope="module")
def gait(tmp_path_factory):
    folder = tmp_path_factory.mktemp("gait")
    t, q, seq = fast_trot()
    seq.save(folder / "trot.npz")
    (folder / "map.toml").write_text(MAP)
    return folder, t, q


def test_the_ground_truth_is_fast_with_fixed_stance_feet(gait):
    _, t, q = gait
    peak = np.abs(np.diff(q[::4], axis=0)).max() * 50  # at the clip rate
    assert peak > 22.0


def _convert(folder, out, *extra):
    return main(["convert", str(folder / "trot.npz"), "--mapping", str(folder / "map.toml"), "-o", str(out), *extra])


def test_fast_gait_converts_without_force_slowed_down_by_a_reported_factor(gait, tmp_path, capsys):
    folder, t, q = gait
    out = tmp_path / "trot.mcap"
    assert _convert(folder, out) == 0, capsys.readouterr().err
    printed = capsys.readouterr().out
    clip = load_clip(out)
    quality = clip.meta["quality"]
    factor = quality["retime_factor"]
    assert 1.1 < factor < 1.5 and f"x{factor:.3f}" in printed and "retimed" in printed
    (step,) = [s for s in clip.meta["source"]["processing"] if s["stage"] == "limit_joint_speed"]
    assert step["mode"] == "retime" and step["factor"] == pytest.approx(factor) and step["peak_before_radps"] > 20
    assert quality["peak_joint_speed_radps"] <= 20.0 and quality["failures"] == []
    assert quality["stance_skate_mean_mps"] < 0.02
    before = np.floor((t[-1] - t[0]) * 50) / 50  # the clip at 50 Hz before the retiming
    assert clip.duration_s == pytest.approx(factor * before, abs=0.021)
    assert main(["validate", str(out)]) == 0


def test_retimed_clip_is_the_ground_truth_slowed_down(gait, tmp_path, capsys):
    """Without smoothing and stance locking the pipeline reproduces the truth exactly, so the clip
    at time s must be the truth (at the clip rate) at s / factor."""
    folder, t, q = gait
    out = tmp_path / "exact.mcap"
    assert _convert(folder, out, "--smooth", "none", "--no-lock") == 0, capsys.readouterr().err
    clip = load_clip(out)
    factor = clip.meta["quality"]["retime_factor"]
    assert factor > 1.2
    t50, q50 = (t - t[0])[::4], q[::4]
    truth = np.stack([np.interp(clip.t_s / factor, t50, q50[:, j]) for j in range(q.shape[1])], axis=1)
    assert np.abs(clip.q - truth).max() < 1e-9
    assert clip.meta["quality"]["peak_joint_speed_radps"] == pytest.approx(0.98 * 20.0)


def test_speed_limited_smoothing_keeps_the_timing(gait, tmp_path, capsys):
    folder, t, q = gait
    out = tmp_path / "limited.mcap"
    assert _convert(folder, out, "--joint-speed", "limit", "--force") == 0, capsys.readouterr().err
    clip = load_clip(out)
    (step,) = [s for s in clip.meta["source"]["processing"] if s["stage"] == "limit_joint_speed"]
    assert step["mode"] == "limit" and step["frames_changed"] > 0 and step["factor"] == 1.0
    assert clip.meta["quality"]["retime_factor"] == 1.0
    assert clip.meta["quality"]["peak_joint_speed_radps"] <= 20.0
    assert clip.duration_s == pytest.approx(np.floor((t[-1] - t[0]) * 50) / 50, abs=1e-9)


def test_left_alone_the_speed_gate_refuses_naming_joints_and_frames(gait, tmp_path, capsys):
    folder, _, _ = gait
    out = tmp_path / "raw.mcap"
    assert _convert(folder, out, "--joint-speed", "none") == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if "error" in ln]
    assert len(err) == 1 and "peak_joint_speed_radps" in err[0] and "--force" in err[0], err
    assert "_HFE frames" in err[0] or "_KFE frames" in err[0]
    assert "worst" in err[0] and "(limit 20)" in err[0]
    assert not out.exists()


def test_rate_limiter_meets_the_limit_and_leaves_slow_frames_alone():
    fps, limit = 50.0, 10.0
    t = np.arange(200) / fps
    q = np.c_[0.3 * np.sin(2 * np.pi * t), np.where((t > 1.0) & (t < 1.1), 1.0, 0.0)]  # a slow joint, a spike
    out = speed_limited(q, fps, limit)
    assert np.abs(np.diff(out, axis=0)).max() * fps <= limit + 1e-9
    np.testing.assert_allclose(out[:, 0], q[:, 0], atol=1e-15)  # 1.9 rad/s: untouched
    assert np.abs(out[:30, 1]).max() == 0.0 and np.abs(out[-30:, 1]).max() == 0.0
