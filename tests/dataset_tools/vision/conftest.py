"""Rendered ground-truth captures shared by the vision tests (rendered once per session).

Four cameras around the Solo8 (two per side, known and slightly different intrinsics), a
checkerboard capture for calibrating them (the first view lies on the floor and defines the
world), and a short marker video of the Solo8 moving through a known trajectory.
"""

from __future__ import annotations

import numpy as np
import pytest

from dataset_tools.vision.render_rig import DEMO_TARGET, demo_cameras

# World origin of the calibration: the floor board's first inner corner, here in MuJoCo's world.
FLOOR_ORIGIN = (-0.2, 0.1)
TARGET = DEMO_TARGET


@pytest.fixture(scope="session")
def cameras():
    return demo_cameras()


@pytest.fixture(scope="session")
def board():
    from dataset_tools.vision.boards import Board

    return Board("checkerboard", (10, 7), 0.05)


def render_board_capture(cameras, board):
    """(poses, images: camera -> list of RGB images, corners: true inner corners per pose) of a
    board's calibration capture; pose 0 is the floor view."""
    from dataset_tools.vision.render_rig import BoardScene, calibration_poses, floor_board_pose

    poses = [floor_board_pose(board, FLOOR_ORIGIN)] + calibration_poses(
        cameras, board, per_camera=10, shared=8, seed=0, fill=0.6, target=TARGET, shared_at=(-0.05, 0.0, 0.08)
    )
    scene = BoardScene(cameras, board)
    images = scene.render(poses)
    corners = [scene.corners_world(rot, trans) for rot, trans in poses]
    scene.close()
    return poses, images, corners


def relative_pose(a, b):
    """Pose of camera b in camera a's frame: rotation, translation."""
    rot = b.rotation @ a.rotation.T
    return rot, b.tvec - rot @ a.tvec


def assert_pairs_placed(got, cameras):
    """Every pair of the true cameras sits in got (calibrated cameras by name) as in the truth:
    relative translation within 1 cm, relative rotation within half a degree."""
    from dataset_tools.vision.cameras import rotation_angle_deg

    for i, a in enumerate(cameras):
        for b in cameras[i + 1:]:
            r_est, t_est = relative_pose(got[a.name], got[b.name])
            r_true, t_true = relative_pose(a, b)
            assert np.linalg.norm(t_est - t_true) < 0.01, (a.name, b.name, t_est, t_true)
            assert rotation_angle_deg(r_est, r_true) < 0.5, (a.name, b.name)


def write_view_folders(folder, cameras, images):
    """Each camera's board images as PNGs in folder/<camera>/view_NNN.png; returns the calibrate
    verb's CAMERA=FOLDER arguments."""
    import cv2

    args = []
    for cam in cameras:
        views = folder / cam.name
        views.mkdir()
        for k, img in enumerate(images[cam.name]):
            cv2.imwrite(str(views / f"view_{k:03d}.png"), img[:, :, ::-1])
        args.append(f"{cam.name}={views}")
    return args


def with_noisy_camera(views, index, sigma_px, seed=0):
    """The board views with camera index's detections moved by Gaussian noise (sigma_px pixels)."""
    rng = np.random.default_rng(seed)
    src = views[index]
    noisy = {k: type(d)(d.ids, d.xy + rng.normal(0, sigma_px, d.xy.shape)) for k, d in src.detections.items()}
    views = list(views)
    views[index] = type(src)(src.name, src.size, noisy, src.frames_seen, src.source)
    return views


@pytest.fixture(scope="session")
def board_capture(cameras, board):
    """(poses, images: camera -> list of RGB images); pose 0 is the floor view."""
    poses, images, _ = render_board_capture(cameras, board)
    return poses, images


@pytest.fixture(scope="session")
def board_views(cameras, board, board_capture):
    from dataset_tools.vision.calibration import views_from_images

    _, images = board_capture
    return [views_from_images(c.name, images[c.name], board) for c in cameras]


@pytest.fixture(scope="session")
def calibration(board_views, board):
    from dataset_tools.vision.calibration import calibrate

    return calibrate(board_views, board, world_view="000000")


@pytest.fixture(scope="session")
def robot_capture(cameras):
    """RobotFrames of the Solo8 with markers, 10 frames at 30 fps."""
    from dataset_tools.vision.render_rig import MarkerRobotScene, demo_trajectory

    scene = MarkerRobotScene(cameras)
    t, q, base_pos, base_quat = demo_trajectory(scene.robot, 10, fps=30.0)
    frames = scene.render(t, q, base_pos, base_quat)
    frames.extra.update(q=q, base_pos=base_pos, base_quat=base_quat)
    scene.close()
    return frames


@pytest.fixture(scope="session")
def to_world():
    """MuJoCo world -> the calibrated world (origin at the floor board's first inner corner)."""
    return lambda points: np.asarray(points) - np.array([FLOOR_ORIGIN[0], FLOOR_ORIGIN[1], 0.0])
