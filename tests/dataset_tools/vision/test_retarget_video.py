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
    # lateral "relative" keeps the measured sideways foot positions, so the residual below means something.
    cfg = RetargetConfig(fps=30.0, smooth=SmoothConfig(method="none"), ground=GroundConfig(enabled=False),
                         contact=ContactConfig(lock=False), lateral="relative")
    res = retarget(seq, smap, solo8, cfg)
    q_true = robot_capture.extra["q"]
    rms = float(np.sqrt(np.mean((res.q - q_true) ** 2)))
    print(f"rendered -> tracked -> triangulated -> retargeted: joint RMSE {rms:.4f} rad")
    assert rms < 0.05
    assert res.lateral_residual.std() < 0.005  # the foot-marker offset puts the feet back in their leg planes


def _render_and_track_one_camera(solo8, eye):
    """One rendered camera at ``eye`` looking at the robot: coloured balls on the feet (seen from
    any side) and ArUco markers on top of the base, tracked. Returns (keypoints, camera, point
    map, true q, true base position)."""
    import cv2

    from dataset_tools.retarget.monocular import PointMap
    from dataset_tools.vision.render_rig import Marker, MarkerRobotScene, demo_trajectory, look_at

    hues = {"FL_FOOT": 0, "FR_FOOT": 30, "HL_FOOT": 60, "HR_FOOT": 150}  # OpenCV hue; primaries survive shading
    markers = [Marker(n, 0, n, (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), 0.04,
                      colour=tuple(float(v) / 255 for v in cv2.cvtColor(np.uint8([[[h, 255, 255]]]), cv2.COLOR_HSV2RGB)[0, 0]))
               for n, h in hues.items()]
    tops = (("BASE_LF", 0.12, 0.06), ("BASE_LH", -0.12, 0.06), ("BASE_RF", 0.12, -0.06), ("BASE_RH", -0.12, -0.06))
    markers += [Marker(n, 4 + i, "base_link", (x, y, 0.04), (0.0, 0.0, 1.0), 0.035, up=(1.0, 0.0, 0.0))
                for i, (n, x, y) in enumerate(tops)]
    cam = look_at("mono", eye, (0.0, 0.0, 0.2), focal=600.0)
    scene = MarkerRobotScene([cam], markers=markers)
    t, q, base_pos, base_quat = demo_trajectory(solo8, 20, fps=30.0)
    frames = scene.render(t, q, base_pos, base_quat)
    scene.close()
    colours = {n: ((h - 8) % 180, 200, 80) for n, h in hues.items()}
    marker_map = MarkerMap({4 + i: n for i, (n, _, _) in enumerate(tops)}, "4x4_50",
                           {n: (colours[n], ((hues[n] + 8) % 180, 255, 255)) for n in hues})
    kp = track_frames([img[:, :, ::-1] for img in frames.images["mono"]], marker_map, 30.0, "mono")
    points = PointMap(tuple(m.name for m in markers), tuple(m.body for m in markers), np.array([m.pos for m in markers]))
    return kp, cam, points, q, base_pos


def test_monocular_fit_from_one_rendered_camera_below_01_rad(solo8):
    """A camera in front, to the left and above sees every foot in most frames: the far hind
    foot (HR) hides behind the near legs for 5 of the 20 frames, which the fit bridges."""
    from dataset_tools.retarget.metrics import compute_metrics
    from dataset_tools.retarget.monocular import MonocularConfig, fit_monocular

    kp, cam, points, q, base_pos = _render_and_track_one_camera(solo8, [0.5, 0.8, 0.8])
    seen = (kp.confidence >= 0.5).mean(axis=0)
    assert all(seen[kp.names.index(f"{leg}_FOOT")] >= 0.7 for leg in solo8.leg_names), seen  # the premise
    assert seen[kp.names.index("HR_FOOT")] < 1.0  # ... and one foot is hidden for a while
    res = fit_monocular(kp, cam, solo8, points=points, config=MonocularConfig(fps=30.0))
    err = np.sqrt(np.mean((res.q - q) ** 2, axis=0))
    rms = float(np.sqrt(np.mean(err**2)))
    print(f"monocular, one rendered camera: joint RMSE {rms:.4f} rad (per joint {np.round(err, 3).tolist()}), "
          f"base {1000 * np.abs(res.base_pos - base_pos).max():.1f} mm max; "
          f"interpolated {res.steps[0]['hidden_leg_frames_interpolated']}")
    assert rms < 0.1 and err.max() < 0.1
    assert np.abs(res.base_pos - base_pos).max() < 0.02
    assert not res.unobserved.any() and res.steps[0]["hidden_leg_frames_interpolated"]["HR"] > 0
    assert compute_metrics(res, solo8)["unobserved_leg_fraction"] == {leg: 0.0 for leg in solo8.leg_names}


def test_monocular_fit_flags_a_leg_the_camera_never_sees(solo8):
    """From higher up the body hides the far hind foot in every frame: the other legs still fit,
    HR is flagged as unobserved and the quality check refuses the clip."""
    from dataset_tools.retarget.metrics import check_metrics, compute_metrics
    from dataset_tools.retarget.monocular import MonocularConfig, fit_monocular

    kp, cam, points, q, _ = _render_and_track_one_camera(solo8, [0.6, 0.6, 1.3])
    assert kp.confidence[:, kp.names.index("HR_FOOT")].max() == 0  # the premise: HR is never seen
    res = fit_monocular(kp, cam, solo8, points=points, config=MonocularConfig(fps=30.0))
    err = np.sqrt(np.mean((res.q - q) ** 2, axis=0))
    hr = [j for j, n in enumerate(solo8.joint_names) if n.startswith("HR")]
    seen = [j for j in range(len(err)) if j not in hr]
    print(f"monocular, HR never seen: seen legs {np.sqrt(np.mean(err[seen] ** 2)):.4f} rad, "
          f"HR {np.sqrt(np.mean(err[hr] ** 2)):.3f} rad")
    assert np.sqrt(np.mean(err[seen] ** 2)) < 0.1
    assert res.unobserved[:, solo8.leg_names.index("HR")].all() and not res.unobserved[:, :3].any()
    report = check_metrics(compute_metrics(res, solo8))
    assert any(f.startswith("leg HR unobserved in 100% of frames") for f in report.failures), report.failures
