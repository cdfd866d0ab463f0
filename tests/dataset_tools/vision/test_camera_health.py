"""Camera health on the render rig: a calibration that gives one camera another camera's
parameters is named, with its inlier share and median reprojection error."""

from dataclasses import replace

import numpy as np
import pytest

from dataset_tools.retarget.keypoints import Keypoints2D
from dataset_tools.vision.cameras import CameraSet
from dataset_tools.vision.triangulation import triangulate

from .conftest import with_noisy_camera

NAMES = tuple(f"k{j}" for j in range(8))


def _points(n_t=40, seed=0):
    """Keypoints moving around the rig's target, in the calibrated world (m)."""
    rng = np.random.default_rng(seed)
    base = rng.uniform([-0.15, -0.1, 0.05], [0.15, 0.3, 0.3], (1, len(NAMES), 3))
    t = np.arange(n_t) / 30.0
    return t, base + 0.04 * np.stack([np.sin(4 * t), np.cos(3 * t), 0 * t], axis=1)[:, None, :]


def _views(true_cams, t, pts, to_world, noise=0.3, seed=1):
    rng = np.random.default_rng(seed)
    mj = pts + (np.asarray(to_world(np.zeros(3))) * -1)  # calibrated world -> MuJoCo world
    out = []
    for cam in true_cams:
        xy = cam.project(mj) + rng.normal(0, noise, pts.shape[:-1] + (2,))
        out.append(Keypoints2D(NAMES, t, xy, np.ones(pts.shape[:2]), cam.name, {"source": f"{cam.name}.csv"}))
    return out


def _swapped(cams: CameraSet, victim: str, donor: str) -> CameraSet:
    d = cams[donor]
    return CameraSet(tuple(replace(d, name=victim) if c.name == victim else c for c in cams.cameras), cams.world, cams.metadata)


def test_healthy_rig_has_no_warning_and_figures_in_provenance(calibration, cameras, to_world):
    t, pts = _points()
    res = triangulate(calibration.cameras, _views(cameras, t, pts, to_world))
    assert not res.warnings
    health = res.keypoints.provenance["camera_health"]
    assert set(health) == {c.name for c in cameras}
    for name, h in health.items():
        assert h["views"] == pts.shape[0] * pts.shape[1]
        assert h["inlier_share"] > 0.95 and h["median_reprojection_px"] < 1.0, (name, h)
    assert np.nanmax(np.linalg.norm(res.keypoints.positions - pts, axis=-1)) < 0.01


def test_camera_with_another_cameras_parameters_is_named(calibration, cameras, to_world):
    t, pts = _points()
    bad = _swapped(calibration.cameras, "right_rear", "left_rear")
    res = triangulate(bad, _views(cameras, t, pts, to_world))
    # RANSAC still gives good points from the three good cameras: the points alone would hide it.
    assert np.nanmax(np.linalg.norm(res.keypoints.positions - pts, axis=-1)) < 0.01
    assert len(res.warnings) == 1 and res.warnings[0].startswith("camera 'right_rear' disagrees"), res.warnings
    by_name = {h.name: h for h in res.health}
    assert by_name["right_rear"].inlier_share < 0.5 and by_name["right_rear"].median_px > 20
    assert all(by_name[n].inlier_share > 0.95 for n in ("left_front", "left_rear", "right_front"))
    assert res.keypoints.provenance["camera_warnings"] == res.warnings


def test_cli_triangulate_names_the_camera_and_strict_writes_nothing(tmp_path, calibration, cameras, to_world, capsys):
    from dataset_tools.cli import main
    from dataset_tools.retarget.keypoints import KeypointSeq

    t, pts = _points()
    calib = tmp_path / "calibration.toml"
    _swapped(calibration.cameras, "right_rear", "left_rear").save(calib)
    args = []
    for view in _views(cameras, t, pts, to_world):
        path = tmp_path / f"{view.camera}.csv"
        cols = ["frame"] + [f"{n}_{a}" for n in NAMES for a in ("x", "y")]
        rows = [[k] + list(view.xy[k].ravel()) for k in range(len(t))]
        path.write_text(",".join(cols) + "\n" + "\n".join(",".join(f"{v:.4f}" for v in r) for r in rows) + "\n")
        args.append(f"{view.camera}={path}")
    out = tmp_path / "k3d.npz"
    assert main(["triangulate", *args, "-c", str(calib), "--fps", "30", "-o", str(out)]) == 0
    captured = capsys.readouterr()
    warnings = [ln for ln in captured.err.splitlines() if ln.startswith("warning:")]
    assert len(warnings) == 1 and "camera 'right_rear' disagrees" in warnings[0], captured.err
    assert "right_rear" in captured.out and "inliers" in captured.out
    health = KeypointSeq.load(out).provenance["camera_health"]
    assert health["right_rear"]["inlier_share"] < 0.5
    out.unlink()
    assert main(["triangulate", *args, "-c", str(calib), "--fps", "30", "--strict", "-o", str(out)]) == 2
    errors = [ln for ln in capsys.readouterr().err.splitlines() if "error" in ln]
    assert len(errors) == 1 and "camera 'right_rear' disagrees" in errors[0] and "--strict" in errors[0], errors
    assert not out.exists()


def test_calibration_reports_camera_health_of_the_shared_views(calibration):
    names = {h.name for h in calibration.health}
    assert names == set(calibration.cameras.names)
    for h in calibration.health:
        assert h.views > 0 and h.inlier_share > 0.95 and h.median_px < 1.0, h
    assert "camera health" in calibration.report()


def test_calibration_strict_refuses_a_camera_that_disagrees(board_views, board):
    from dataset_tools.files import InputError
    from dataset_tools.vision.calibration import CalibrationConfig, calibrate

    views = with_noisy_camera(board_views, 3, sigma_px=6.0)
    cfg = CalibrationConfig(allow_outliers=True, refuse_px=1e3, warn_px=1e3)
    warned = calibrate(views, board, cfg, world_view="000000")
    assert any(w.startswith("camera 'right_rear' disagrees") for w in warned.warnings), warned.warnings
    with pytest.raises(InputError, match="camera 'right_rear' disagrees"):
        calibrate(views, board, replace(cfg, strict=True), world_view="000000")
