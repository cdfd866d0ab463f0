"""Triangulation on synthetic views with known 3D truth (exact projections, noise, outliers)."""

import numpy as np
import pytest

from dataset_tools.files import InputError
from dataset_tools.retarget.keypoints import Keypoints2D, KeypointSeq
from dataset_tools.vision.cameras import CameraModel, CameraSet
from dataset_tools.vision.render_rig import look_at
from dataset_tools.vision.triangulation import TriangulationConfig, jump_filter, median_filter, triangulate

NAMES = tuple(f"p{j}" for j in range(5))


def _cams(n=4, distortion=None):
    cams = []
    for i in range(n):
        a = 2 * np.pi * i / n
        c = look_at(f"c{i}", [1.2 * np.cos(a), 1.2 * np.sin(a), 0.8], [0, 0, 0.2])
        if distortion is not None:
            c = CameraModel(c.name, c.size, c.matrix, distortion, c.rvec, c.tvec)
        cams.append(c)
    return CameraSet(tuple(cams), world="test")


def _truth(n_t=30, seed=0):
    rng = np.random.default_rng(seed)
    base = rng.uniform(-0.2, 0.2, (1, len(NAMES), 3)) + [0, 0, 0.2]
    t = np.arange(n_t) / 30.0
    return t, base + 0.05 * np.sin(2 * np.pi * t)[:, None, None]


def _views(cams, t, pts, noise=0.0, seed=1):
    rng = np.random.default_rng(seed)
    out = []
    for c in cams.cameras:
        xy = c.project(pts) + rng.normal(0, noise, pts.shape[:-1] + (2,))
        out.append(Keypoints2D(NAMES, t, xy, np.ones(pts.shape[:2]), c.name))
    return out


def test_exact_projections_triangulate_exactly_even_with_lens_distortion():
    cams = _cams(distortion=[-0.2, 0.05, 0.001, -0.001, 0.0])
    t, pts = _truth()
    res = triangulate(cams, _views(cams, t, pts))
    np.testing.assert_allclose(res.keypoints.positions, pts, atol=1e-6)
    assert np.nanmax(res.error_px) < 1e-3
    assert res.keypoints.confidence.min() == 1.0
    assert res.keypoints.provenance["cameras"] == ["c0", "c1", "c2", "c3"]


def test_noise_averages_down_and_confidence_weights_views():
    cams = _cams()
    t, pts = _truth()
    views = _views(cams, t, pts, noise=0.3)
    err = np.linalg.norm(triangulate(cams, views).keypoints.positions - pts, axis=-1)
    assert np.sqrt(np.mean(err**2)) < 0.002  # 0.3 px at ~1.3 m and f = 600 px
    # One camera much noisier: down-weighting it by its confidence beats trusting it equally.
    bad = views[0]
    rng = np.random.default_rng(5)
    noisy = Keypoints2D(NAMES, t, bad.xy + rng.normal(0, 3.0, bad.xy.shape), np.ones_like(bad.confidence), bad.camera)
    cfg = TriangulationConfig(ransac=False, gate_px=100.0)
    equal = triangulate(cams, [noisy, *views[1:]], cfg).keypoints.positions
    low = Keypoints2D(NAMES, t, noisy.xy, np.full_like(bad.confidence, 0.1), bad.camera)
    weighted = triangulate(cams, [low, *views[1:]], cfg).keypoints.positions
    assert np.linalg.norm(weighted - pts, axis=-1).mean() < 0.5 * np.linalg.norm(equal - pts, axis=-1).mean()


def test_ransac_over_cameras_drops_a_wrong_view():
    cams = _cams()
    t, pts = _truth()
    views = _views(cams, t, pts, noise=0.2)
    wrong = views[2].xy.copy()
    wrong[::3, 1] += [40.0, -25.0]  # a swapped/misdetected marker in every third frame
    views[2] = Keypoints2D(NAMES, t, wrong, views[2].confidence, "c2")
    res = triangulate(cams, views)
    err = np.linalg.norm(res.keypoints.positions - pts, axis=-1)
    assert err.max() < 0.004
    assert not res.inliers[::3, 1, 2].any() and res.inliers[1::3, 1, 2].all()
    no_ransac = triangulate(cams, views, TriangulationConfig(ransac=False, gate_px=1e6))
    assert np.linalg.norm(no_ransac.keypoints.positions - pts, axis=-1).max() > 0.01


def test_two_views_that_disagree_give_a_missing_point_not_a_wrong_one():
    cams = CameraSet(_cams(4).cameras[:2])  # 90 degrees apart
    t, pts = _truth(5)
    views = _views(cams, t, pts)
    xy = views[1].xy.copy()
    xy[2, 0, 1] += 30.0  # vertical offset: off the epipolar line
    views[1] = Keypoints2D(NAMES, t, xy, views[1].confidence, "c1")
    res = triangulate(cams, views)
    assert np.isnan(res.keypoints.positions[2, 0]).all() and res.keypoints.confidence[2, 0] == 0
    assert np.isfinite(res.keypoints.positions[[0, 1, 3, 4], 0]).all()


def test_missing_and_low_confidence_points():
    cams = _cams(3)
    t, pts = _truth(4)
    views = _views(cams, t, pts)
    for v in views[:2]:
        v.xy[1, 3] = np.nan
    views[2].confidence[2, 4] = 0.01  # below min_confidence: ignored
    res = triangulate(cams, views)
    assert np.isnan(res.keypoints.positions[1, 3]).all()  # only one view left
    np.testing.assert_allclose(res.keypoints.positions[2, 4], pts[2, 4], atol=1e-6)  # two views suffice
    assert res.num_views[2, 4] == 3 and res.inliers[2, 4].sum() == 2


def test_mismatched_inputs_are_clear_errors():
    cams = _cams(3)
    t, pts = _truth(6)
    views = _views(cams, t, pts)
    short = Keypoints2D(NAMES, t[:4], views[1].xy[:4], views[1].confidence[:4], "c1")
    with pytest.raises(InputError, match=r"different frame counts \(c0: 6, c1: 4, c2: 6\)"):
        triangulate(cams, [views[0], short, views[2]])
    with pytest.raises(InputError, match="no camera 'c9' in the calibration"):
        triangulate(cams, [views[0], Keypoints2D(NAMES, t, views[1].xy, views[1].confidence, "c9")])
    with pytest.raises(InputError, match="at least 2 cameras"):
        triangulate(cams, views[:1])


def test_median_and_jump_filters():
    t = np.arange(20) / 20.0
    pos = np.zeros((20, 1, 3))
    pos[:, 0, 0] = np.linspace(0, 0.19, 20)
    spiky = pos.copy()
    spiky[7, 0] += [0.0, 0.3, 0.0]
    seq = KeypointSeq(("a",), t, spiky, np.ones((20, 1)))
    med = median_filter(seq, 5)
    np.testing.assert_allclose(med.positions[2:-2], pos[2:-2], atol=1e-12)
    jumped = jump_filter(seq, max_speed=1.0)
    assert np.isnan(jumped.positions[7]).all() and jumped.confidence[7, 0] == 0
    np.testing.assert_array_equal(np.delete(jumped.positions, 7, axis=0), np.delete(spiky, 7, axis=0))
    with pytest.raises(InputError, match="odd"):
        median_filter(seq, 4)


def test_keypoint_seq_save_load(tmp_path):
    t, pts = _truth(5)
    seq = KeypointSeq(NAMES, t, pts, np.ones(pts.shape[:2]), {"method": "test"})
    seq.save(tmp_path / "k.npz")
    back = KeypointSeq.load(tmp_path / "k.npz")
    assert back.names == seq.names and back.provenance == {"method": "test"}
    np.testing.assert_array_equal(back.positions, pts)
    with pytest.raises(InputError, match="positions must be"):
        KeypointSeq(NAMES, t, pts[:, :2], np.ones((5, 5)))
