"""Retargeting against ground truth: Solo8 forward kinematics of known motions -> keypoints ->
retarget -> the known joint angles; BVH and point-CSV readers; bad input; convert dispatch."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import REPO
from retarget_helpers import solo8_skeleton_map

import robots
from dataset_tools import load_clip
from dataset_tools.cli import main
from dataset_tools.files import InputError
from dataset_tools.render.playback import playback_qpos
from dataset_tools.retarget.body_ik import BodyIKConfig
from dataset_tools.retarget.keypoints import KeypointSeq
from dataset_tools.retarget.kinematics import robot_keypoints
from dataset_tools.retarget.metrics import compute_metrics
from dataset_tools.retarget.motion_files import read_bvh, to_metres_z_up
from dataset_tools.retarget.pipeline import ContactConfig, IKConfig, RetargetConfig, SmoothConfig, retarget
from dataset_tools.retarget.skeleton_map import robot_keypoint_map

SOLO = robots.load("solo8")
EXACT = RetargetConfig(smooth=SmoothConfig(method="none"), contact=ContactConfig(lock=False))


@pytest.fixture(scope="module")
def known():
    """The shipped trot clip, its base moving at the keyframe speed: t, base_pos, quat, q, keypoints."""
    from dataset_tools.keyframes import keyframes_to_clip

    clip = keyframes_to_clip(REPO / "motions/sources/trot_forward.toml")
    speed = clip.meta["quality"]["base_speed_mps"]
    t = clip.t_s
    z = playback_qpos(clip, SOLO)[:, 2]
    base = np.c_[speed * t, np.zeros_like(t), z]
    seq = robot_keypoints(SOLO, t, base, clip.base_quat_xyzw, clip.q)
    return t, base, clip.base_quat_xyzw, clip.q, seq


def _rotated(seq, yaw, shift):
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    return KeypointSeq(seq.names, seq.t, seq.positions @ rot.T + shift, seq.confidence)


def test_exact_round_trip_recovers_the_joints_within_1e6_rad(known):
    t, base, quat, q, seq = known
    # Turned and moved in the world: heading alignment and the ground fit must undo it exactly.
    res = retarget(_rotated(seq, 0.7, [1.0, -2.0, 0.0]), robot_keypoint_map(SOLO), SOLO, EXACT)
    assert np.abs(res.q - q).max() < 1e-6
    m = compute_metrics(res, SOLO)
    assert m["foot_target_rmse_m"] < 1e-9 and m["lateral_residual_max_m"] < 1e-9 and m["knee_branch_flips"] == 0
    # The heading goes to +x and the base height survives the ground fit.
    np.testing.assert_allclose(res.base_pos[:, 2], base[:, 2], atol=1e-9)
    np.testing.assert_allclose(np.abs(res.base_quat_xyzw), np.abs(quat), atol=1e-9)


def test_exact_round_trip_with_the_pinocchio_body_ik(known):
    _, _, _, q, seq = known
    cfg = RetargetConfig(smooth=SmoothConfig(method="none"), contact=ContactConfig(lock=False),
                         ik=IKConfig(method="body"), body_ik=BodyIKConfig(posture_weight=0.0, iterations=10))
    res = retarget(seq, robot_keypoint_map(SOLO), SOLO, cfg)
    assert np.abs(res.q - q).max() < 1e-6


def test_5mm_keypoint_noise_gives_under_003_rad_rms(known):
    _, _, _, q, seq = known
    rng = np.random.default_rng(1)
    noisy = KeypointSeq(seq.names, seq.t, seq.positions + rng.normal(0, 0.005, seq.positions.shape), seq.confidence)
    res = retarget(noisy, robot_keypoint_map(SOLO), SOLO, RetargetConfig(contact=ContactConfig(lock=False)))
    rms = float(np.sqrt(np.mean((res.q - q) ** 2)))
    print(f"5 mm noise: joint RMSE {rms:.4f} rad")
    assert rms < 0.03


def test_stance_locking_removes_skate_from_noisy_keypoints(known):
    _, _, _, q, seq = known
    rng = np.random.default_rng(2)
    noisy = KeypointSeq(seq.names, seq.t, seq.positions + rng.normal(0, 0.005, seq.positions.shape), seq.confidence)
    cfg = RetargetConfig(ik=IKConfig(method="body"))
    locked = compute_metrics(retarget(noisy, robot_keypoint_map(SOLO), SOLO, cfg), SOLO)
    free = compute_metrics(retarget(noisy, robot_keypoint_map(SOLO), SOLO, RetargetConfig(contact=ContactConfig(lock=False))), SOLO)
    assert locked["stance_skate_mean_mps"] < 0.02 < free["stance_skate_mean_mps"]
    assert locked["stance_fraction"] == pytest.approx([0.5] * 4, abs=0.12)  # the keyframe trot's duty 0.5


# ----------------------------------------------------------------------------- files and the CLI

def _write_bvh(path, frames):
    """Two-joint chain: root (6 channels) + child (3 rotation channels) + end site; frames (T, 9)."""
    lines = ["HIERARCHY", "ROOT hip", "{", "  OFFSET 0 0 0", "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
             "  JOINT knee", "  {", "    OFFSET 0 -20 0", "    CHANNELS 3 Zrotation Xrotation Yrotation", "    End Site", "    {",
             "      OFFSET 0 -30 0", "    }", "  }", "}", "MOTION", f"Frames: {len(frames)}", "Frame Time: 0.01"]
    lines += [" ".join(f"{v:g}" for v in row) for row in frames]
    path.write_text("\n".join(lines) + "\n")


def test_bvh_forward_kinematics_units_and_up_axis(tmp_path):
    frames = np.array([[10, 50, 0, 0, 0, 0, 0, 0, 0], [10, 50, 0, 90, 0, 0, 0, 0, 0], [0, 50, 0, 0, 0, 0, 0, 90, 0]], float)
    _write_bvh(tmp_path / "chain.bvh", frames)
    seq = read_bvh(tmp_path / "chain.bvh")
    assert seq.names == ("hip", "knee", "knee_End")
    np.testing.assert_allclose(seq.position("knee_End")[0], [10, 0, 0], atol=1e-9)  # 50 - 20 - 30
    np.testing.assert_allclose(seq.position("knee")[1], [30, 50, 0], atol=1e-9)  # root turned 90 deg about z
    np.testing.assert_allclose(seq.position("knee_End")[2], [0, 30, -30], atol=1e-9)  # knee 90 deg about x: shin along -z
    m = to_metres_z_up(seq, "cm", "y", "chain.bvh")
    np.testing.assert_allclose(m.position("hip")[0], [0.10, 0.0, 0.50], atol=1e-12)  # Y-up cm -> z-up m


def test_bvh_with_unknown_unit_or_truncation_is_refused(tmp_path):
    _write_bvh(tmp_path / "chain.bvh", np.zeros((3, 9)))
    seq = read_bvh(tmp_path / "chain.bvh")
    with pytest.raises(InputError, match="unit is unknown"):
        to_metres_z_up(seq, None, "y", tmp_path / "chain.bvh")
    with pytest.raises(InputError, match="unknown unit 'furlong'"):
        to_metres_z_up(seq, "furlong", "y", tmp_path / "chain.bvh")
    text = (tmp_path / "chain.bvh").read_text()
    (tmp_path / "cut.bvh").write_text(text[: text.rindex("0 0 0")])
    with pytest.raises(InputError, match="truncated BVH"):
        read_bvh(tmp_path / "cut.bvh")


def _points_csv(path, seq, scale=1000.0):
    """Robot keypoints as a Y-up millimetre CSV (x, z, -y order undone by up = "y")."""
    header = ["time"] + [f"{n}_{a}" for n in seq.names for a in "xyz"]
    p = seq.positions * scale
    yup = np.stack([p[..., 0], p[..., 2], -p[..., 1]], axis=-1)  # z-up -> y-up
    rows = [",".join(header)]
    for k in range(seq.num_frames):
        rows.append(",".join([f"{seq.t[k]:.6f}"] + [f"{v:.6f}" for v in yup[k].ravel()]))
    path.write_text("\n".join(rows) + "\n")


MAP = solo8_skeleton_map("mm", "y")


def test_cli_converts_a_points_csv_with_a_skeleton_map(known, tmp_path, capsys):
    _, _, _, q, seq = known
    _points_csv(tmp_path / "pts.csv", seq)
    (tmp_path / "map.toml").write_text(MAP)
    # Unlocked feet keep the keyframe swing's slow approach inside the detected stance (3 cm/s).
    (tmp_path / "q.toml").write_text("max_stance_skate_mps = 0.05\n")
    out = tmp_path / "clip.mcap"
    rc = main(["convert", str(tmp_path / "pts.csv"), "--mapping", str(tmp_path / "map.toml"), "-o", str(out),
               "--smooth", "none", "--no-lock", "--skill", "quadruped", "--licence", "CC-BY-4.0",
               "--quality", str(tmp_path / "q.toml")])
    assert rc == 0, capsys.readouterr().err
    printed = capsys.readouterr().out
    assert "stance_skate_mean_mps" in printed and "foot_target_rmse_m" in printed
    clip = load_clip(out)
    assert np.abs(clip.q - q).max() < 1e-5  # 6-decimal mm in the CSV
    assert clip.skill == "quadruped"
    stages = [s["stage"] for s in clip.meta["source"]["processing"]]
    assert stages[:4] == ["role_points", "smooth_points", "fit_ground", "align_heading"] and "ik" in stages
    assert "stance_skate_mean_mps" in clip.meta["quality"] and clip.meta["quality"]["failures"] == []
    assert main(["validate", str(out)]) == 0


def test_mapping_naming_missing_points_is_a_one_line_error(known, tmp_path, capsys):
    _, _, _, _, seq = known
    _points_csv(tmp_path / "pts.csv", seq)
    (tmp_path / "map.toml").write_text(MAP.replace('foot = "HR_FOOT"', 'foot = "HR_PAW"').replace('"FL_HIP", "FR_HIP"', '"NOSE", "FR_HIP"'))
    rc = main(["convert", str(tmp_path / "pts.csv"), "--mapping", str(tmp_path / "map.toml"), "-o", str(tmp_path / "c.mcap")])
    err = capsys.readouterr().err
    assert rc == 2 and "HR_PAW" in err and "NOSE" in err and "pts.csv" in err and len(err.strip().splitlines()) == 1
    assert not list(tmp_path.glob("*.mcap"))


def test_keypoints_with_long_gaps_are_refused(known, tmp_path, capsys):
    _, _, _, _, seq = known
    pos = seq.positions.copy()
    pos[40:60, seq.index("FL_FOOT")] = np.nan  # 0.4 s of a foot missing
    KeypointSeq(seq.names, seq.t, pos, np.isfinite(pos).all(axis=2).astype(float)).save(tmp_path / "kp.npz")
    (tmp_path / "map.toml").write_text(solo8_skeleton_map("m", "z"))
    rc = main(["convert", str(tmp_path / "kp.npz"), "--mapping", str(tmp_path / "map.toml"), "-o", str(tmp_path / "c.mcap")])
    err = capsys.readouterr().err
    assert rc == 2 and "'FL_FOOT' is missing for 0.4" in err and "kp.npz" in err
    # A short gap is bridged.
    pos = seq.positions.copy()
    pos[40:43, seq.index("FL_FOOT")] = np.nan
    KeypointSeq(seq.names, seq.t, pos, np.isfinite(pos).all(axis=2).astype(float)).save(tmp_path / "kp.npz")
    assert main(["convert", str(tmp_path / "kp.npz"), "--mapping", str(tmp_path / "map.toml"), "-o", str(tmp_path / "c.mcap")]) == 0


def test_quality_thresholds_refuse_unless_forced(known, tmp_path, capsys):
    _, _, _, _, seq = known
    rng = np.random.default_rng(3)
    noisy = KeypointSeq(seq.names, seq.t, seq.positions + rng.normal(0, 0.01, seq.positions.shape), seq.confidence)
    noisy.save(tmp_path / "kp.npz")
    (tmp_path / "map.toml").write_text(solo8_skeleton_map("m", "z"))
    (tmp_path / "q.toml").write_text("max_foot_rmse_m = 0.0001\n")
    args = ["convert", str(tmp_path / "kp.npz"), "--mapping", str(tmp_path / "map.toml"), "-o", str(tmp_path / "c.mcap"),
            "--quality", str(tmp_path / "q.toml")]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "foot_target_rmse_m" in err and "--force" in err and not (tmp_path / "c.mcap").exists()
    assert main(args + ["--force"]) == 0
    assert load_clip(tmp_path / "c.mcap").meta["quality"]["failures"]


def test_convert_dispatches_a_keyframes_toml_by_content(tmp_path):
    from dataset_tools.keyframes import keyframes_to_clip

    src = tmp_path / "gait.toml"  # any name: the content says it is a keyframe file
    src.write_text((REPO / "motions/sources/trot_backward.toml").read_text())
    assert main(["convert", str(src), "-o", str(tmp_path / "kf.mcap")]) == 0
    np.testing.assert_array_equal(load_clip(tmp_path / "kf.mcap").q, keyframes_to_clip(src).q)
    (tmp_path / "other.toml").write_text('[joints]\nFL_HFE = { source = "a" }\n')
    from dataset_tools.logs.sources import find_reader

    with pytest.raises(InputError, match="unknown log type"):
        find_reader(tmp_path / "other.toml")


def test_segments_make_one_clip_each_with_its_time_range(known, tmp_path):
    _, _, _, q, seq = known
    _points_csv(tmp_path / "pts.csv", seq)
    (tmp_path / "map.toml").write_text(MAP)
    (tmp_path / "q.toml").write_text("max_stance_skate_mps = 0.05\n")
    rc = main(["convert", str(tmp_path / "pts.csv"), "--mapping", str(tmp_path / "map.toml"), "-o", str(tmp_path / "clips"),
               "--smooth", "none", "--no-lock", "--quality", str(tmp_path / "q.toml"),
               "--segment", "0:2.4=trot", "--segment", "3.6:6=trot"])
    assert rc == 0
    a, b = sorted((tmp_path / "clips").glob("*.mcap"))
    assert a.name == "pts_01_trot.mcap" and b.name == "pts_02_trot.mcap"
    ca, cb = load_clip(a), load_clip(b)
    assert ca.meta["source"]["time_range_s"] == [0.0, 2.4] and ca.num_frames == 121
    np.testing.assert_allclose(cb.q, q[180:301], atol=1e-5)  # 3.6 s = frame 180 at 50 Hz


def test_cli_bvh_without_a_unit_is_a_one_line_error(tmp_path, capsys):
    _write_bvh(tmp_path / "chain.bvh", np.zeros((3, 9)))
    (tmp_path / "map.toml").write_text(solo8_skeleton_map(None, "y").replace('"HL_HIP", "HR_HIP"', '"hip"'))
    rc = main(["convert", str(tmp_path / "chain.bvh"), "--mapping", str(tmp_path / "map.toml"), "-o", str(tmp_path / "c.mcap")])
    err = capsys.readouterr().err
    assert rc == 2 and "chain.bvh" in err and "unit is unknown" in err and len(err.strip().splitlines()) == 1
