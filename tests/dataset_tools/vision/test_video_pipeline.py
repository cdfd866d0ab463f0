"""Rendered Solo8 video -> tracked markers -> triangulated 3D, against the rig's ground truth."""

import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO

from dataset_tools.cli import main
from dataset_tools.retarget.keypoints import KeypointSeq
from dataset_tools.vision.cameras import CameraSet
from dataset_tools.vision.markers import MarkerMap, quad_centre, track_frames
from dataset_tools.vision.render_rig import solo8_feet_from_markers, solo8_markers, write_video
from dataset_tools.vision.triangulation import triangulate


@pytest.fixture(scope="session")
def tracked(robot_capture, cameras):
    marker_map = MarkerMap.solo8_rig()
    return [track_frames([img[:, :, ::-1] for img in robot_capture.images[c.name]], marker_map, 30.0, c.name)
            for c in cameras]


def _rms_mm(a, b):
    return 1000 * float(np.sqrt(np.nanmean(np.sum((a - b) ** 2, axis=-1))))


def test_rig_foot_markers_sit_at_the_documented_offset(robot_capture, solo8):
    """Marker centre = foot centre + 2.6 cm along the base y axis, whatever the joint angles."""
    import mujoco

    quats = robot_capture.extra["base_quat"]
    for k in range(robot_capture.t.size):
        x, y, z, w = quats[k]
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, np.array([w, x, y, z]))
        y_axis = rot.reshape(3, 3)[:, 1]
        for i, foot in enumerate(solo8.foot_frames):
            side = 1.0 if foot[1] == "L" else -1.0
            marker = robot_capture.markers[k, robot_capture.names.index(foot)]
            np.testing.assert_allclose(marker, robot_capture.feet[k, i] + side * 0.026 * y_axis, atol=1e-9)


def test_tracked_marker_centres_match_the_projected_truth(robot_capture, tracked, cameras):
    names = robot_capture.names
    for cam, kp in zip(cameras, tracked, strict=True):
        truth = cam.project(robot_capture.markers[:, [names.index(n) for n in kp.names]])
        seen = kp.confidence > 0
        assert seen.sum() >= 0.9 * 4 * robot_capture.t.size  # its side's 4 markers, a leg may hide one
        err = np.linalg.norm(kp.xy[seen] - truth[seen], axis=-1)
        assert np.sqrt(np.mean(err**2)) < 0.6 and err.max() < 2.0, (cam.name, err.max())  # measured 0.35, 0.9


def test_triangulated_feet_within_5mm_of_the_truth_with_calibrated_cameras(robot_capture, tracked, calibration, to_world):
    res = triangulate(calibration.cameras, tracked)
    seq = res.keypoints
    assert np.isfinite(seq.positions).all(axis=-1).mean() > 0.95  # markers a leg hides from one camera are missing
    truth = to_world(robot_capture.markers[:, [robot_capture.names.index(n) for n in seq.names]])
    assert _rms_mm(seq.positions, truth) < 2.0
    feet = solo8_feet_from_markers(seq)
    feet_rms = _rms_mm(feet, to_world(robot_capture.feet))
    assert feet_rms < 5.0, feet_rms
    assert np.nanmedian(res.error_px) < 0.5


def test_true_cameras_give_sub_millimetre_markers(robot_capture, tracked, cameras):
    seq = triangulate(CameraSet(tuple(cameras)), tracked).keypoints
    truth = robot_capture.markers[:, [robot_capture.names.index(n) for n in seq.names]]
    assert _rms_mm(seq.positions, truth) < 1.0


def test_cli_calibrate_track_triangulate_end_to_end(tmp_path, board_capture, robot_capture, cameras, to_world, capsys):
    _, board_images = board_capture
    calib_args, views = [], []
    for cam in cameras:
        board_video = tmp_path / f"board_{cam.name}.avi"
        write_video(board_video, np.stack(board_images[cam.name]), fps=10)
        calib_args.append(f"{cam.name}={board_video}")
        robot_video = tmp_path / f"robot_{cam.name}.avi"
        write_video(robot_video, robot_capture.images[cam.name], fps=30)
        out = tmp_path / f"{cam.name}.csv"
        assert main(["track", str(robot_video), "--camera", cam.name, "-o", str(out)]) == 0
        views.append(f"{cam.name}={out}")
    calib = tmp_path / "calibration.toml"
    assert main(["calibrate", *calib_args, "--squares", "10x7", "--square", "0.05", "--world-view", "000000",
                 "-o", str(calib)]) == 0
    out3d = tmp_path / "k.npz"
    assert main(["triangulate", "-c", str(calib), *views, "--max-speed", "10", "-o", str(out3d)]) == 0
    text = capsys.readouterr().out
    assert "FL_FOOT" in text and "wrote" in text
    seq = KeypointSeq.load(out3d)
    feet = solo8_feet_from_markers(seq)
    assert _rms_mm(feet, to_world(robot_capture.feet)) < 5.0


def test_cli_errors_are_one_line_exit_2(tmp_path):
    bad = tmp_path / "noise.avi"
    bad.write_bytes(b"RIFF\x00\x00\x00\x00AVI garbage" * 50)
    proc = subprocess.run([sys.executable, "-m", "dataset_tools.cli", "track", str(bad)], capture_output=True,
                          text=True, cwd=REPO, timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("smsl-dataset: error: ") and "noise.avi" in lines[0], proc.stderr
    assert not list(tmp_path.glob("*.csv"))


def test_cli_triangulate_refuses_mismatched_frame_counts(tmp_path, tracked, calibration, capsys):
    from dataset_tools.vision.keypoint_files import write_plain_csv

    calib = tmp_path / "calibration.toml"
    calibration.cameras.save(calib)
    args = []
    for i, kp in enumerate(tracked[:2]):
        if i == 1:
            kp = type(kp)(kp.names, kp.t[:7], kp.xy[:7], kp.confidence[:7], kp.camera, kp.provenance)
        path = tmp_path / f"{kp.camera}.csv"
        write_plain_csv(kp, path)
        args.append(f"{kp.camera}={path}")
    assert main(["triangulate", "-c", str(calib), *args, "-o", str(tmp_path / "k.npz")]) == 2
    err = capsys.readouterr().err
    assert "different frame counts (left_front: 10, left_rear: 7)" in err
    assert not (tmp_path / "k.npz").exists()


def test_quad_centre_is_the_perspective_centre():
    sq = np.array([[0.0, 0], [1, 0], [1, 1], [0, 1]])
    np.testing.assert_allclose(quad_centre(sq), [0.5, 0.5])
    # A square seen in perspective: the mean of the corners is off, the diagonals' crossing is not.
    k = np.array([[500.0, 0, 0], [0, 500, 0], [0, 0, 1]])
    pts = np.array([[-0.1, -0.1, 1.0], [0.1, -0.1, 1.4], [0.1, 0.1, 1.4], [-0.1, 0.1, 1.0]])
    img = (pts @ k.T)[:, :2] / pts[:, 2:]
    centre = (np.array([0.0, 0, 1.2]) @ k.T)[:2] / 1.2
    np.testing.assert_allclose(quad_centre(img), centre, atol=1e-9)
    assert np.linalg.norm(img.mean(axis=0) - centre) > 1.0


def test_marker_layout_names_and_ids_are_unique():
    ms = solo8_markers()
    assert len({m.name for m in ms}) == len({m.aruco_id for m in ms}) == len(ms) == 8


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[markers]\nA = -1\n", "id must be a non-negative integer"),
        ("[markers]\nA = 1\nB = 1\n", "share id 1"),
        ("[colours]\nA = [1, 2]\n", "expected"),
        ("dictionary = 'nope'\n[markers]\nA = 1\n", "unknown ArUco dictionary"),
        ("x = 1\n", "no \\[markers\\] table"),
    ],
)
def test_bad_marker_maps(tmp_path, text, message):
    from dataset_tools.files import InputError

    path = tmp_path / "m.toml"
    path.write_text(text)
    with pytest.raises(InputError, match=message):
        MarkerMap.load(path)


def test_render_clip_plays_a_clip_at_its_joint_angles(cameras, solo8):
    from dataset_tools import Clip
    from dataset_tools.files import InputError
    from dataset_tools.vision.render_rig import MarkerRobotScene, demo_trajectory

    scene = MarkerRobotScene(cameras[:1])
    t, q, base_pos, base_quat = demo_trajectory(solo8, 2)
    clip = Clip("solo8", solo8.joint_names, 30.0, (t * 1e9).astype(np.int64), q, base_quat)
    frames = scene.render_clip(clip, base_pos=base_pos)
    direct = scene.render(t, q, base_pos, base_quat)
    np.testing.assert_array_equal(frames.markers, direct.markers)
    diff = np.abs(frames.images[cameras[0].name].astype(int) - direct.images[cameras[0].name])
    assert diff.mean() < 0.1 and diff.max() <= 8  # the GL rasteriser is not bit-exact between passes
    wrong = Clip("solo8", tuple(reversed(solo8.joint_names)), 30.0, clip.t_ns, q, base_quat)
    with pytest.raises(InputError, match="differ from solo8's"):
        scene.render_clip(wrong)
    scene.close()


def test_cli_triangulate_takes_the_frame_rate_from_a_video(tmp_path, robot_capture, calibration, cameras, capsys):
    """DeepLabCut files carry no frame rate: --fps-from VIDEO supplies it."""
    import csv

    from dataset_tools.vision.triangulation import triangulate as tri

    calib = tmp_path / "calibration.toml"
    calibration.cameras.save(calib)
    video = tmp_path / "left_front.avi"
    write_video(video, robot_capture.images["left_front"], fps=30)
    marker_map = MarkerMap.solo8_rig()
    args = []
    tracked_views = []
    for cam in cameras[:2]:  # the left pair: DLC-style files of the left markers
        kp = track_frames([img[:, :, ::-1] for img in robot_capture.images[cam.name]], marker_map, 30.0, cam.name)
        tracked_views.append(kp)
        parts = [n for n in kp.names if n in ("FL_FOOT", "HL_FOOT", "BASE_LF", "BASE_LH")]
        rows = [["scorer"] + ["rig"] * 3 * len(parts), ["bodyparts"] + [p for p in parts for _ in range(3)],
                ["coords"] + ["x", "y", "likelihood"] * len(parts)]
        for k in range(kp.num_frames):
            row = [str(k)]
            for p in parts:
                j = kp.names.index(p)
                row += ["" if np.isnan(v) else repr(float(v)) for v in kp.xy[k, j]] + [repr(float(kp.confidence[k, j]))]
            rows.append(row)
        path = tmp_path / f"{cam.name}DLC.csv"
        with open(path, "w", newline="") as fh:
            csv.writer(fh).writerows(rows)
        args.append(f"{cam.name}={path}")
    out = tmp_path / "left.npz"
    assert main(["triangulate", "-c", str(calib), *args, "--fps-from", str(video), "-o", str(out)]) == 0
    seq = KeypointSeq.load(out)
    np.testing.assert_allclose(seq.t, robot_capture.t, atol=1e-9)
    direct = tri(calibration.cameras, tracked_views).keypoints
    for name in seq.names:
        np.testing.assert_allclose(seq.position(name), direct.position(name), atol=1e-9)
    assert main(["triangulate", "-c", str(calib), *args, "-o", str(tmp_path / "x.npz")]) == 2
    assert "no frame rate" in capsys.readouterr().err


def test_coloured_ball_markers_are_tracked_and_triangulated(cameras, tmp_path):
    from dataset_tools.vision.render_rig import Marker, MarkerRobotScene, demo_trajectory

    balls = (
        Marker("NOSE", -1, "base_link", (0.15, 0.0, 0.05), (1, 0, 0), 0.025, colour=(1.0, 0.1, 0.1)),
        Marker("TAIL", -1, "base_link", (-0.15, 0.0, 0.05), (1, 0, 0), 0.025, colour=(0.1, 0.9, 0.1)),
        Marker("TWIN_A", -1, "base_link", (0.05, 0.0, 0.05), (1, 0, 0), 0.025, colour=(0.1, 0.2, 1.0)),
        Marker("TWIN_B", -1, "base_link", (-0.05, 0.0, 0.05), (1, 0, 0), 0.025, colour=(0.1, 0.2, 1.0)),
    )
    left = cameras[:2]
    scene = MarkerRobotScene(left, markers=solo8_markers() + balls)
    t, q, base_pos, base_quat = demo_trajectory(scene.robot, 4)
    frames = scene.render(t, q, base_pos, base_quat)
    scene.close()
    map_file = tmp_path / "markers.toml"
    map_file.write_text(
        'dictionary = "4x4_50"\n[markers]\nBASE_LF = 4\n[colours]\n'
        "NOSE = { low = [170, 120, 80], high = [8, 255, 255] }\n"  # red: the hue range wraps
        "TAIL = { low = [45, 120, 80], high = [75, 255, 255] }\n"
        "BLUE = { low = [100, 120, 80], high = [130, 255, 255] }\n"  # two blue balls: ambiguous
    )
    marker_map = MarkerMap.load(map_file)
    assert marker_map.keypoint_names == ("BASE_LF", "NOSE", "TAIL", "BLUE")
    views = []
    for cam in left:
        kp = track_frames([img[:, :, ::-1] for img in frames.images[cam.name]], marker_map, 30.0, cam.name)
        truth = cam.project(frames.markers[:, [frames.names.index(n) for n in ("NOSE", "TAIL")]])
        np.testing.assert_array_less(np.linalg.norm(kp.xy[:, 1:3] - truth, axis=-1), 0.5)
        assert (kp.confidence[:, 1:3] == 1).all() and (kp.confidence[:, 3] == 0).all()
        views.append(kp)
    seq = triangulate(CameraSet(tuple(left)), views).keypoints
    truth3d = frames.markers[:, [frames.names.index(n) for n in ("NOSE", "TAIL")]]
    assert _rms_mm(seq.positions[:, 1:3], truth3d) < 2.0
    assert np.isnan(seq.position("BLUE")).all()
