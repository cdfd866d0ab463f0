"""Boards other labs use: odd x odd checkerboards (the 180-degree turn settled across cameras),
every OpenCV dictionary, anipose's board files, and one-line errors for bad names and sizes."""

import numpy as np
import pytest

from dataset_tools.files import InputError
from dataset_tools.vision.boards import Board, aruco_dictionaries, aruco_dictionary, dictionary_name
from dataset_tools.vision.calibration import calibrate, views_from_images

from .conftest import FLOOR_ORIGIN, assert_pairs_placed, render_board_capture, write_view_folders


@pytest.fixture(scope="module")
def odd_board():
    return Board("checkerboard", (9, 7), 0.05)  # 8 x 6 inner corners, as in DeepLabCut's 3D examples


@pytest.fixture(scope="module")
def odd_capture(cameras, odd_board):
    return render_board_capture(cameras, odd_board)


@pytest.fixture(scope="module")
def odd_views(cameras, odd_board, odd_capture):
    _, images, _ = odd_capture
    return [views_from_images(c.name, images[c.name], odd_board) for c in cameras]


def test_odd_by_odd_board_is_detected_up_to_the_turn_and_the_turn_differs_between_cameras(cameras, odd_views, odd_capture):
    """The detector's order is right or turned by 180 degrees, and some instants are seen turned
    by one camera and not by another: what the calibration has to settle."""
    _, _, corners = odd_capture
    turned = {}
    for cam, views in zip(cameras, odd_views, strict=True):
        for key, det in views.detections.items():
            truth = cam.project(corners[int(key)])
            plain = np.linalg.norm(det.xy - truth[det.ids], axis=1).max()
            turn = np.linalg.norm(det.xy - truth[::-1][det.ids], axis=1).max()
            assert min(plain, turn) < 2.0, (cam.name, key, plain, turn)
            turned[(cam.name, key)] = turn < plain
    shared = {k for (_, k) in turned if sum(k2 == k for (_, k2) in turned) >= 2}
    disagreeing = [k for k in shared if len({v for (c, k2), v in turned.items() if k2 == k}) == 2]
    assert disagreeing, "the capture never needs the turn settled: the test would not test it"


def test_odd_by_odd_checkerboard_calibrates_as_well_as_the_10_by_7(cameras, odd_views, odd_board):
    result = calibrate(odd_views, odd_board, world_view="000000")
    for cam in cameras:
        got = result.cameras[cam.name]
        for est, true in ((got.fx, cam.fx), (got.fy, cam.fy), (got.cx, cam.cx), (got.cy, cam.cy)):
            assert est == pytest.approx(true, rel=0.005), (cam.name, got.matrix, cam.matrix)
        assert got.error < 0.5, got.error
    assert_pairs_placed(result.cameras, cameras)
    # World: the floor board, z up; which of its two ends is the origin cannot be told from the
    # board, so the cameras sit where the truth says or turned by 180 degrees about its centre.
    cols, rows = odd_board.inner
    centre = np.array([(cols - 1) * odd_board.square / 2, -(rows - 1) * odd_board.square / 2, 0.0])
    offset = np.array([FLOOR_ORIGIN[0], FLOOR_ORIGIN[1], 0.0])
    errs = []
    for turn in (False, True):
        e = 0.0
        for cam in cameras:
            truth = cam.centre - offset
            if turn:
                truth = np.array([2 * centre[0] - truth[0], 2 * centre[1] - truth[1], truth[2]])
            e = max(e, np.linalg.norm(result.cameras[cam.name].centre - truth))
        errs.append(e)
    assert min(errs) < 0.01, errs
    assert not any("agrees with no other camera" in w for w in result.warnings), result.warnings
    # The caller's detections are left as they were.
    assert all(len(v.detections) for v in odd_views)


def test_every_dictionary_opencv_defines_parses_and_its_board_is_detected():
    import cv2

    opencv_names = [n for n in dir(cv2.aruco) if n.startswith("DICT_") and isinstance(getattr(cv2.aruco, n), int)]
    assert len(opencv_names) >= 21
    for n in opencv_names:
        ours = dictionary_name(n)
        assert getattr(cv2.aruco, aruco_dictionaries()[ours]) == getattr(cv2.aruco, n)
        assert dictionary_name(ours.upper()) == ours
    for name in sorted(set(aruco_dictionaries())):
        board = Board("charuco", (6, 5), 0.04, 0.03, name)
        image, _ = board.image(48)
        det = board.detect(image)
        assert det is not None and len(det.ids) == board.num_corners, name
    assert aruco_dictionary("4x4_1000").bytesList.shape[0] == 1000


def test_unknown_dictionary_and_impossible_boards_are_value_errors_naming_the_problem():
    with pytest.raises(ValueError, match=r"unknown ArUco dictionary '4x4_999' \(known: 4x4_50, "):
        Board("charuco", (7, 5), 0.06, 0.045, "4x4_999")
    with pytest.raises(ValueError, match="turned by 90 degrees"):
        Board("checkerboard", (7, 7), 0.05)
    with pytest.raises(ValueError, match="at least 3 x 3"):
        Board("checkerboard", (2, 7), 0.05)
    with pytest.raises(ValueError, match="needs 35 markers, dictionary 'apriltag_16h5' holds 30"):
        Board("charuco", (10, 7), 0.06, 0.045, "apriltag_16h5")
    assert Board("checkerboard", (9, 7)).symmetric and Board("checkerboard", (8, 6)).symmetric
    assert not Board("checkerboard", (10, 7)).symmetric


def test_anipose_board_files(tmp_path):
    from dataset_tools.vision.board_files import read_board_file

    config = tmp_path / "config.toml"
    config.write_text('project = "dog"\n[calibration]\nboard_type = "charuco"\nboard_size = [7, 5]\n'
                      'board_marker_bits = 5\nboard_marker_dict_number = 100\nboard_marker_length = 45\n'
                      'board_square_side_length = 60\nanimal_calibration = false\n')
    assert read_board_file(config) == Board("charuco", (7, 5), 0.06, 0.045, "5x5_100")
    checker = tmp_path / "checker.toml"
    checker.write_text('[calibration]\nboard_type = "checkerboard"\nboard_size = [8, 6]\nboard_square_side_length = 2.5\n')
    got = read_board_file(checker, unit="cm")
    assert got.kind == "checkerboard" and got.squares == (9, 7) and got.inner == (8, 6) and got.square == pytest.approx(0.025)
    flat = tmp_path / "board.toml"
    flat.write_text("board_x = 10\nboard_y = 7\nsquare_length = 25\nmarker_length = 18.75\nmarker_bits = 4\ndict_size = 1000\n")
    assert read_board_file(flat) == Board("charuco", (10, 7), 0.025, 0.01875, "4x4_1000")
    bad = [
        ('board_x = 10\nboard_y = 7\nsquare_length = 25\nmarker_length = 30\n', r"marker side 0.03 must lie in"),
        ('board_x = 10\nboard_y = 7\nsquare_length = 25\nmarker_length = 18\ndict_size = 77\n', r"unknown ArUco dictionary '4x4_77'"),
        ('board_type = "aruco"\nboard_x = 4\nboard_y = 5\nsquare_length = 25\n', "only checkerboard and charuco"),
        ('board_type = "checkerboard"\nboard_x = 8\nboard_y = 6\nsquare_length = 0.025\n', "give --board-unit"),
        ('board_type = "checkerboard"\nboard_size = [8]\nsquare_length = 25\n', "expected two integers"),
        ('board_type = "checkerboard"\nboard_x = 8\nsquare_length = 25\n', "no 'board_y'"),
    ]
    for k, (text, message) in enumerate(bad):
        path = tmp_path / f"bad{k}.toml"
        path.write_text(text)
        with pytest.raises(InputError, match=message) as info:
            read_board_file(path)
        assert str(path) in str(info.value)


def _one_error_line(capsys) -> str:
    lines = [ln for ln in capsys.readouterr().err.replace("\r", "\n").splitlines() if "error" in ln]
    assert len(lines) == 1, lines
    return lines[0]


def test_cli_bad_board_names_and_sizes_are_one_line_exit_2(tmp_path, capsys):
    from dataset_tools.cli import main

    out = tmp_path / "calibration.toml"
    cases = [
        (["--board", "charuco", "--dictionary", "4x4_999"], "unknown ArUco dictionary '4x4_999'"),
        (["--squares", "7x7"], "turned by 90 degrees"),
        (["--squares", "2x7"], "at least 3 x 3"),
        (["--squares", "ten-by-7"], "expected COLUMNSxROWS"),
        (["--board-file", str(tmp_path / "missing.toml")], "board file not found"),
    ]
    for extra, message in cases:
        assert main(["calibrate", f"cam={tmp_path}", *extra, "-o", str(out)]) == 2, extra
        line = _one_error_line(capsys)
        assert line.startswith("smsl-dataset: error:") and message in line, (extra, line)
        assert not out.exists()


def test_cli_calibrates_an_odd_board_from_an_anipose_config(tmp_path, cameras, odd_capture, capsys):
    from dataset_tools.cli import main
    from dataset_tools.vision.cameras import CameraSet

    _, images, _ = odd_capture
    config = tmp_path / "config.toml"
    config.write_text('[calibration]\nboard_type = "checkerboard"\nboard_size = [8, 6]\nboard_square_side_length = 50\n')
    args = write_view_folders(tmp_path, cameras[:2], images)
    out = tmp_path / "calibration.toml"
    assert main(["calibrate", *args, "--board-file", str(config), "--world-view", "view_000", "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "camera health" in printed
    got = CameraSet.load(out)
    for cam in cameras[:2]:
        assert got[cam.name].fx == pytest.approx(cam.fx, rel=0.005)
    assert_pairs_placed(got, cameras[:2])
