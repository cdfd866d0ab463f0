"""Calibration from rendered board views against the rig's known cameras."""

import numpy as np
import pytest

from dataset_tools.files import InputError
from dataset_tools.vision.calibration import CalibrationConfig, calibrate, detect_views, quality_findings
from dataset_tools.vision.cameras import CameraSet, rotation_angle_deg
from dataset_tools.vision.render_rig import BoardScene, board_pose_facing, write_video
from dataset_tools.vision.video import FrameSource, check_same_frame_count

from .conftest import assert_pairs_placed, relative_pose, with_noisy_camera, write_view_folders


def test_intrinsics_within_half_a_percent_and_no_distortion(calibration, cameras):
    for cam in cameras:
        got = calibration.cameras[cam.name]
        for est, true in ((got.fx, cam.fx), (got.fy, cam.fy), (got.cx, cam.cx), (got.cy, cam.cy)):
            assert est == pytest.approx(true, rel=0.005), (cam.name, got.matrix, cam.matrix)
        assert np.abs(got.distortion[:2]).max() < 0.02, got.distortion  # k1, k2
        assert np.abs(got.distortion[2:4]).max() < 0.002, got.distortion  # p1, p2
        assert got.error < 0.5, got.error


def test_extrinsics_of_every_camera_pair_within_1cm_and_half_a_degree(calibration, cameras):
    assert_pairs_placed(calibration.cameras, cameras)


def test_world_frame_is_the_floor_board_z_up(calibration, cameras, to_world):
    for cam in cameras:
        got = calibration.cameras[cam.name]
        assert np.linalg.norm(got.centre - to_world(cam.centre)) < 0.01, (cam.name, got.centre)
        assert rotation_angle_deg(got.rotation, cam.rotation) < 0.5
    assert "z up" in calibration.cameras.world


def test_calibration_toml_round_trip(calibration, tmp_path):
    path = tmp_path / "calibration.toml"
    calibration.cameras.save(path)
    back = CameraSet.load(path)
    assert back.names == calibration.cameras.names
    for a, b in zip(back.cameras, calibration.cameras.cameras, strict=True):
        assert a.size == b.size
        np.testing.assert_array_equal(a.matrix, b.matrix)
        np.testing.assert_array_equal(a.distortion, b.distortion)
        np.testing.assert_array_equal(a.rvec, b.rvec)
        np.testing.assert_array_equal(a.tvec, b.tvec)
        assert a.error == b.error
    assert back.world == calibration.cameras.world
    text = path.read_text()
    assert "[cam_0]" in text and "[metadata]" in text and 'name = "left_front"' in text


def test_too_few_board_detections_names_the_camera(board_views, board):
    few = board_views[1]
    starved = type(few)(few.name, few.size, dict(list(few.detections.items())[:3]), few.frames_seen, "cams/left_rear.avi")
    with pytest.raises(InputError, match=r"camera 'left_rear' \(cams/left_rear.avi\): board found in 3 of \d+ frames, need at least 6"):
        calibrate([board_views[0], starved], board)


def test_camera_far_worse_than_the_others_is_refused_by_name(board_views, board):
    views = with_noisy_camera(board_views, 2, sigma_px=2.5)
    with pytest.raises(InputError, match=r"camera 'right_front': reprojection error [\d.]+ px is [\d.]+x the other cameras' median"):
        calibrate(views, board, world_view="000000")
    # Allowed, it becomes a warning that still names the camera.
    result = calibrate(views, board, CalibrationConfig(allow_outliers=True), world_view="000000")
    assert any("right_front" in w for w in result.warnings)


def test_quality_gate_thresholds(calibration):
    from dataclasses import replace

    cams = calibration.cameras
    worse = CameraSet(tuple(replace(c, error=6.0) for c in cams.cameras))
    refuse, warn = quality_findings(worse)
    assert not refuse and len(warn) == 4 and "above 5 px" in warn[0]
    worst = CameraSet(tuple(replace(c, error=16.0) for c in cams.cameras))
    refuse, _ = quality_findings(worst)
    assert len(refuse) == 4 and "above 15 px" in refuse[0]
    bad_k = cams.cameras[0].matrix.copy()
    bad_k[0, 0] *= 1.6  # fx/fy = 1.6: no real sensor
    refuse, _ = quality_findings(CameraSet((replace(cams.cameras[0], matrix=bad_k),)))
    assert refuse and "implausible" in refuse[0] and "left_front" in refuse[0]


def test_calibrate_from_videos_and_mismatched_frame_counts(tmp_path, board_capture, cameras, board):
    _, images = board_capture
    paths = {}
    for cam in cameras[:2]:
        paths[cam.name] = tmp_path / f"{cam.name}.avi"
        write_video(paths[cam.name], np.stack(images[cam.name]), fps=10)
    src = {n: FrameSource(p) for n, p in paths.items()}
    n_frames = check_same_frame_count(src)
    assert n_frames == len(images[cameras[0].name])
    views = [detect_views(n, s, board) for n, s in src.items()]
    result = calibrate(views, board, world_view="000000")
    assert result.cameras["left_front"].fx == pytest.approx(cameras[0].fx, rel=0.005)

    short = tmp_path / "short.avi"
    write_video(short, np.stack(images[cameras[1].name][:5]), fps=10)
    with pytest.raises(InputError, match=r"different frame counts .*left_front.*: \d+, .*short.avi\): 5"):
        check_same_frame_count({"left_front": src["left_front"], "left_rear": FrameSource(short)})


def test_unreadable_video_is_a_clear_error(tmp_path):
    bad = tmp_path / "broken.mp4"
    bad.write_bytes(b"\x00\x00\x00\x18ftypmp42 this is not a video" * 10)
    with pytest.raises(InputError, match=r"broken.mp4: (cannot be read as a video|video has no decodable frames)"):
        list(FrameSource(bad).frames())
    with pytest.raises(InputError, match="file not found"):
        FrameSource(tmp_path / "missing.avi").count()


def test_charuco_calibration_with_partly_hidden_boards(cameras):
    """ChArUco views may show part of the board; intrinsics still within 0.5 %."""
    from dataset_tools.vision.boards import Board
    from dataset_tools.vision.calibration import views_from_images
    from dataset_tools.vision.render_rig import calibration_poses

    board = Board("charuco", (7, 5), 0.06, 0.045, "4x4_50")
    cam = cameras[1]
    poses = calibration_poses([cam], board, per_camera=14, shared=0, seed=3, fill=0.7)
    scene = BoardScene([cam], board)
    images = scene.render(poses)[cam.name]
    scene.close()
    for img in images[::3]:
        img[:, : cam.size[0] // 3] //= 4  # a dark band hides part of some boards
    views = views_from_images(cam.name, images, board)
    assert any(len(d.ids) < board.num_corners for d in views.detections.values())
    got = calibrate([views], board).cameras[cam.name]
    for est, true in ((got.fx, cam.fx), (got.fy, cam.fy), (got.cx, cam.cx), (got.cy, cam.cy)):
        assert est == pytest.approx(true, rel=0.005)


def test_charuco_board_is_detected_at_the_true_corners(cameras):
    from dataset_tools.vision.boards import Board

    board = Board("charuco", (7, 5), 0.06, 0.045, "4x4_50")
    cam = cameras[0]
    poses = [board_pose_facing(np.array([-0.05, 0.05, 0.2]), cam.centre - np.array([-0.05, 0.05, 0.2]), s, board)
             for s in (0.0, 25.0)]
    scene = BoardScene([cam], board)
    images = scene.render(poses)[cam.name]
    import cv2

    for (rot, trans), img in zip(poses, images, strict=True):
        det = board.detect(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY))
        assert det is not None and len(det.ids) == board.num_corners
        truth = cam.project(scene.corners_world(rot, trans))
        err = np.linalg.norm(det.xy - truth[det.ids], axis=1)
        assert np.sqrt(np.mean(err**2)) < 0.3, err
    scene.close()


def test_cli_calibrate_from_image_folders_and_too_few_views(tmp_path, board_capture, cameras, capsys):
    import cv2

    from dataset_tools.cli import main

    _, images = board_capture
    args = write_view_folders(tmp_path, cameras[:2], images)
    out = tmp_path / "calibration.toml"
    assert main(["calibrate", *args, "--world-view", "view_000", "-o", str(out)]) == 0
    cams = CameraSet.load(out)
    assert cams["left_rear"].fx == pytest.approx(cameras[1].fx, rel=0.005)
    assert "board on the floor in view view_000" in cams.world
    capsys.readouterr()

    sparse = tmp_path / "sparse"
    sparse.mkdir()
    for k in (0, 1, 2):
        cv2.imwrite(str(sparse / f"view_{k:03d}.png"), images[cameras[2].name][k + 20][:, :, ::-1])
    out2 = tmp_path / "c2.toml"
    assert main(["calibrate", args[0], f"right_front={sparse}", "-o", str(out2)]) == 2
    errors = [line for line in capsys.readouterr().err.replace("\r", "\n").splitlines() if "error" in line]
    assert len(errors) == 1, errors  # progress bars aside, one line
    assert errors[0].startswith("smsl-dataset: error: camera 'right_front'") and "need at least 6" in errors[0]
    assert not out2.exists()


def test_world_frame_of_the_first_camera(board_views, board, calibration):
    result = calibrate(board_views, board, CalibrationConfig(world="camera"))
    first = result.cameras.cameras[0]
    np.testing.assert_allclose(first.rvec, 0, atol=1e-12)
    np.testing.assert_allclose(first.tvec, 0, atol=1e-12)
    # Same relative poses as the floor-board world.
    for name in ("left_rear", "right_rear"):
        r_a, t_a = relative_pose(result.cameras["left_front"], result.cameras[name])
        r_b, t_b = relative_pose(calibration.cameras["left_front"], calibration.cameras[name])
        assert np.linalg.norm(t_a - t_b) < 1e-6 and rotation_angle_deg(r_a, r_b) < 1e-4
