"""Camera model and calibration.toml: anipose's layout, projection, undistortion, bad files."""

import numpy as np
import pytest

from dataset_tools.files import InputError
from dataset_tools.vision.cameras import CameraModel, CameraSet, read_calibration

# Written the way anipose's CameraGroup.dump writes it (toml.dump of plain lists).
ANIPOSE_TOML = """\
[cam_0]
name = "A"
size = [ 1280, 1024,]
matrix = [ [ 1500.5, 0.0, 640.2,], [ 0.0, 1498.1, 511.7,], [ 0.0, 0.0, 1.0,],]
distortions = [ -0.21, 0.09, 0.0003, -0.0002, 0.0,]
rotation = [ 0.01, -0.02, 0.03,]
translation = [ 0.1, -0.2, 1.5,]

[cam_1]
name = "B"
size = [ 1280, 1024,]
matrix = [ [ 1490.0, 0.0, 630.0,], [ 0.0, 1491.0, 520.0,], [ 0.0, 0.0, 1.0,],]
distortions = [ -0.2, 0.08, 0.0, 0.0, 0.0,]
rotation = [ 0.5, 1.2, -0.1,]
translation = [ -0.8, 0.1, 1.9,]

[metadata]
adjusted = true
error = 0.42
"""


def test_reads_anipose_calibration_toml(tmp_path):
    path = tmp_path / "calibration.toml"
    path.write_text(ANIPOSE_TOML)
    cams = read_calibration(path)
    assert cams.names == ("A", "B")
    a = cams["A"]
    assert a.size == (1280, 1024) and a.fx == 1500.5 and a.cy == 511.7
    np.testing.assert_array_equal(a.distortion, [-0.21, 0.09, 0.0003, -0.0002, 0.0])
    np.testing.assert_array_equal(cams["B"].tvec, [-0.8, 0.1, 1.9])
    # Written back and read again: the same numbers.
    cams.save(tmp_path / "again.toml")
    again = read_calibration(tmp_path / "again.toml")
    for x, y in zip(cams.cameras, again.cameras, strict=True):
        np.testing.assert_array_equal(x.matrix, y.matrix)
        np.testing.assert_array_equal(x.rvec, y.rvec)


def test_projection_matches_opencv_and_undistortion_inverts_distortion():
    import cv2

    cam = CameraModel("A", (1280, 1024), [[1500, 0, 640], [0, 1490, 512], [0, 0, 1]], [-0.2, 0.08, 0.001, -0.001, 0],
                      [0.1, -0.3, 0.05], [0.2, -0.1, 2.0])
    rng = np.random.default_rng(0)
    pts = rng.uniform([-0.5, -0.4, -0.3], [0.5, 0.4, 0.3], (50, 3))
    px = cam.project(pts)
    ref, _ = cv2.projectPoints(pts, cam.rvec, cam.tvec, cam.matrix, cam.distortion)
    np.testing.assert_allclose(px, ref.reshape(-1, 2), atol=1e-9)
    ideal = CameraModel("A", cam.size, cam.matrix, np.zeros(5), cam.rvec, cam.tvec).project(pts)
    np.testing.assert_allclose(cam.undistort_points(px), ideal, atol=1e-3)
    with_nan = px.copy()
    with_nan[3] = np.nan
    assert np.isnan(cam.undistort_points(with_nan)[3]).all()
    # The rotation matrix and centre agree with OpenCV's Rodrigues.
    np.testing.assert_allclose(cam.rotation, cv2.Rodrigues(cam.rvec)[0], atol=1e-12)
    np.testing.assert_allclose(cam.rotation @ cam.centre + cam.tvec, 0, atol=1e-12)


def test_undistort_image_straightens_a_distorted_grid():
    import cv2

    k = np.array([[300.0, 0, 159.5], [0, 300, 119.5], [0, 0, 1]])
    cam = CameraModel("A", (320, 240), k, [-0.3, 0.1, 0, 0, 0])
    ideal = np.zeros((240, 320), np.uint8)
    ideal[::20, :] = 255
    ideal[:, ::20] = 255
    # Distort the ideal image: each distorted pixel samples the ideal image at its undistorted place.
    grid = np.stack(np.meshgrid(np.arange(320.0), np.arange(240.0)), -1)
    src = cam.undistort_points(grid).astype(np.float32)
    distorted = cv2.remap(ideal, src[..., 0], src[..., 1], cv2.INTER_LINEAR)
    back = cam.undistort_image(distorted)
    inner = (slice(40, 200), slice(40, 280))
    assert np.mean(np.abs(back[inner].astype(int) - ideal[inner])) < 0.5 * np.mean(np.abs(distorted[inner].astype(int) - ideal[inner]))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[metadata]\nerror = 1.0\n", "no \\[cam_N\\] tables"),
        ('[cam_0]\nname = "A"\nsize = [1, 2]\n', "camera table \\[cam_0\\] has no 'matrix'"),
        ('[cam_0]\nsize = [640, 480]\nmatrix = [[1, 0], [0, 1]]\n', "\\[cam_0\\].matrix has shape \\(2, 2\\)"),
        ("[cam_0\n", "not a readable calibration TOML"),
    ],
)
def test_bad_calibration_files(tmp_path, text, message):
    path = tmp_path / "calibration.toml"
    path.write_text(text)
    with pytest.raises(InputError, match=message):
        read_calibration(path)


def test_duplicate_camera_names_refused():
    cam = CameraModel("A", (640, 480), np.eye(3))
    with pytest.raises(InputError, match="duplicate camera names"):
        CameraSet((cam, cam))
