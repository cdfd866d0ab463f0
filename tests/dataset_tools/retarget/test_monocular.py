"""Monocular fit against ground truth: the rig's Solo8 markers of a known motion, projected
through one known camera (with pixel noise), fitted back to the joint angles."""

from __future__ import annotations

import numpy as np
import pytest

import robots
from dataset_tools import load_clip
from dataset_tools.cli import main
from dataset_tools.files import InputError
from dataset_tools.retarget.keypoints import Keypoints2D
from dataset_tools.retarget.monocular import _Model, default_point_map, fit_monocular
from dataset_tools.vision.cameras import CameraSet, write_calibration
from dataset_tools.vision.render_rig import demo_trajectory, look_at

SOLO = robots.load("solo8")
MARKERS = ("FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT", "BASE_LF", "BASE_LH", "BASE_RF", "BASE_RH")


@pytest.fixture(scope="module")
def capture():
    """50 frames at 50 Hz of the rig's demo motion; marker world positions by Pinocchio (the rig's
    MuJoCo sites agree to 1e-15 m, checked below); one camera front-left, above."""
    t, q, base_pos, base_quat = demo_trajectory(SOLO, 50, fps=50.0)
    pm = default_point_map(SOLO)
    m = _Model(SOLO, pm)
    idx = [pm.names.index(n) for n in MARKERS]
    pts = np.empty((len(t), len(MARKERS), 3))
    for k in range(len(t)):
        m.update(np.concatenate([base_pos[k], base_quat[k], q[k]]), False)
        pts[k] = [m.point(j) for j in idx]
    from dataclasses import replace

    cam = replace(look_at("side", [0.5, 0.9, 0.7], (0.0, 0.0, 0.2), focal=600.0),
                  distortion=np.array([0.05, -0.02, 0.0, 0.0, 0.0]))  # distortion: the fit undistorts
    return t, q, base_pos, base_quat, pts, cam


def test_point_map_matches_the_render_rig_markers(capture):
    from dataset_tools.vision.render_rig import MarkerRobotScene

    t, q, base_pos, base_quat, pts, cam = capture
    scene = MarkerRobotScene([look_at("tiny", [0.5, 0.9, 0.7], (0, 0, 0.2), size=(32, 24))])
    frames = scene.render(t[:2], q[:2], base_pos[:2], base_quat[:2])
    scene.close()
    rig = frames.markers[:, [frames.names.index(n) for n in MARKERS]]
    np.testing.assert_allclose(rig, pts[:2], atol=1e-9)


def test_monocular_fit_recovers_joints_below_01_rad(capture):
    t, q, base_pos, _, pts, cam = capture
    rng = np.random.default_rng(0)
    uv = cam.project(pts) + rng.normal(0, 0.5, (len(t), len(MARKERS), 2))  # 0.5 px tracker noise
    kp = Keypoints2D(MARKERS, t, uv, np.ones((len(t), len(MARKERS))), "side")
    res = fit_monocular(kp, cam, SOLO)
    rms = float(np.sqrt(np.mean((res.q - q) ** 2)))
    print(f"monocular fit: joint RMSE {rms:.4f} rad, base {1000 * np.abs(res.base_pos - base_pos).max():.1f} mm max")
    assert rms < 0.1
    assert np.nanmedian(res.reprojection_rms_px) < 1.0
    assert np.abs(res.base_pos - base_pos).max() < 0.03


def test_cli_monocular_path_with_a_calibration_file(capture, tmp_path, capsys):
    t, q, _, _, pts, cam = capture
    Keypoints2D(MARKERS, t, cam.project(pts), np.ones((len(t), len(MARKERS))), "side").save(tmp_path / "side.npz")
    write_calibration(CameraSet((cam,)), tmp_path / "calibration.toml")
    out = tmp_path / "mono.mcap"
    # The demo motion hangs in the air (no stance) and swings fast: only the fit is checked here.
    (tmp_path / "q.toml").write_text("max_joint_speed_radps = 50.0\n")
    rc = main(["convert", str(tmp_path / "side.npz"), "--camera", f"{tmp_path / 'calibration.toml'}:side", "-o", str(out),
               "--quality", str(tmp_path / "q.toml")])
    assert rc == 0, capsys.readouterr().err
    clip = load_clip(out)
    assert np.sqrt(np.mean((clip.q - q) ** 2)) < 0.05
    assert clip.meta["source"]["processing"][0]["stage"] == "monocular_fit"
    # Without a camera: a one-line error, nothing written.
    assert main(["convert", str(tmp_path / "side.npz"), "-o", str(tmp_path / "x.mcap")]) == 2
    assert "--camera" in capsys.readouterr().err and not (tmp_path / "x.mcap").exists()


def test_unknown_keypoint_names_are_refused(capture):
    t, _, _, _, pts, cam = capture
    kp = Keypoints2D(("nose", "tail", "ear", "paw"), t, cam.project(pts[:, :4]), np.ones((len(t), 4)), "side")
    with pytest.raises(InputError, match="fewer than 4 robot points"):
        fit_monocular(kp, cam, SOLO)


def test_hidden_leg_gaps_are_filled_by_a_spline_and_the_rest_flagged():
    from dataset_tools.retarget.monocular import fill_hidden_legs

    frames = np.arange(60)
    truth = np.stack([np.sin(0.2 * frames), np.cos(0.2 * frames), 0.5 * np.sin(0.1 * frames), np.zeros(60)], axis=1)
    observed = np.ones((60, 2), bool)
    observed[20:28, 0] = False  # inside, 8 frames: filled
    observed[:5, 1] = False  # leading: nothing on one side, stays flagged
    observed[30:50, 1] = False  # inside but longer than max_gap: stays flagged
    q = truth.copy()
    q[~observed[:, 0], :2] = 9.0  # what a drifting fit would leave there
    q[~observed[:, 1], 2:] = 9.0
    filled, left = fill_hidden_legs(q, observed, [[0, 1], [2, 3]], max_gap=10)
    # A quarter period of a unit sine hidden: the spline is 0.031 off (a straight line would be 0.2).
    assert np.abs(filled[20:28, :2] - truth[20:28, :2]).max() < 0.05
    assert not left[:, 0].any()
    assert left[:5, 1].all() and left[30:50, 1].all() and left[:, 1].sum() == 25
    np.testing.assert_array_equal(filled[:, 2:][left[:, 1]], 9.0)  # flagged frames are left as fitted
