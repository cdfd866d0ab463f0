"""Rendered video -> tracked markers -> triangulation -> retargeting, against the rig's known joints."""

from __future__ import annotations

import numpy as np

from dataset_tools.retarget.pipeline import ContactConfig, GroundConfig, RetargetConfig, SmoothConfig, retarget
from dataset_tools.retarget.skeleton_map import parse_skeleton_map
from dataset_tools.vision.cameras import CameraSet
from dataset_tools.vision.markers import MarkerMap, track_frames
from dataset_tools.vision.triangulation import triangulate

# The rig's marker layout as a skeleton map: the base side markers give the base pose (their
# centre is the base origin), each foot marker sits 2.6 cm outward of its foot (render_rig.solo8_markers).
RIG_MAP = {
    "robot": "solo8", "units": "m", "up": "z",
    "body": {"front": ["BASE_LF", "BASE_RF"], "rear": ["BASE_LH", "BASE_RH"],
             "left": ["BASE_LF", "BASE_LH"], "right": ["BASE_RF", "BASE_RH"]},
    "legs": {leg: {"foot": f"{leg}_FOOT", "foot_offset": [0.0, -0.026 if leg[1] == "L" else 0.026, 0.0]}
             for leg in ("FL", "FR", "HL", "HR")},
    "scale": {"mode": "fixed", "value": 1.0},
}


def test_rendered_tracked_triangulated_retargeted_joints_within_005_rad(robot_capture, cameras, solo8):
    marker_map = MarkerMap.solo8_rig()
    views = [track_frames([img[:, :, ::-1] for img in robot_capture.images[c.name]], marker_map, 30.0, c.name)
             for c in cameras]
    seq = triangulate(CameraSet(tuple(cameras)), views).keypoints
    smap = parse_skeleton_map(RIG_MAP, solo8.leg_names, "rig_map")
    # 10 frames of a motion in the air: no ground to fit, no contact to lock, too short to smooth.
    cfg = RetargetConfig(fps=30.0, smooth=SmoothConfig(method="none"), ground=GroundConfig(enabled=False),
                         contact=ContactConfig(lock=False))
    res = retarget(seq, smap, solo8, cfg)
    q_true = robot_capture.extra["q"]
    rms = float(np.sqrt(np.mean((res.q - q_true) ** 2)))
    print(f"rendered -> tracked -> triangulated -> retargeted: joint RMSE {rms:.4f} rad")
    assert rms < 0.05
    assert res.lateral_residual.std() < 0.005  # the foot-marker offset puts the feet back in their leg planes
