"""smsl-dataset info and plot on a clip with known content."""

from __future__ import annotations

import json

import numpy as np
import pytest
from clip_fixtures import trot_clip

from dataset_tools import save_clip
from dataset_tools.cli import main
from dataset_tools.rotations import quat_from_rpy, roll_pitch_yaw


@pytest.fixture(scope="module")
def clip_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("info") / "trot.mcap"
    save_clip(trot_clip(250), path)
    return path


def test_info_summarises_robot_length_skill_source_quality(clip_path, capsys):
    assert main(["info", str(clip_path)]) == 0
    out = capsys.readouterr().out
    assert "robot       solo8" in out
    assert "frames      250  (4.980 s at 50 fps (measured 50.000))" in out
    assert "skill       trot" in out and "licence     CC0-1.0" in out
    assert "source      synthetic: trot.csv  sha256 000000000000...  time 0-4 s" in out
    assert "quality     max_ik_residual_m=0.0012, notes=généré" in out
    assert main(["info", "--json", str(clip_path)]) == 0
    summary = json.loads(capsys.readouterr().out)
    clip = trot_clip(250)
    assert summary["frames"] == 250 and summary["skill"] == "trot"
    assert summary["joints"]["FL_HFE"]["max"] == pytest.approx(clip.q[:, 0].max())
    assert summary["base_roll_deg"][1] == pytest.approx(np.degrees(0.05), abs=0.05)


def test_plot_writes_a_png_with_content(clip_path, tmp_path, capsys):
    out = tmp_path / "fig" / "trot.png"
    assert main(["plot", str(clip_path), "-o", str(out)]) == 0
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    import matplotlib.image

    img = matplotlib.image.imread(out)
    assert img.shape[0] == 650 and img.shape[1] == 1000 and img[..., :3].std() > 0.05
    assert sorted(p.name for p in out.parent.iterdir()) == ["trot.png"]


def test_plot_of_a_bad_file_writes_nothing(tmp_path, capsys):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 40)
    out = tmp_path / "bad.png"
    assert main(["plot", str(bad), "-o", str(out)]) == 2
    assert not out.exists() and "smsl-dataset: error:" in capsys.readouterr().err


def test_roll_pitch_round_trip():
    rpy = np.array([[0.3, -0.4, 1.2], [-1.0, 0.2, -2.5], [0.0, 1.4, 0.1]])
    np.testing.assert_allclose(roll_pitch_yaw(quat_from_rpy(rpy)), rpy, atol=1e-12)
    # a pure pitch of +0.3 rad about y
    np.testing.assert_allclose(
        roll_pitch_yaw(np.array([[0, np.sin(0.15), 0, np.cos(0.15)]])), [[0, 0.3, 0]], atol=1e-12
    )


def test_roll_pitch_yaw_at_gimbal_lock_puts_the_rotation_in_yaw():
    # Nose straight up (the biped clip's -90 deg) with rounded components: roll 0, not +-180 deg.
    for roll, pitch, yaw, expected_yaw in (
        (0.0, -np.pi / 2, 0.0, 0.0),
        (0.3, -np.pi / 2, 0.2, 0.5),
        (0.3, np.pi / 2, 0.2, -0.1),
    ):
        q = np.round(quat_from_rpy(np.array([[roll, pitch, yaw]])), 9)
        np.testing.assert_allclose(roll_pitch_yaw(q), [[0.0, pitch, expected_yaw]], atol=1e-8)
        # the same rotation: both decompositions rebuild the quaternion (up to sign)
        back = quat_from_rpy(roll_pitch_yaw(q))
        assert abs(abs(float(np.dot(back[0], q[0] / np.linalg.norm(q[0])))) - 1) < 1e-12
