"""smsl-dataset preview: MuJoCo offscreen playback of a clip to MP4, GIF and a PNG strip."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from conftest import REPO
from PIL import Image

from dataset_tools import load_clip
from dataset_tools.cli import main
from dataset_tools.render.playback import foot_heights, playback_qpos

CLIP = REPO / "motions" / "trot_forward.mcap"
SIZE = ["--width", "160", "--height", "120"]


def test_playback_puts_the_lowest_foot_on_the_floor(solo8):
    clip = load_clip(REPO / "motions" / "biped_walk.mcap")
    qpos = playback_qpos(clip, solo8)
    assert np.all(qpos[:, :2] == 0.0)
    assert qpos[:, 3:7] == pytest.approx(clip.base_quat_xyzw[:, [3, 0, 1, 2]])
    heights = foot_heights(solo8, qpos)
    assert np.abs(heights.min(axis=1)).max() < 1e-12
    assert qpos[:, 2] == pytest.approx(0.45, abs=1e-6)  # the keyframe file's base height


def test_preview_mp4_has_every_frame_of_the_range(tmp_path, capsys):
    out = tmp_path / "v" / "trot.mp4"
    assert main(["preview", str(CLIP), "-o", str(out), *SIZE, "--end", "0.2"]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    cap = cv2.VideoCapture(str(out))
    assert cap.get(cv2.CAP_PROP_FPS) == pytest.approx(50.0)
    frames = []
    ok, img = cap.read()
    while ok:
        frames.append(img)
        ok, img = cap.read()
    cap.release()
    assert len(frames) == 11 and frames[0].shape == (120, 160, 3)
    # The legs move between frames; the floor and the lighting do not change the whole picture.
    diff = np.abs(frames[0].astype(int) - frames[10].astype(int)).mean(axis=2)
    assert 0.002 < (diff > 30).mean() < 0.3
    assert not list(tmp_path.glob("v/.*partial*"))


def test_preview_gif_keeps_25_frames_per_second(tmp_path):
    out = tmp_path / "trot.gif"
    assert main(["preview", str(CLIP), "-o", str(out), *SIZE, "--end", "0.2", "--no-shadows"]) == 0
    with Image.open(out) as gif:
        assert gif.size == (160, 120) and gif.n_frames == 6  # 0, 0.04, ..., 0.2 s
        assert gif.info["duration"] == 40


def test_preview_png_strip_shows_the_robot_in_each_tile(tmp_path):
    out = tmp_path / "strip.png"
    assert main(["preview", str(CLIP), "-o", str(out), *SIZE, "--times", "0", "0.3"]) == 0
    strip = np.asarray(Image.open(out).convert("RGB")).astype(int)
    assert strip.shape == (120, 320, 3)
    left, right = strip[:, :160], strip[:, 160:]
    for tile in (left, right):
        centre = tile[30:100, 40:120]
        assert (centre.min(axis=2) > 150).mean() > 0.02  # the silver robot in the middle of the view
    assert (np.abs(left - right).max(axis=2) > 30).mean() > 0.002  # other legs forward half a cycle later


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["-o", "x.avi"], "output must end in .mp4, .gif, .png"),
        (["-o", "x.mp4", "--start", "20"], "is not inside the clip"),
    ],
)
def test_preview_bad_arguments_are_one_line_errors(tmp_path, capsys, args, message):
    args = [a if not a.startswith("x.") else str(tmp_path / a) for a in args]
    assert main(["preview", str(CLIP), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("smsl-dataset: error: ") and message in err and "\n" not in err
    assert not list(tmp_path.iterdir())


def test_preview_of_a_damaged_clip_is_a_one_line_error(tmp_path, capsys):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(CLIP.read_bytes()[:5000])
    assert main(["preview", str(bad), "-o", str(tmp_path / "x.mp4")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"smsl-dataset: error: {bad}") and "\n" not in err
    assert not (tmp_path / "x.mp4").exists()
