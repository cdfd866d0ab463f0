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


@pytest.fixture(scope="session")
def board_capture(cameras, board):
    """(poses, images: camera -> list of RGB images); pose 0 is the floor view."""
    from dataset_tools.vision.render_rig import BoardScene, calibration_poses, floor_board_pose

    poses = [floor_board_pose(board, FLOOR_ORIGIN)] + calibration_poses(
        cameras, board, per_camera=10, shared=8, seed=0, fill=0.6, target=TARGET, shared_at=(-0.05, 0.0, 0.08)
    )
    scene = BoardScene(cameras, board)
    images = scene.render(poses)
    scene.close()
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
