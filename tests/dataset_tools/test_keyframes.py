"""Keyframe files -> clips: interpolation, the Pinocchio check, provenance, and one-line errors."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import REPO

from dataset_tools import load_clip
from dataset_tools.cli import main
from dataset_tools.errors import InputError
from dataset_tools.keyframes import convert_keyframes, frame_phases, keyframes_to_clip, load_keyframes, periodic_pchip

TROT = REPO / "motions" / "sources" / "trot_forward.toml"
BIPED = REPO / "motions" / "sources" / "biped_walk.toml"


def _edited(tmp_path, source, old, new, name=None):
    text = source.read_text()
    assert old in text, old
    path = tmp_path / (name or source.name)
    path.write_text(text.replace(old, new, 1))
    return path


def test_periodic_pchip_meets_keys_is_periodic_smooth_and_does_not_overshoot():
    phases = np.array([0.1, 0.3, 0.35, 0.8])
    values = np.array([0.0, 1.0, 1.0, -0.5])
    assert periodic_pchip(phases, values, phases) == pytest.approx(values, abs=1e-15)
    assert periodic_pchip(phases, values, np.array([0.05]))[0] == pytest.approx(
        periodic_pchip(phases, values, np.array([1.05]))[0]
    )
    p = np.linspace(0, 1, 20001)
    y = periodic_pchip(phases, values, p)
    assert y.min() >= -0.5 - 1e-12 and y.max() <= 1.0 + 1e-12  # stays within the keys' range
    flat = (p >= 0.3) & (p <= 0.35)
    assert np.all(y[flat] == pytest.approx(1.0))  # equal neighbouring keys: flat, no bump
    slope = np.diff(y) / np.diff(p)
    assert np.abs(np.diff(slope)).max() < 0.05  # C1: no slope jumps at the keys
    assert periodic_pchip(np.array([0.4]), np.array([[2.0, 3.0]]), p[:3]) == pytest.approx(np.tile([2.0, 3.0], (3, 1)))


def _feet_rel_hips(clip, robot):
    """(T, 4, 2) x of each foot relative to its hip along +x, and foot bottom height (Pinocchio,
    base at the playback height: lowest foot on the floor)."""
    from dataset_tools.playback import playback_qpos

    model = robot.pinocchio_model()
    data = model.createData()
    feet = [model.getFrameId(f) for f in robot.foot_frames]
    hips = [model.getFrameId(f"{leg}_HFE") for leg in robot.leg_names]
    z = playback_qpos(clip, robot)[:, 2]
    out = np.empty((clip.num_frames, 4, 2))
    for t in range(clip.num_frames):
        pin.framesForwardKinematics(model, data, np.concatenate([[0, 0, z[t]], clip.base_quat_xyzw[t], clip.q[t]]))
        for k in range(4):
            foot, hip = data.oMf[feet[k]].translation, data.oMf[hips[k]].translation
            out[t, k] = [foot[0] - hip[0], foot[2] - robot.foot_radius]
    return out


def test_trot_clip_meets_its_key_poses_and_straight_stance(solo8, tmp_path):
    # A 0.8 s cycle = 40 frames puts frames exactly on the key phases 0, 0.25, 0.5, 0.75.
    path = _edited(tmp_path, TROT, "period_s = 0.6", "period_s = 0.8")
    clip = keyframes_to_clip(path)
    src = load_keyframes(path)
    phase = frame_phases(src)
    feet = _feet_rel_hips(clip, solo8)
    at = {p: np.flatnonzero(np.isclose(phase, p)) for p in (0.0, 0.25, 0.5, 0.75)}
    fl, fr, hl, hr = range(4)
    assert feet[at[0.0]][:, [fl, hr]] == pytest.approx(np.tile([0.045, 0.0], (len(at[0.0]), 2, 1)), abs=1e-8)
    assert feet[at[0.0]][:, [fr, hl]] == pytest.approx(np.tile([-0.045, 0.0], (len(at[0.0]), 2, 1)), abs=1e-8)
    assert feet[at[0.25]][:, [fr, hl]] == pytest.approx(np.tile([0.0, 0.05], (len(at[0.25]), 2, 1)), abs=1e-8)
    # Stance: straight line at constant speed on the floor (0.09 m over half a cycle).
    stance = (phase > 0) & (phase < 0.5)
    expected_x = 0.045 - 0.09 * phase[stance] / 0.5
    assert feet[stance, fl, 0] == pytest.approx(expected_x, abs=1e-8)
    assert np.abs(feet[stance][:, [fl, hr], 1]).max() < 1e-8
    assert feet[~stance, fl, 1].min() >= -1e-9  # the swing never dips into the floor
    # The base height keys (0.23 / 0.235 m) hold where given.
    assert clip.meta["gait"]["base_height_m"] == [0.23, 0.235]
    assert clip.meta["quality"]["base_speed_mps"] == pytest.approx(0.09 / 0.4)
    assert clip.num_frames == 12 * 40 and np.all(np.diff(clip.t_ns) == 20_000_000)
    assert clip.q[0] == pytest.approx(clip.q[40], abs=1e-9)  # one cycle = 40 frames, periodic


def test_convert_writes_the_same_bytes_every_time(tmp_path):
    a, b = tmp_path / "a.mcap", tmp_path / "b" / "b.mcap"
    convert_keyframes(BIPED, a)
    convert_keyframes(BIPED, b)
    assert a.read_bytes() == b.read_bytes()
    clip = load_clip(a)
    assert clip.skill == "biped" and clip.meta["name"] == "biped_walk"
    assert clip.meta["source"]["parameters"] == {"fps": 50.0, "cycles": 12, "period_s": 0.6, "round_decimals": 9}


@pytest.mark.parametrize(
    ("source", "old", "new", "message"),
    [
        (
            TROT,
            "FL = { x = 0.045, h = 0.0 }    # FL",
            "# (FL touchdown key removed)",
            "leg FL needs a key at its touchdown phase 0",
        ),
        (
            TROT,
            "FR = { x = 0.0, h = 0.05 }",
            "FR = { x = 0.0, h = 0.05 }\nFL = { x = 0.01, h = 0.0 }",
            "key at phase 0.25 is in stance but off the straight stance line",
        ),
        (TROT, "HR = { x = 0.045, h = 0.0 }", "HR = { x = 0.06, h = 0.0 }", "_FOOT skates 7.50 mm"),
        (TROT, "FR = { x = 0.0, h = 0.05 }", "FR = { x = 0.35, h = 0.05 }", "leg FR foot target out of reach"),
        (TROT, "FR = { x = 0.0, h = 0.05 }", "FR = { hfe = 0.8, kfe = -1.6 }", "leg FR mixes foot keys and joint keys"),
        (TROT, "FL = [0.0, 0.5]", "FX = [0.0, 0.5]", "unknown leg 'FX'"),
        (TROT, "period_s = 0.6", "period_s = -0.6", "period_s must be positive"),
        (TROT, 'skill = "quadruped"', "skill = 3", "skill must be a non-empty string"),
        (TROT, "[clip]", "[clip\n", "not valid TOML"),
        (BIPED, "HL = { x = 0.085, h = 0.0 }      # HL touches down", "HL = { x = 0.0, h = 0.0 }", "HL_HFE = 2.18"),
        (
            BIPED,
            "[[pose]]",
            "[[pose]]\nphase = 0.0\nHL = { x = 0.085, h = 0.0 }\n\n[[pose]]",
            "leg HL has two keys at the same phase",
        ),
        (BIPED, "HL = [0.0, 0.55]", "HL = [0.0, 0.55]\nFL = [0.2, 0.3]", "leg FL has a stance phase but joint keys"),
    ],
)
def test_bad_keyframe_files_give_one_line_errors_and_no_output(tmp_path, capsys, source, old, new, message):
    path = _edited(tmp_path, source, old, new)
    out = tmp_path / "out.mcap"
    with pytest.raises(InputError, match=message.replace("(", r"\(").replace(")", r"\)")):
        keyframes_to_clip(path)
    assert main(["keyframes", str(path), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"smsl-dataset: error: {path}: ") and "\n" not in err
    assert not out.exists() and not list(tmp_path.glob(".*tmp"))


def test_keyframes_cli_writes_clip_and_plot(tmp_path, capsys):
    out = tmp_path / "clips" / "trot.mcap"
    assert main(["keyframes", str(TROT), "-o", str(out), "--plot-dir", str(tmp_path / "plots")]) == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith(f"wrote {out} (360 frames, 7.18 s, quadruped, base speed +0.30 m/s")
    assert out.read_bytes() == (REPO / "motions" / "trot_forward.mcap").read_bytes()
    assert (tmp_path / "plots" / "trot.png").stat().st_size > 10_000
    assert main(["keyframes", str(TROT), str(BIPED), "-o", str(out)]) == 2
    assert "-o takes one FILE, got 2" in capsys.readouterr().err
    assert main(["keyframes", str(tmp_path / "missing.toml"), "-o", str(out)]) == 2
    assert "missing.toml: cannot read" in capsys.readouterr().err
