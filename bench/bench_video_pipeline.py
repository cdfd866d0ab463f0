"""Video -> 3D keypoints on the render rig: calibration, ArUco tracking, triangulation, against truth.

Four 640x480 cameras around the Solo8 (the test rig's layout): a rendered checkerboard capture
calibrates them (world = the board lying on the floor in view 0), a rendered marker video of the
Solo8 moving through a known trajectory is tracked and triangulated. Prints
``name: value unit (reference: value unit, ratio R)``; the references are measured in the same
run: tracking speed against the rig's rendering speed, and 3D errors with the calibrated cameras
against the same pipeline given the true cameras. The calibration report goes to stderr.

    python bench/bench_video_pipeline.py [--frames 30] [--views 10]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from dataset_tools.vision.boards import Board  # noqa: E402
from dataset_tools.vision.calibration import calibrate, views_from_images  # noqa: E402
from dataset_tools.vision.cameras import CameraSet  # noqa: E402
from dataset_tools.vision.markers import MarkerMap, track_frames  # noqa: E402
from dataset_tools.vision.render_rig import (  # noqa: E402
    DEMO_TARGET,
    BoardScene,
    MarkerRobotScene,
    calibration_poses,
    demo_cameras,
    demo_trajectory,
    floor_board_pose,
    solo8_feet_from_markers,
)
from dataset_tools.vision.triangulation import triangulate  # noqa: E402

FLOOR_ORIGIN = np.array([-0.2, 0.1, 0.0])  # the floor board's first inner corner in MuJoCo's world


def rms_mm(a: np.ndarray, b: np.ndarray) -> float:
    return 1000 * float(np.sqrt(np.nanmean(np.sum((a - b) ** 2, axis=-1))))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=30, help="robot video frames per camera")
    parser.add_argument("--views", type=int, default=10, help="board views per camera (plus 8 shared and the floor view)")
    args = parser.parse_args()
    cams = demo_cameras()
    board = Board("checkerboard", (10, 7), 0.05)

    poses = [floor_board_pose(board, FLOOR_ORIGIN[:2])] + calibration_poses(
        cams, board, per_camera=args.views, shared=8, seed=0, fill=0.6, target=DEMO_TARGET, shared_at=(-0.05, 0.0, 0.08))
    scene = BoardScene(cams, board)
    board_images = scene.render(poses)
    scene.close()
    result = calibrate([views_from_images(c.name, board_images[c.name], board) for c in cams], board, world_view="000000")
    print(result.report(), file=sys.stderr)
    worst = max(abs(getattr(result.cameras[c.name], k) / getattr(c, k) - 1) for c in cams for k in ("fx", "fy", "cx", "cy"))
    print(f"worst intrinsic error: {100 * worst:.3f} %", file=sys.stderr)

    robot = MarkerRobotScene(cams)
    t, q, base_pos, base_quat = demo_trajectory(robot.robot, args.frames)
    t0 = time.perf_counter()
    frames = robot.render(t, q, base_pos, base_quat)
    render_rate = args.frames * len(cams) / (time.perf_counter() - t0)
    robot.close()

    marker_map = MarkerMap.solo8_rig()
    t0 = time.perf_counter()
    views = [track_frames([img[:, :, ::-1] for img in frames.images[c.name]], marker_map, 30.0, c.name) for c in cams]
    track_rate = args.frames * len(cams) / (time.perf_counter() - t0)

    order = [frames.names.index(n) for n in views[0].names]
    truth_world = frames.markers[:, order] - FLOOR_ORIGIN
    calibrated = triangulate(result.cameras, views).keypoints
    true_cams = triangulate(CameraSet(tuple(cams)), views).keypoints
    m_cal, m_true = rms_mm(calibrated.positions, truth_world), rms_mm(true_cams.positions, frames.markers[:, order])
    f_cal = rms_mm(solo8_feet_from_markers(calibrated), frames.feet - FLOOR_ORIGIN)
    f_true = rms_mm(solo8_feet_from_markers(true_cams), frames.feet)

    print(f"track_aruco_640x480: {track_rate:,.1f} frames/s (reference: rig rendering {render_rate:,.1f} frames/s, "
          f"ratio {track_rate / render_rate:.2f})")
    print(f"markers_3d_rms_calibrated: {m_cal:.2f} mm (reference: true cameras {m_true:.2f} mm, ratio {m_cal / m_true:.2f})")
    print(f"feet_3d_rms_calibrated: {f_cal:.2f} mm (reference: true cameras {f_true:.2f} mm, ratio {f_cal / f_true:.2f})")


if __name__ == "__main__":
    main()
