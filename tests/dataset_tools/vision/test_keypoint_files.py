"""Keypoint file import: real DeepLabCut files, generated multi-animal / SLEAP / plain files."""

import csv

import numpy as np
import pytest
from conftest import shared_path

from dataset_tools.files import InputError
from dataset_tools.retarget.keypoints import Keypoints2D
from dataset_tools.vision.keypoint_files import read_keypoints, write_plain_csv

DLC = "data/deeplabcut_format/"
CAM1 = DLC + "vid1_camera-1DLC_resnet50_TESTNov4shuffle1_10filtered"


def test_dlc_csv_and_h5_of_the_same_data_import_to_identical_arrays():
    a = read_keypoints(shared_path(CAM1 + ".csv"), fps=30.0)
    b = read_keypoints(shared_path(CAM1 + ".h5"), fps=30.0)
    assert a.names == b.names == ("bodypart1", "bodypart2", "bodypart3", "objectA")
    assert a.xy.shape == (12, 4, 2)
    np.testing.assert_array_equal(a.xy, b.xy)
    np.testing.assert_array_equal(a.confidence, b.confidence)
    np.testing.assert_array_equal(a.t, b.t)
    # Values as written in the CSV's first data row.
    assert a.xy[0, 0].tolist() == [612.3765869140625, 2.9905123710632324]
    assert a.confidence[0, 0] == 0.5585317611694336
    assert a.provenance["scorer"] == "DLC_resnet50_TESTNov4shuffle1_10"


def test_likelihood_threshold_makes_points_missing():
    kp = read_keypoints(shared_path(CAM1 + ".csv"), fps=30.0, threshold=0.55)
    raw = read_keypoints(shared_path(CAM1 + ".csv"), fps=30.0)
    low = raw.confidence < 0.55
    assert low.any() and not low.all()
    assert np.isnan(kp.xy[low]).all() and (kp.confidence[low] == 0).all()
    np.testing.assert_array_equal(kp.xy[~low], raw.xy[~low])


def test_labelled_data_without_likelihood_and_path_index():
    kp = read_keypoints(shared_path(DLC + "CollectedData_Pranav.csv"), fps=10.0)
    assert kp.names == ("snout", "leftear", "rightear", "tailbase")
    assert kp.num_frames == 116
    assert kp.xy[0, 0].tolist() == [21.521, 265.428]
    np.testing.assert_allclose(kp.t[:3], [0.0, 0.1, 0.2])
    assert np.all(kp.confidence[np.isfinite(kp.xy).all(-1)] == 1.0)


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.reader(fh))


def _write(path, rows):
    with open(path, "w", newline="") as fh:
        csv.writer(fh).writerows(rows)


def test_four_row_multi_animal_header_and_missing_values(tmp_path):
    """The real single-animal file made multi-animal: the second camera's data as a second
    individual, and some cells left empty as DeepLabCut writes missing points."""
    one = _rows(shared_path(CAM1 + ".csv"))
    two = _rows(shared_path(DLC + "vid1_camera-2DLC_resnet50_TESTNov4shuffle2_10filtered.csv"))
    n = len(one[1]) - 1
    header = [
        ["scorer"] + [one[0][1]] * (2 * n),
        ["individuals"] + ["mouse1"] * n + ["mouse2"] * n,
        ["bodyparts"] + one[1][1:] + two[1][1:],
        ["coords"] + one[2][1:] + two[2][1:],
    ]
    body = [a + b[1:] for a, b in zip(one[3:], two[3:], strict=True)]
    body[2][1:4] = ["", "", ""]  # mouse1 bodypart1 missing in frame 2
    body[5][n + 4: n + 7] = ["", "", ""]  # mouse2 bodypart2 missing in frame 5
    path = tmp_path / "multi.csv"
    _write(path, header + body)

    kp = read_keypoints(path, fps=30.0)
    assert kp.names[:2] == ("mouse1/bodypart1", "mouse1/bodypart2") and kp.names[4] == "mouse2/bodypart1"
    assert kp.xy.shape == (12, 8, 2)
    assert np.isnan(kp.xy[2, 0]).all() and kp.confidence[2, 0] == 0
    assert np.isnan(kp.xy[5, 5]).all() and kp.confidence[5, 5] == 0
    single1 = read_keypoints(shared_path(CAM1 + ".csv"), fps=30.0)
    ok = np.ones(12, bool)
    ok[2] = False
    np.testing.assert_array_equal(kp.xy[ok, :4], single1.xy[ok])
    assert np.isfinite(kp.xy[2, 1:4]).all()

    m2 = read_keypoints(path, fps=30.0, individual="mouse2")
    assert m2.names == ("bodypart1", "bodypart2", "bodypart3", "objectA")
    with pytest.raises(InputError, match="no individual 'rat'"):
        read_keypoints(path, fps=30.0, individual="rat")


def test_sleap_analysis_hdf5(tmp_path):
    import h5py

    rng = np.random.default_rng(0)
    n_frames, n_nodes = 20, 3
    xy = rng.uniform(0, 500, (n_frames, 2, n_nodes, 2))  # (frames, tracks, nodes, 2)
    xy[4, 0, 1] = np.nan
    scores = rng.uniform(0.2, 1.0, (n_frames, 2, n_nodes))
    path = tmp_path / "session.analysis.h5"
    with h5py.File(path, "w") as fh:
        fh["tracks"] = np.transpose(xy, (1, 3, 2, 0))  # SLEAP's (tracks, 2, nodes, frames)
        fh["point_scores"] = np.transpose(scores, (1, 2, 0))
        fh["node_names"] = np.array([b"head", b"thorax", b"abdomen"])
        fh["track_names"] = np.array([b"fly_a", b"fly_b"])
        fh["track_occupancy"] = np.ones((n_frames, 2), np.uint8)
    kp = read_keypoints(path, fps=50.0, threshold=0.3)
    assert kp.names == ("fly_a/head", "fly_a/thorax", "fly_a/abdomen", "fly_b/head", "fly_b/thorax", "fly_b/abdomen")
    np.testing.assert_allclose(kp.t[1], 0.02)
    keep = scores.reshape(n_frames, 6) >= 0.3
    keep[4, 1] = False
    flat = xy.reshape(n_frames, 6, 2)
    np.testing.assert_array_equal(kp.xy[keep], flat[keep])
    assert np.isnan(kp.xy[~keep]).all()
    one = read_keypoints(path, fps=50.0, individual="fly_b")
    assert one.names == ("head", "thorax", "abdomen")
    np.testing.assert_array_equal(one.xy[0], xy[0, 1])


def test_plain_csv_round_trip_with_missing_points(tmp_path):
    rng = np.random.default_rng(1)
    xy = rng.uniform(0, 640, (6, 3, 2))
    conf = rng.uniform(0.5, 1, (6, 3))
    xy[2, 1] = np.nan
    conf[2, 1] = 0
    kp = Keypoints2D(("a", "b", "c"), np.arange(6) / 25.0, xy, conf, "cam0", {"fps": 25.0})
    path = tmp_path / "cam0.csv"
    write_plain_csv(kp, path)
    back = read_keypoints(path)
    assert back.names == kp.names
    np.testing.assert_allclose(back.t, kp.t)
    np.testing.assert_allclose(back.xy, xy, atol=1e-4)
    np.testing.assert_allclose(back.confidence, conf, atol=1e-4)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("scorer,a\nfoo,b\n", "not a DeepLabCut CSV"),
        ("frame,a_x,a_y\n0,1,2\n1,x,3\n", "row 3, column 'a_x': 'x' is not a number"),
        ("frame,a_x\n0,1\n", "no NAME_x, NAME_y column pairs"),
        ("", "empty file"),
    ],
)
def test_bad_keypoint_files_give_one_line_errors(tmp_path, content, message):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(InputError, match=message) as err:
        read_keypoints(path, fps=30.0)
    assert "bad.csv" in str(err.value) and "\n" not in str(err.value)


def test_missing_frame_rate_and_corrupt_h5(tmp_path):
    with pytest.raises(InputError, match="no frame rate"):
        read_keypoints(shared_path(CAM1 + ".csv"))
    bad = tmp_path / "x.h5"
    bad.write_bytes(b"not hdf5 at all")
    with pytest.raises(InputError, match="x.h5: not a readable HDF5 file"):
        read_keypoints(bad, fps=30.0)
